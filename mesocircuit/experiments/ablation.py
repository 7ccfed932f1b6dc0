"""Ablation of pathways: which IFPs the implemented SLS loop needs. From the compiled graph, remove
(a) each class at once (all predictive IFPs, all communicative IFPs, the forward paths of one
actuator), (b) each node's predictive IFP, (c) each communicative link j -> i, and report for each
whether the ablated implementation is internally stable (spectral radius) and its H2 cost relative
to the intact one.

The definition of an ablation is the graph pass `graph.edit.remove_blocks` (`AblationResult.graph_of`
returns the ablated graph); the numbers come from one batched low-rank computation over all the
ablations (experiments/loop.py), which the tests check against direct simulation of the ablated
graphs on the vectorized executor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.experiments.ablation_measures import CONVERGENCE_TOL, removal_costs, removal_radii
from mesocircuit.experiments.ablation_size import check_ablation_size, start_horizon
from mesocircuit.experiments.display import ablation_entry_repr, ablation_html, ablation_repr
from mesocircuit.experiments.loop import ImplementedLoop, RemovalSet, implemented_loop
from mesocircuit.graph.edit import remove_blocks
from mesocircuit.graph.ir import Role, SignalGraph
from mesocircuit.graph.kinds import Evaluation, ValueKind, kind_is

__all__ = ["Ablation", "AblationResult", "ablate", "ablate_blocks", "ablation_targets", "MAX_HORIZON",
           "STABILITY_MARGIN"]

MAX_HORIZON = 16384
# a loop is called stable when its spectral radius is below 1 - this
STABILITY_MARGIN = 1e-9


@dataclass(frozen=True, eq=False)
class Ablation:
    """One removal: `group` is "classes", "nodes" or "links"; `removed` says what was cut;
    `gains` the graph block ids of the removed gains; `stable`, `spectral_radius` of the ablated
    implementation; `cost_ratio` its H2 cost / the intact H2 (None when unstable); `horizon` the
    number of steps (DFT points) the sum of squared impulse responses ran over."""

    group: str
    removed: str
    gains: np.ndarray = field(repr=False)
    pathway: str | None = None
    node: int | None = None
    actuator: int | None = None
    source: int | None = None
    target: int | None = None
    stable: bool | None = None
    spectral_radius: float | None = None
    h2: float | None = None
    cost_ratio: float | None = None
    horizon: int | None = None
    converged: bool | None = None

    def __repr__(self) -> str:  # one line (experiments/display.py)
        return ablation_entry_repr(self)

    def to_dict(self) -> dict:
        out = {"removed": self.removed, "gains_removed": int(self.gains.size), "stable": self.stable,
               "spectral_radius": _num(self.spectral_radius), "cost_ratio": _num(self.cost_ratio),
               "h2": _num(self.h2), "horizon": self.horizon, "converged": self.converged}
        for key in ("pathway", "node", "actuator", "source", "target"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True, eq=False)
class AblationResult:
    """All ablations of one compiled SLS graph, with the intact loop's cost and spectral radius."""

    graph: SignalGraph = field(repr=False)
    maps: object = field(repr=False)      # the ClosedLoopMaps beside the graph (None if not given)
    classes: tuple
    nodes: tuple
    links: tuple
    intact_h2: float
    intact_spectral_radius: float
    horizon: int
    radius_method: str
    seconds: float
    # the intact loop's HealthReport (analysis/health.numerical_health), whose radius compile prints
    intact_health: object = field(default=None, repr=False)

    def __repr__(self) -> str:  # one line (experiments/display.py)
        return ablation_repr(self)

    def _repr_html_(self) -> str:
        return ablation_html(self)

    @property
    def intact_radius_text(self) -> str:
        """The intact radius with only its certain digits, as compile prints it (analysis/health.radius_text)."""
        from mesocircuit.analysis.health import radius_text

        h = self.intact_health
        if h is None:
            return radius_text(self.intact_spectral_radius)
        return radius_text(h.spectral_radius, *h.bounds, h.exact)

    @property
    def entries(self) -> tuple:
        return self.classes + self.nodes + self.links

    def graph_of(self, entry: Ablation) -> SignalGraph:
        """The ablated graph itself (the IR pass), e.g. to execute or draw it."""
        return remove_blocks(self.graph, entry.gains)

    def to_dict(self) -> dict:
        return {
            "schema": "mesocircuit.ablation/1",
            "intact": {"h2": _num(self.intact_h2), "spectral_radius": _num(self.intact_spectral_radius),
                       "stable": bool(self.intact_spectral_radius < 1 - STABILITY_MARGIN),
                       "horizon": self.horizon},
            "method": {"cost": "sum of squared impulse responses (every state, Q and R_u weighted) over the stated "
                               "horizon, computed in the frequency domain with low-rank updates of the intact loop; "
                               f"the horizon is doubled until it changes the cost by < {CONVERGENCE_TOL:g}",
                       "spectral_radius": self.radius_method},
            "classes": [e.to_dict() for e in self.classes],
            "nodes": [e.to_dict() for e in self.nodes],
            "links": [e.to_dict() for e in self.links],
        }


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if np.isfinite(v) else None


