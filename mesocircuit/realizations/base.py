"""The realization interface and its registry. A realization is one way of building a controller from
its closed-loop maps (conventions sections 4 and 8); its module owns, behind `RealizationBase`:

  candidate_gains(maps)   the gains it uses (the compile tolerance drops from these)
  lower(builder, maps, kept, plant_block)   its blocks and edges in the IR
  response(A, B, gains, steps)   what executing it gives, on the maps (no graph): x(k), u(k) per impulse
  read_gains(graph)       the one read-back of its gains from a graph (Gains triplets)
  health(graph)           the spectral radius of the loop it implements, from the graph's gains
  maps_needs, check_maps(maps)   what it reads off the maps beyond MAPS_PROTOCOL (the compile entry's protocol:
                          every map type of synthesis/ meets it), and the check of those maps
  realization_error(maps, kept)  the price of the compile tolerance: its response with the kept gains against the maps

`compile_maps` takes any maps some registered realization accepts (`realization_for_maps`).
A consumer (passes, report, viewer, codegen) that builds a realization's circuit its own way registers that
implementation here (`register_hook(realization, consumer, function)`, as nengo's builders register for their
type) and asks `hook_for(graph, consumer)`, never the realization's name. Hooks are registered in the
consumer's own layer by a module its package imports (analysis/outfb_report.py, viewer/outfb.py,
ccode/outfb.py), so the registry holds them before any consumer can ask; this layer never names a consumer.
Every pass, executor and exporter reaches a realization only through `realization_for(...)` /
`realization_of_graph(graph)`; adding a realization is adding a module and one `register` call (from another
package: an entry point of the group `mesocircuit.realizations`, loaded by realizations/plugins.py when first asked).

The registry is filled by the realization modules themselves, each calling `register` as it is imported;
the package (realizations/__init__.py) imports every built-in one, and Python runs a package before any
of its modules, so a lookup here always sees them all (this module imports none of them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import DEFAULT_REALIZATION, Method, Realization, declare_realization, realization_of

__all__ = ["Gains", "RealizationBase", "register", "realization_for", "realization_of_graph", "registered",
           "gains_from_blocks", "gain_blocks", "MAPS_PROTOCOL", "realization_for_maps", "check_closed_loop_maps",
           "realization_error", "register_hook", "hook_for", "read_gains", "response"]

# what every realization reads off the maps it compiles (every map type of synthesis/ has these);
# each realization lists the rest in its `maps_needs`
MAPS_PROTOCOL = ("plant", "problem", "horizon", "method", "R", "M")


@dataclass(frozen=True, eq=False)
class Gains:
    """Gains as arrays: `matrix` 0 = R (row = state) or 1 = M / K (row = actuator), spectral index
    `k` (0 for K), `row`, source state `col`, `value`."""

    matrix: np.ndarray
    k: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value: np.ndarray

    def subset(self, mask) -> "Gains":
        return Gains(self.matrix[mask], self.k[mask], self.row[mask], self.col[mask], self.value[mask])

    @property
    def size(self) -> int:
        return int(self.value.size)

    def elements(self, which: int, count: int, rows: int, cols: int, transposed: bool = False) -> list:
        """Spectral elements k = 0..count-1 of matrix `which` as CSR (rows x cols; transposed: their
        transposes, built directly from the triplets), zero where no gain exists."""
        shape = (cols, rows) if transposed else (rows, cols)
        out = [sp.csr_array(shape) for _ in range(count)]
        sel = self.matrix == which
        for k in unique(self.k[sel]):
            s = sel & (self.k == k)
            if 0 <= int(k) < count:
                ij = (self.col[s], self.row[s]) if transposed else (self.row[s], self.col[s])
                out[int(k)] = sp.csr_array((self.value[s], ij), shape=shape)
        return out

    def static(self, rows: int, cols: int, transposed: bool = False) -> sp.csr_array:
        """The K of a static realization (every matrix-1 gain, whatever its k)."""
        sel = self.matrix == 1
        ij = (self.col[sel], self.row[sel]) if transposed else (self.row[sel], self.col[sel])
        return sp.csr_array((self.value[sel], ij), shape=(cols, rows) if transposed else (rows, cols))


def gain_blocks(graph, roles: dict) -> np.ndarray:
    """Block ids of the graph's gain blocks (kinds whose value is a gain) whose role is a key of `roles`,
    in block order."""
    from mesocircuit.graph.kinds import ValueKind, kind_is

    gains = np.flatnonzero(kind_is(graph.kind, "value", ValueKind.GAIN))
    return gains[np.isin(graph.role[gains], [int(r) for r in roles])]


def gains_from_blocks(graph, roles: dict) -> Gains:
    """Gains of the graph's GAIN blocks whose role is a key of `roles` (role -> matrix 0 or 1), in
    block order: the one place a gain's matrix entry is read off a block (index, source, k, value)."""
    gains = gain_blocks(graph, roles)
    lookup = np.full(max([int(r) for r in roles] + [0]) + 1, -1, dtype=np.int8)
    for r, which in roles.items():
        lookup[int(r)] = which
    return Gains(matrix=lookup[graph.role[gains]].astype(np.int8), k=graph.k[gains].astype(np.int64),
                 row=graph.index[gains].astype(np.int64), col=graph.source[gains].astype(np.int64),
                 value=graph.value[gains].astype(np.float64))


