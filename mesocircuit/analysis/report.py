"""analyze(graph): every analysis pass on one graph, bundled, with a deterministic JSON-ready dict."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from mesocircuit.core.display import json_number
from mesocircuit.analysis.causality import CausalityReport, check_causality
from mesocircuit.analysis.classify import EdgeClassification, classify_edges
from mesocircuit.analysis.display import analysis_html, analysis_repr
from mesocircuit.analysis.memory import MemoryReport, memory
from mesocircuit.analysis.pathways import PATHWAYS, PathwayCounts, count_pathways
from mesocircuit.analysis.realization import RealizationReport, check_realization
from mesocircuit.analysis.structure import trace_chains
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import listed_kind_names

__all__ = ["AnalysisReport", "analyze", "short_list", "sensor_sharing", "realization_warning",
           "REALIZATION_SLACK", "realization_reference", "approx_health_note", "pathway_table",
           "deprecated_realization_flag"]

# the realization check may exceed the tolerance's price by round-off: this fraction of the largest gain
# (round-off of a T-step execution is ~1e-14 of it; 1e-9 stays far from both round-off and real misses),
# after doubling the price (support grouping reports an error at up to twice its size)
REALIZATION_SLACK = 1e-9


@dataclass(frozen=True, eq=False)
class AnalysisReport:
    """The results of every analysis pass on one compiled graph, as `analyze` returns them.

    Frozen. `to_dict()` gives the nested plain-Python form of the JSON report; in a notebook it
    shows as a table.

    Attributes
    ----------
    classification : EdgeClassification
        The class of every edge (forward path, predictive IFP, communicative IFP, plant).
    pathways : PathwayCounts
        The pathway counts: ``realized`` (and ``allowed``, None without maps) as dicts over
        "forward", "predictive_ifp" and "communicative_ifp", their ratios and the links.
    memory : MemoryReport
        Memory cells per node (``cells_per_node``), link elements and the ``total``.
    causality : CausalityReport
        ``ok`` when the graph has no algebraic loop and every gain reads a lag its link can
        deliver; otherwise the ``violations``, port by port.
    realization : RealizationReport or None
        The largest deviation (``max_error``) of the executed closed loop from the designed maps,
        over every impulse and k = 0..T; None when it was not run (no plant, no maps, or
        ``realization_check=False``).
    blocks : dict of str to int
        Block counts by kind name ("SENSOR", "GAIN", "DELAY", ...).
    edges : dict of str to int
        Edge counts by class name ("FORWARD", "PREDICTIVE_IFP", "COMMUNICATIVE_IFP", "PLANT").
    method : str or None
        The method the graph records (None when it records none).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> report = mc.analyze(compiled.graph, compiled.maps)
    >>> report.pathways.realized
    {'forward': 4, 'predictive_ifp': 8, 'communicative_ifp': 32}
    >>> report.causality.ok, report.memory.total, report.blocks["LINK"]
    (True, 740, 32)
    >>> sorted(report.to_dict())
    ['causality', 'graph', 'memory', 'method', 'pathways', 'realization']
    """

    classification: EdgeClassification
    pathways: PathwayCounts
    memory: MemoryReport
    causality: CausalityReport
    realization: RealizationReport | None
    blocks: dict
    edges: dict
    method: str | None

    def __repr__(self) -> str:  # one line, for notebooks and logs (analysis/display.py)
        return analysis_repr(self)

    def _repr_html_(self) -> str:
        return analysis_html(self)

    def to_dict(self) -> dict:
        """Nested plain-Python dict (sorted keys, ints/floats/lists/None only), ready for json.dumps."""
        pw = self.pathways
        mem = self.memory
        real = self.realization
        out = {
            "method": self.method,
            "pathways": {
                "allowed": None if pw.allowed is None else {k: int(pw.allowed[k]) for k in PATHWAYS},
                "realized": {k: int(pw.realized[k]) for k in PATHWAYS},
                "ratio": {k: json_number(v) for k, v in pw.ratio.items()},
                "links": {k: (None if v is None else int(v)) for k, v in pw.links.items()},
                "sensor_sharing": {k: sensor_sharing(pw, k) for k in ("allowed", "realized")},
            },
            "memory": {
                "total": int(mem.total),
                "per_node": [int(v) for v in mem.cells_per_node],
                "cells_total": int(mem.cells_total),
                "link_elements": int(mem.link_elements),
                "redundancy": [int(v) for v in mem.redundancy],
            },
            "causality": {
                "ok": bool(self.causality.ok),
                "violations": list(self.causality.violations),
                "n_loops": int(self.causality.n_loops),
                "n_unavailable": int(self.causality.n_unavailable),
                "n_lag_mismatch": int(self.causality.n_lag_mismatch),
            },
            "realization": {
                "max_error": None if real is None else json_number(real.max_error),
                "steps": None if real is None else int(real.steps),
                "columns_checked": None if real is None else int(real.columns.size),
            },
            "graph": {"blocks": dict(self.blocks), "edges": dict(self.edges)},
        }
        return _sorted(out)


def sensor_sharing(pathways: PathwayCounts, which: str) -> int | None:
    """Sensor-sharing links (conventions section 5), `which` = "allowed" or "realized": the cross-node
    pairs read whose signal carries no internal feedback (sensed data, e.g. x_j of a node whose x-hat a
    tolerance stripped, or the x / w that LQR and M-Design links carry): every pair read minus the
    communicative IFPs. None where the counts are unavailable."""
    links = pathways.links.get(which)
    counts = pathways.allowed if which == "allowed" else pathways.realized
    if links is None or counts is None:
        return None
    return int(links) - int(counts["communicative_ifp"])


def pathway_table(forward, predictive, communicative, sensor_sharing, ratio) -> list:
    """The aligned table of allowed / realized pathway counts that both text reports print (state
    feedback: cli.format_report; output feedback: analysis/outfb.outfb_report), so that two reports
    compare by eye. Each argument is an (allowed, realized) pair of counts (ratio: IFP / forward,
    printed to 2 decimals); None reads "n/a" (e.g. allowed counts of a graph without its maps)."""
    def cell(v) -> str:
        if v is None:
            return "n/a"
        return f"{float(v):.2f}" if isinstance(v, float) else str(int(v))

    lines = ["  pathways                allowed   realized"]
    for label, (allowed, realized) in (("forward", forward), ("predictive IFP", predictive),
                                       ("communicative IFP", communicative), ("sensor-sharing links", sensor_sharing),
                                       ("IFP / forward", ratio)):
        lines.append(f"    {label:<20}{cell(allowed):>8}   {cell(realized):>8}")
    return lines


def realization_warning(max_error, price, max_gain) -> str | None:
    """A warning when executing the graph misses the designed maps by more than the compile tolerance
    promises (its price: the error of the kept gains, computed on the maps), else None. `max_error`:
    the realization check's (None: not run); `max_gain`: the largest |gain|, the problem's scale."""
    if max_error is None or price is None:
        return None
    allowed = 2.0 * float(price) + REALIZATION_SLACK * max(float(max_gain or 0.0), 1e-300)
    if not float(max_error) > allowed:
        return None
    return (f"executing the graph misses the designed maps by {float(max_error):.1e}, more than the tolerance's "
            f"price {float(price):.1e} promises: the graph does not implement the gains it kept (a graph edited "
            f"by hand, or a compiler bug); check it with 'mesocircuit check' and report it")


def realization_reference(approx: bool) -> str:
    """What the realization check compares the executed graph with: the maps, or for a design of
    approximate localization (synthesis/approx_local.py) its controller's own response, since the maps
    carry the designed Delta and are off the exact recursion."""
    return ("the designed controller's response (the maps carry Delta; approximate localization)" if approx
            else "the maps")


# the health pass's account of a loop whose kept gains are off feasibility (analysis/health.py)
_DEFECTS = re.compile(r"the kept gains violate feasibility at k = (.*?)"
                      r"(?: \((\d+) gains dropped by the tolerance\))?: (.*)\Z", re.S)


def approx_health_note(note: str) -> str:
    """The health note of a design of approximate localization: its loop's D_k are the designed Delta
    (not, as for an exact design, the defects of dropped gains), so say so; a note of another form is
    returned as it is."""
    found = _DEFECTS.match(note or "")
    if found is None:
        return note
    ks, dropped, rest = found.groups()
    also = f"; {dropped} gains dropped by the tolerance" if dropped else ""
    return f"the loop's D_k carry approximate localization's Delta (nonzero at k = {ks}{also}): {rest}"


def short_list(values, limit: int) -> str:
    """The first `limit` values, comma separated, with ", ..." when there are more (for printing)."""
    values = [int(v) for v in values]
    text = ", ".join(str(v) for v in values[:limit])
    return text + (", ..." if len(values) > limit else "")


def _sorted(obj):
    if isinstance(obj, dict):
        return {k: _sorted(obj[k]) for k in sorted(obj)}
    if isinstance(obj, list):
        return [_sorted(v) for v in obj]
    return obj


def deprecated_realization_flag(function: str, realization, realization_check):
    """`realization_check`, or the old keyword `realization` (bool) with a DeprecationWarning; both given:
    TypeError."""
    if realization is None:
        return realization_check
    if realization_check is not None:
        raise TypeError(f"{function}() got realization_check and its deprecated name realization; give "
                        f"realization_check only")
    import warnings

    warnings.warn(f"{function}(realization=...) is deprecated: the flag that runs the realization check is "
                  f"realization_check (realization names a circuit, as in compile_maps)", DeprecationWarning,
                  stacklevel=3)
    return realization


def analyze(graph: SignalGraph, maps=None, realization_check: bool | None = None, check: bool = True, *,
            realization=None) -> AnalysisReport:
    """Run every analysis pass on a compiled graph: classes, pathways, memory, causality, realization.

    Classifies every edge, counts the pathways (forward paths, predictive and communicative
    IFPs), measures the memory, checks causality and, when the graph has a plant block and `maps`
    are given, re-runs every impulse on the executor to measure how far the realized closed loop
    is from the designed maps. Without maps the map-dependent parts (the allowed counts, the
    realization check) are None.

    Parameters
    ----------
    graph : SignalGraph
        A compiled graph (``CompiledController.graph``).
    maps : ClosedLoopMaps, optional
        The maps the graph was compiled from (``CompiledController.maps``).
    realization_check : bool, optional
        Run the realization check (None: when the graph is causal; False: never).
    check : bool, default True
        Check the derived classes against what the compiler intended; a mismatch (a compiler
        bug) raises ClassificationMismatch.
    realization : bool, optional
        Deprecated name of `realization_check` (a DeprecationWarning; `realization` names a circuit
        everywhere else, as in ``compile_maps(maps, realization="wires")``).

    Returns
    -------
    AnalysisReport
        Every pass's result: classification, pathways, memory, causality and realization.

    Raises
    ------
    TypeError
        `graph` is not a SignalGraph.
    InputError
        `maps` whose method or sizes do not match the graph's.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> report = mc.analyze(compiled.graph, compiled.maps)
    >>> report.pathways.realized["forward"], report.pathways.realized["predictive_ifp"]
    (4, 8)
    >>> report.realization.max_error < 1e-8      # the graph realizes the designed maps
    True
    >>> mc.analyze(compiled.graph).realization is None    # no maps, no realization check
    True
    """
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"analyze needs a SignalGraph (from compile_maps), got {type(graph).__name__}")
    realization_check = deprecated_realization_flag("analyze", realization, realization_check)
    chains = trace_chains(graph)   # shared by every pass below (computed once)
    classification = classify_edges(graph, check=check, chains=chains)
    pathways = count_pathways(graph, maps, classification=classification, chains=chains)
    mem = memory(graph, chains=chains)
    causality = check_causality(graph, chains=chains)
    can_run = graph.plant_block is not None and maps is not None
    want = causality.ok if realization_check is None else bool(realization_check)
    real = check_realization(graph, maps) if (want and can_run) else None
    names = listed_kind_names(graph.kind)   # SENSE (or a registered kind) only where the graph holds one
    blocks = {k: int(c) for k, c in zip(names, np.bincount(graph.kind, minlength=len(names)))}
    return AnalysisReport(classification=classification, pathways=pathways, memory=mem, causality=causality,
                          realization=real, blocks=blocks, edges=dict(classification.counts),
                          method=pathways.method)