# ------------------------------------------------------------------ what to remove

def ablation_targets(graph: SignalGraph, loop: ImplementedLoop | None = None,
                     groups=("classes", "nodes", "links")) -> list[Ablation]:
    """The removals of the issue, as gain selections on `graph` (nothing is computed yet)."""
    loop = implemented_loop(graph) if loop is None else loop
    g = loop.gains
    blocks = loop.gain_block
    state_node = np.asarray(graph.plant.state_node)
    actuator_node = np.asarray(graph.plant.actuator_node)
    reader = graph.node[blocks].astype(np.int64)
    xhat = np.flatnonzero(kind_is(graph.kind, "evaluation", Evaluation.SUM) & (graph.role == Role.XHAT))
    has_xhat = np.zeros(graph.n_states, dtype=bool)
    has_xhat[graph.index[xhat].astype(np.int64)] = True
    src_node = state_node[g.col]
    is_r = g.matrix == 0
    comm = (reader != src_node) & has_xhat[g.col]
    out: list[Ablation] = []
    if "classes" in groups:
        out.append(Ablation("classes", f"all predictive IFPs: every R gain ({int(is_r.sum())}), so x-hat = 0 at "
                                       f"every node", blocks[is_r], pathway="predictive_ifp"))
        pairs = unique(src_node[comm] * graph.n_nodes + reader[comm])
        out.append(Ablation("classes", f"all communicative IFPs: every gain reading another node's delta-hat "
                                       f"({int(comm.sum())} gains on {pairs.size} links)", blocks[comm],
                            pathway="communicative_ifp"))
        for p in unique(g.row[~is_r]):
            sel = (~is_r) & (g.row == p)
            out.append(Ablation("classes", f"forward paths of actuator {int(p)} at node {int(actuator_node[p])} "
                                           f"(u{int(p)} = 0; {int(sel.sum())} M gains)", blocks[sel],
                                pathway="forward", actuator=int(p), node=int(actuator_node[p])))
    if "nodes" in groups:
        for i in unique(reader[is_r]):
            sel = is_r & (reader == i)
            out.append(Ablation("nodes", f"predictive IFP of node {int(i)} ({int(sel.sum())} R gains)", blocks[sel],
                                pathway="predictive_ifp", node=int(i)))
    if "links" in groups:
        key = src_node * graph.n_nodes + reader
        for pair in unique(key[comm]):
            j, i = divmod(int(pair), graph.n_nodes)
            sel = comm & (key == pair)
            out.append(Ablation("links", f"communicative link {j} -> {i} ({int(sel.sum())} gains at node {i} "
                                         f"reading delta-hat of node {j})", blocks[sel],
                                pathway="communicative_ifp", source=j, target=i))
    return out


# ------------------------------------------------------------------ the experiment