class RealizationBase:
    """One realization (subclass it and `register` an instance). `name`: its Realization; `method`: the
    Method whose maps it builds; `psi_form`: its loop closes as x = R psi, u = M psi with
    psi = (I + Delta(z))^-1 w (conventions section 7), so the implemented-loop tools of
    experiments/loop.py (ablation) apply to it."""

    name: Realization
    method: Method
    psi_form: bool = False
    # what it reads off the maps beyond MAPS_PROTOCOL (state feedback's ClosedLoopMaps: the hop tables)
    maps_needs: tuple = ("state_hops", "actuator_hops", "radius")
    maps_title: str = "ClosedLoopMaps (from synthesize)"

    def accepts(self, maps) -> bool:
        """Do `maps` hold what this realization reads (MAPS_PROTOCOL and its maps_needs)?"""
        return all(hasattr(maps, f) for f in MAPS_PROTOCOL + tuple(self.maps_needs))

    def check_maps(self, maps) -> None:
        """InputError unless `maps` are maps this realization builds, with consistent sizes and finite entries."""
        if not self.accepts(maps):
            raise InputError(f"the {self.name.value} realization builds {self.maps_title}, got {type(maps).__name__}")
        check_closed_loop_maps(maps)

    def impulse_sources(self, maps, gains: Gains, horizon: int, steps: int) -> list:
        """[(weight, response generator)] whose weighted sum of x'Qx + u'R_u u over k is the implemented loop's H2
        (experiments/compare.py): one unit impulse per state in w (weight 1) for state feedback."""
        return [(1.0, self.response(maps.plant.A, maps.plant.B, gains, horizon, steps))]

    def realization_error(self, maps, kept: Gains) -> float:
        """The price of the compile tolerance: the largest deviation of its maps-level response with the `kept`
        gains from the designed maps (k <= T, every impulse)."""
        return realization_error(maps, kept, self)

    def candidate_gains(self, maps) -> Gains:
        raise NotImplementedError

    def lower(self, builder, maps, kept: Gains, plant_block: bool) -> None:
        raise NotImplementedError

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096):
        """Generator of (j0, j1, X, U): X[k], U[k] (k = 0..steps) CSR with one row per impulse
        w(0) = e_j, j = j0..j1-1 (row j - j0 of X[k] is x(k)^T)."""
        raise NotImplementedError

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        """The same response from spectral elements R, M (lists of CSR, k = 0..T; or their transposes)
        or the static K, as the maps hold them."""
        raise NotImplementedError

    # the gain roles its read-back takes (role -> matrix 0 = R or 1 = M / K)
    gain_roles: dict = {}

    def read_gains(self, graph) -> Gains:
        return gains_from_blocks(graph, self.gain_roles)

    def statespace_size(self, n: int, m: int, T: int) -> int:
        """States of the controller as a state-space system from x to u (interop.to_statespace)."""
        return 0

    def statespace(self, gains: Gains, n: int, m: int, T: int, plant):
        """(A, B, C, D) dense, of the controller from x (n) to u (m)."""
        raise InputError(f"the {self.name.value} realization has no x -> u state-space form")

    def health(self, graph):
        """realizations.health.HealthReport of the loop the graph implements (from its gains)."""
        raise NotImplementedError

    def designed_health(self, maps):
        """realizations.health.HealthReport of the loop its compiled controller of `maps` runs, from the maps
        (every gain kept: analysis.health.implementation_health)."""
        raise InputError(f"the {self.name.value} realization has no maps-level health; compile the maps and "
                         f"use numerical_health on the graph")

    def __repr__(self) -> str:
        return f"<realization {self.name.value} of {self.method.value} maps>"


