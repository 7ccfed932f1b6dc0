"""Health of the implemented closed loop (conventions section 7): the pass over a compiled graph.

`numerical_health(graph)` is the loop the graph implements, always from the gains it kept: each realization
answers for its own circuit (`health(graph)`, realizations/base.py; the loops they share in
realizations/health.py, the radii in linalg/spectral.py and linalg/companion.py). `implementation_health(maps)`
is the designed loop, from the maps, as the realization that compiles them answers it. `radius_text` prints a
radius with only its certain digits.
"""

from __future__ import annotations

import math

from mesocircuit.analysis.structure import check_maps
from mesocircuit.core.methods import Method
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.linalg.spectral import SpectralRadius
from mesocircuit.realizations.base import realization_for_maps, realization_of_graph
from mesocircuit.realizations.health import HealthReport, health_report

__all__ = ["implementation_health", "numerical_health", "radius_text"]


def implementation_health(maps) -> HealthReport:
    """Health of the loop that runs the compiled controller of `maps` (a ClosedLoopMaps), from the maps: the
    answer of the realization compiling them (its `designed_health`)."""
    return realization_for_maps(maps).designed_health(maps)


def numerical_health(graph: SignalGraph, maps=None) -> HealthReport:
    """The numerical health of the loop a compiled graph implements: spectral radius and stability.

    Always computed from the gains the graph holds (read back by the realization it records)
    with the plant's A and B, so it describes what was compiled, dropped gains included. For a
    truncated SLS design it also reports the residual Delta = A R(T) + B M(T) and its spectral
    radius.

    Parameters
    ----------
    graph : SignalGraph
        A compiled graph with its plant (``CompiledController.graph``).
    maps : ClosedLoopMaps, optional
        When given, only checked to belong to the graph.

    Returns
    -------
    HealthReport
        ``spectral_radius`` (with ``bounds`` and ``exact``), ``stable``, ``truncated``,
        ``residual_norm``, ``delta_radius``, a ``note`` and a ``warning`` (None when healthy);
        NaN radius when the graph records no method, horizon or plant matrices.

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
    >>> health = mc.numerical_health(compiled.graph)
    >>> health.stable, round(health.spectral_radius, 2), health.truncated
    (True, 0.6, True)
    """
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"numerical_health needs a SignalGraph (from compile_maps), got {type(graph).__name__}")
    if maps is not None:
        check_maps(graph, maps, "numerical_health")
    method = graph.method
    plant = graph.plant
    fir = graph.provenance.fir
    horizon_unknown = method == Method.SLS and (fir is None or graph.provenance.horizon is None)
    if method is None or not plant.has_matrices or horizon_unknown:
        nothing = SpectralRadius(math.nan, 0.0, math.inf, False, "not computed: the graph records no method, "
                                 "horizon or fir flag, or no plant matrices A, B")
        truncated = False if method == Method.LQR else (None if method is None or fir is None else not fir)
        return health_report(method, truncated, None, None, nothing)
    return realization_of_graph(graph, "numerical_health").health(graph)


def radius_text(value, lower=None, upper=None, exact=True) -> str:
    """A spectral radius printed with only the digits that are certain: 4 decimals when its bracket is that
    tight, else the bracket rounded outward ("<= upper" when it reaches 0); "n/a" when unknown. The one
    formatter of every command that prints a radius (compile, check, compare, ablate, output feedback)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    value = float(value)
    lower = value if lower is None else float(lower)
    upper = value if upper is None else float(upper)
    if exact or upper - lower <= 5e-5:
        return f"{value:.4f}"
    if value == upper:          # the value is the rigorous upper bound (the Gelfand bracket)
        return f"<= {value:.4f}"
    if not math.isfinite(upper):
        return f">= {math.floor(lower * 1e4) / 1e4:.4f}"
    up = f"{math.ceil(upper * 1e4) / 1e4:.4f}"
    if lower <= 5e-5:
        return f"<= {up}"
    return f"in [{math.floor(lower * 1e4) / 1e4:.4f}, {up}]"