def ablate(target, groups=("classes", "nodes", "links"), *, maps=None,
           max_horizon: int = MAX_HORIZON, spec=None) -> AblationResult:
    """Ablate the pathways of an SLS controller: remove gains, measure the cost and the stability.

    Each ablation removes a set of gain blocks from the implemented loop and measures its
    infinite-horizon H2 cost relative to the intact loop, and its spectral radius. The groups:
    "classes" (every predictive IFP, every communicative IFP, every forward path, ...), "nodes"
    (each node's predictive IFP) and "links" (each communicative IFP j -> i).

    Parameters
    ----------
    target : Spec, Result, CompiledController or SignalGraph
        A Spec (synthesized and compiled at its tolerance), a `run` result, a compiled controller,
        or a compiled graph with its plant block (then pass `maps`).
    groups : sequence of {"classes", "nodes", "links"}, default all three
        Which lists to compute.
    maps : ClosedLoopMaps, optional
        The maps beside a SignalGraph target, for the cost weights (without them Q = I,
        R_u = 1e-6 I).
    max_horizon : int, default 16384
        The longest horizon the infinite-horizon cost may be summed over before a removal counts
        as not converged.
    spec : Spec, optional
        The Spec a compiled target was built from (a Spec or Result target brings its own): an
        unstable intact loop is then refused with remedies re-solved and checked.

    Returns
    -------
    AblationResult
        ``classes``, ``nodes`` and ``links``: tuples of Ablation (``removed``, ``gains``,
        ``cost_ratio``, ``spectral_radius``, ``stable``, ...); ``intact_h2``,
        ``intact_spectral_radius``, ``seconds``; ``to_dict()``.

    Raises
    ------
    TypeError
        A target of another type.
    InputError
        A method other than SLS, an unknown group, or an intact loop that is not stable.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> result = mc.ablate(mc.load_spec(mc.example_path("paper_ring.toml")), groups=("classes",))
    >>> len(result.classes), round(result.intact_spectral_radius, 2)
    (6, 0.6)
    >>> first = result.classes[0]
    >>> first.removed[:24], first.stable        # the loop needs its predictive IFPs
    ('all predictive IFPs: eve', False)
    """
    start = time.perf_counter()
    graph, maps = _graph_of(target, maps)
    unknown = set(groups) - {"classes", "nodes", "links"}
    if unknown:
        raise InputError(f"unknown ablation group(s) {sorted(unknown)}; choose from classes, nodes, links")
    loop = implemented_loop(graph, maps)
    return _evaluate(graph, maps, loop, ablation_targets(graph, loop, groups), max_horizon, start,
                     design=spec if spec is not None else _spec_of(target))


def _spec_of(target):
    """The Spec behind an ablation target (a Spec, or a PipelineResult's), else None: with it an unstable
    intact loop gets remedies re-solved and checked."""
    from mesocircuit.spec import Spec

    spec = target if isinstance(target, Spec) else getattr(target, "spec", None)
    return spec if isinstance(spec, Spec) else None


def ablate_blocks(target, removals: dict, *, maps=None, max_horizon: int = MAX_HORIZON) -> AblationResult:
    """Ablate the gain blocks of your own choice, and measure the cost and the stability.

    Measured as `ablate` measures its groups; an empty selection measures the intact loop by the
    same computation.

    Parameters
    ----------
    target : Spec, Result, CompiledController or SignalGraph
        As for `ablate`.
    removals : dict of str to sequence of int
        A description -> the ids of the R or M gain blocks to remove (block ids of the graph).
    maps : ClosedLoopMaps, optional
        The maps beside a SignalGraph target.
    max_horizon : int, default 16384
        As for `ablate`.

    Returns
    -------
    AblationResult
        The results in ``result.classes`` (pathway "custom"), in the order given.

    Raises
    ------
    TypeError
        A target of another type.
    InputError
        An id that is not an R or M gain block of the graph.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> result = mc.ablate_blocks(compiled, {"intact": []})
    >>> entry = result.classes[0]
    >>> entry.removed, entry.pathway, round(entry.cost_ratio, 6), entry.stable
    ('intact', 'custom', 1.0, True)
    """
    start = time.perf_counter()
    graph, maps = _graph_of(target, maps)
    loop = implemented_loop(graph, maps)
    is_gain = np.zeros(graph.n_blocks, dtype=bool)
    is_gain[loop.gain_block] = True
    entries = []
    for label, blocks in removals.items():
        blocks = np.asarray(blocks, dtype=np.int64).ravel()
        if blocks.size and (blocks.min() < 0 or blocks.max() >= graph.n_blocks or not np.all(is_gain[blocks])):
            raise InputError(f"removal '{label}': every id must be an R or M gain block of the graph")
        entries.append(Ablation("classes", str(label), unique(blocks), pathway="custom"))
    return _evaluate(graph, maps, loop, entries, max_horizon, start)