_REGISTRY: dict[Realization, RealizationBase] = {}


def register(realization: RealizationBase) -> RealizationBase:
    """Add `realization` to the registry under its `name` (a new name is declared: core.methods); returns it."""
    if not isinstance(realization, RealizationBase):
        raise TypeError(f"register needs a RealizationBase, got {type(realization).__name__}")
    realization.name = declare_realization(realization.name, realization.method, getattr(realization, "title", None))
    held = _REGISTRY.get(realization.name)
    if held is not None and type(held) is not type(realization) and realization.name in tuple(Realization):
        raise ValueError(f"realization {realization.name.value!r} is built in; give yours its own name")
    _REGISTRY[realization.name] = realization
    return realization


def registered() -> tuple:
    """The registered realizations' names, in registration order."""
    return tuple(_REGISTRY)


def realization_for(method, realization=None) -> RealizationBase:
    """The realization module building `method`'s maps as `realization` (None: the method's default,
    patch for SLS). InputError for an unknown name or one that does not realize the method."""
    _find(realization)
    try:
        real = realization_of(realization, method)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if real not in _REGISTRY:
        raise InputError(f"realization {real.value!r} is not implemented yet; choose one of "
                         f"{', '.join(r.value for r in _REGISTRY if _REGISTRY[r].method == Method(method))}")
    return _REGISTRY[real]


def realization_of_graph(graph, what: str = "this pass") -> RealizationBase:
    """The realization a graph records (provenance.method and .realization; a graph without a
    recorded realization is its method's default). InputError when the graph records no method."""
    prov = graph.provenance
    if prov.method is None:
        raise InputError(f"{what} needs to know how the graph was built, but it records no synthesis method "
                         f"(a hand-built graph, or a file without provenance); compile it with compile_maps")
    real = getattr(prov, "realization", None)
    return realization_for(prov.method, DEFAULT_REALIZATION[Method(prov.method)] if real is None else real)


def read_gains(graph) -> Gains:
    """The gains a compiled graph holds, read back by the realization it records."""
    return realization_of_graph(graph, "read_gains").read_gains(graph)


def response(A, B, method, R, M, steps: int, K=None, transposed: bool = False, chunk: int = 4096,
             realization=None):
    """The maps-level response of `method`'s realization (default: its default one) on maps R, M (or
    the static K for LQR), as realizations/_response.py describes: a generator of (j0, j1, X, U)."""
    return realization_for(method, realization).response_of(A, B, R, M, K, steps, transposed, chunk)


# consumer hooks: (realization name, consumer) -> the consumer's implementation for that realization
_HOOKS: dict = {}


def register_hook(realization, consumer: str, function):
    """Register `function` as `consumer`'s implementation for `realization` (a Realization or its name): what
    the consumer module (analysis, viewer, codegen ...) does for that circuit instead of its default. Returns
    `function`, so it can decorate."""
    _HOOKS[(Realization(realization).value, str(consumer))] = function
    return function


def hook_for(graph, consumer: str, default=None):
    """`consumer`'s registered implementation for the realization `graph` records (a SignalGraph, or a
    Realization / its name), else `default` (a graph recording no method: `default`)."""
    if isinstance(graph, (str, Realization)):
        name = Realization(graph).value
    else:
        prov = graph.provenance
        if prov.method is None:
            return default
        real = getattr(prov, "realization", None)
        name = Realization(DEFAULT_REALIZATION[Method(prov.method)] if real is None else _find(real)).value
    return _HOOKS.get((name, str(consumer)), default)


def realization_for_maps(maps, realization=None) -> RealizationBase:
    """The realization building `maps` as `realization` (None: the default of the maps' method among the
    realizations that accept these maps: patch for SLS state feedback).
    TypeError for maps no registered realization accepts; InputError for an unknown method or name."""
    fits = [r for r in _REGISTRY.values() if r.accepts(maps)]
    if not fits:
        titles = list(dict.fromkeys(r.maps_title for r in _REGISTRY.values()))
        raise TypeError(f"compile_maps needs {' or '.join(titles)}, got {type(maps).__name__}")
    try:
        method = Method(maps.method)
    except ValueError:
        raise InputError(f"maps of method {maps.method!r} cannot be compiled; compile_maps lowers "
                         f"{', '.join(sorted(m.value for m in Method))}") from None
    if realization is None:
        own = [r for r in fits if r.method == method]
        default = [r for r in own if r.name == DEFAULT_REALIZATION[method]]
        if default or own:
            return (default or own)[0]
    return realization_for(method, realization)


def check_closed_loop_maps(maps) -> None:
    """InputError unless state feedback's ClosedLoopMaps have T+1 elements of R and M of the plant's sizes,
    finite, within the horizon limit (and a finite K of LQR)."""
    from mesocircuit.synthesis.maps import ClosedLoopMaps

    if not isinstance(maps, ClosedLoopMaps):
        raise InputError(f"compile_maps needs ClosedLoopMaps (from synthesize), got {type(maps).__name__}")
    _check_maps(maps)


def _check_maps(maps) -> None:
    from mesocircuit.realizations.size import check_horizon

    n, m = maps.n_states, maps.n_inputs
    check_horizon(maps.horizon)
    if len(maps.R) != len(maps.M):
        raise InputError(f"R has {len(maps.R)} spectral elements but M has {len(maps.M)}; both need T+1")
    for k, (r, mm) in enumerate(zip(maps.R, maps.M)):
        if r.shape != (n, n):
            raise InputError(f"R({k}) has shape {r.shape}, expected ({n}, {n})")
        if mm.shape != (m, n):
            raise InputError(f"M({k}) has shape {mm.shape}, expected ({m}, {n})")
        for name, mat in (("R", r), ("M", mm)):
            if not np.all(np.isfinite(mat.data)):
                raise InputError(f"{name}({k}) contains NaN or inf; re-run synthesis or fix the maps")
    if maps.method == Method.LQR:
        if maps.K is None or maps.K.shape != (m, n) or not np.all(np.isfinite(maps.K)):
            raise InputError(f"LQR maps need a finite gain K of shape ({m}, {n})")


# ------------------------------------------------------------------ price of the tolerance

def realization_error(maps, kept: Gains, real) -> float:
    """Largest |response - designed map| over k <= T (every impulse) after dropping gains; maps off the
    exact recursion (approximate localization) are compared as their controller responds (approx_local.py)."""
    from mesocircuit.synthesis.approx_local import designed_response

    T = maps.horizon
    blocks = real.response(maps.plant.A, maps.plant.B, kept, T, T)
    R, M = designed_response(maps, real)
    want_R = [sp.csr_array(r.T) for r in R]
    want_M = [sp.csr_array(x.T) for x in M]
    err = 0.0
    for j0, j1, X, U in blocks:
        for k in range(T + 1):
            for got, want in ((X[k], want_R[k]), (U[k], want_M[k])):
                diff = sp.csr_array(got - want[j0:j1])
                err = max(err, float(np.abs(diff.data).max(initial=0.0)))
    return err



def _find(name):
    """`name`, after loading the installed plugin of that name when no realization has it (realizations/plugins.py)."""
    if name is not None and str(name) not in _REGISTRY:
        from mesocircuit.realizations.plugins import load_plugin

        load_plugin(str(name), register, RealizationBase, lambda: tuple(_REGISTRY))
    return name