def _evaluate(graph, maps, loop, entries, max_horizon, start, design=None) -> AblationResult:
    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.core.threads import one_blas_thread

    index_of = {int(b): i for i, b in enumerate(loop.gain_block)}
    removals = [_removal(loop, entry.gains, index_of) for entry in entries]
    # many small dense products: one BLAS thread is faster (and gives the same bits on every run)
    with one_blas_thread():
        spec = loop.spectra(start_horizon(loop.T))
        first = loop.removal_h2(spec, removals)
        health = numerical_health(graph)   # the intact loop: compile's health line, one path for every command
        radii, radius_method, rho0 = removal_radii(loop, removals, first[2], health)
        if not rho0 < 1 - STABILITY_MARGIN:
            raise InputError(_unstable_intact(health, design))
        stable = radii < 1 - STABILITY_MARGIN
        h2, horizon, converged, intact, intact_N = removal_costs(loop, removals, stable, max_horizon, spec, first)
    done = []
    for entry, rad, st, cost, hz, conv in zip(entries, radii, stable, h2, horizon, converged):
        fields_ = {f: getattr(entry, f) for f in ("group", "removed", "gains", "pathway", "node", "actuator",
                                                   "source", "target")}
        done.append(Ablation(**fields_, stable=bool(st), spectral_radius=float(rad),
                             h2=float(cost) if st else None, cost_ratio=float(cost / intact) if st else None,
                             horizon=int(hz) if st else None, converged=bool(conv) if st else None))
    by = {name: tuple(e for e in done if e.group == name) for name in ("classes", "nodes", "links")}
    return AblationResult(graph=graph, maps=maps, classes=by["classes"], nodes=by["nodes"], links=by["links"],
                          intact_h2=float(intact), intact_spectral_radius=float(rho0), horizon=int(intact_N),
                          radius_method=radius_method, seconds=time.perf_counter() - start, intact_health=health)


def _graph_of(target, maps=None):
    """(graph, maps) of an ablation target, each size-checked before the loop is built (a Spec before
    it is synthesized); the maps supply the cost weights."""
    from mesocircuit.realizations.compile import CompiledController

    if isinstance(target, SignalGraph):
        graph = target
    elif isinstance(target, CompiledController):
        graph, maps = target.graph, target.maps if maps is None else maps
    elif hasattr(target, "compiled") and isinstance(getattr(target, "compiled"), CompiledController):
        graph, maps = target.compiled.graph, target.compiled.maps if maps is None else maps
    else:
        from mesocircuit.spec.controller import compile_spec
        from mesocircuit.spec import Spec

        if not isinstance(target, Spec):
            raise TypeError(f"ablate needs a Spec, a PipelineResult, a CompiledController or a SignalGraph, "
                            f"got {type(target).__name__}")
        from mesocircuit.core.methods import Method

        if target.problem.method != Method.SLS:
            raise InputError(f"ablation removes internal feedback pathways, which only SLS controllers have; the "
                             f"spec asks for method '{target.problem.method}' (use method = \"sls\")")
        check_ablation_size(target.plant.n_states, target.plant.n_inputs, target.problem.T)
        built = compile_spec(target)
        graph, maps = built.graph, built.maps
    if graph.plant_block is None or not graph.plant.has_matrices:
        raise InputError("the graph has no plant block or plant matrices; compile with the plant "
                         "(compile_maps(..., plant_block=True))")
    check_ablation_size(graph.n_states, graph.n_inputs, _horizon_of(graph))
    return graph, maps


def _horizon_of(graph: SignalGraph) -> int:
    """T as experiments/loop.implemented_loop reads it (provenance, else the largest spectral index)."""
    if graph.provenance.horizon is not None:
        return int(graph.provenance.horizon)
    return int(graph.k[kind_is(graph.kind, "value", ValueKind.GAIN)].max(initial=1))


def _removal(loop: ImplementedLoop, blocks: np.ndarray, index_of: dict) -> RemovalSet:
    idx = np.array([index_of[int(b)] for b in blocks], dtype=np.int64)
    g = loop.gains
    return RemovalSet(matrix=g.matrix[idx], k=g.k[idx], row=g.row[idx], col=g.col[idx], value=g.value[idx])


def _unstable_intact(health, spec) -> str:
    """Why an unstable intact loop cannot be ablated, with remedies re-solved and checked when the spec is
    known (experiments/stability.py), as compile words it."""
    from mesocircuit.analysis.health import radius_text

    rho = radius_text(health.spectral_radius, *health.bounds, health.exact)
    head = (f"the intact implementation is not internally stable (spectral radius {rho}), so there is no cost to "
            f"compare ablations with")
    if spec is None or health.delta_radius is None:
        return f"{head}; compile its spec for remedies checked to stabilize it"
    from mesocircuit.experiments.stability import stability_advice

    return f"{head}; {stability_advice(spec).text}"
