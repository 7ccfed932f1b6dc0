"""Execution of a SignalGraph with its plant: a reference interpreter (block by block, in topological
order of the delay-free connections) and a vectorized executor (the step lowered once to a few sparse
matrices). Both implement the per-step semantics in graph/ir.py and return the same Trace.

The schedule is derived from the graph: an edge is delay-free when its source has direct feedthrough
(SignalGraph.has_feedthrough); plants, unit delays and links of latency >= 1 output stored state, so
they start every step already known. A cycle of delay-free edges is an algebraic loop (GraphError).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from mesocircuit.errors import GraphError, InputError
from mesocircuit.graph.ir import BlockKind, Role, SignalGraph

__all__ = ["Trace", "LoweredGraph", "simulate", "simulate_batch", "lower", "delay_free_schedule"]

EXECUTORS = ("vectorized", "reference")


@dataclass(frozen=True, eq=False)
class Trace:
    """Signals of one closed-loop run of `steps` steps from x(0) = 0 with all delays/links at 0.

    x        (steps, n_states)   x[t] = x(t), t = 0..steps-1 (so x[0] = 0)
    x_final  (n_states,)         x(steps), the state after the last step
    u        (steps, n_inputs)   u[t] = u(t), the plant input (sum of the edges into each plant port)
    dhat     (steps, n_states)   dhat[t, i] = output of the Role.DELTA summer with index i;
                                 a whole column is NaN where no such summer exists
    xhat     (steps, n_states)   xhat[t, i] = output of the Role.XHAT summer with index i; 0 if none
    executor                     which executor produced it ("vectorized" or "reference")

    From simulate_batch every array gains a leading batch axis: x (batch, steps, n_states), etc.
    """

    x: np.ndarray
    x_final: np.ndarray
    u: np.ndarray
    dhat: np.ndarray
    xhat: np.ndarray
    executor: str

    @property
    def steps(self) -> int:
        return int(self.x.shape[-2])


@dataclass(frozen=True, eq=False)
class LoweredGraph:
    """One step of graph + plant as sparse matrices over the work vector

        v = [z; w; y; 0]   z = [x; memory cells] (n_z)   w (n_states)   y = summer outputs (n_summers)

    Memory cells: a block of latency L (unit delay: L = 1; link: L = latency >= 1) owns L consecutive
    cells, cell k (k = 1..L) holding its input at t - k; its output is cell L (`cell_block`, `cell_lag`
    per cell c, which is z index n_states + c). Gains, sensors, actuators and latency-0 links have one
    input, so each is folded into its readers as a coefficient times one entry of v; only summers are
    materialized (no fill-in: every matrix row has one entry per edge it sums).

    A step: for each stage s, y_s = stages[s] @ v (a stage reads w, z and earlier stages only), then
    [z(t+1); u(t)] = update @ v. `y_block` is the summer block behind each y entry; `dhat_at[i]` /
    `xhat_at[i]` index v for the DELTA / XHAT summer of state i (the trailing zero where absent;
    `dhat_present` says which). `nnz` counts every nonzero multiplied per step.

    Phi, Gamma, C, D expand the same step into the classic form z(t+1) = Phi z + Gamma w and
    [u; dhat; xhat](t) = C z + D w (built on first access; expanding shared summers costs fill-in)."""

    stages: tuple
    update: sp.csr_array
    n_states: int
    n_inputs: int
    cell_block: np.ndarray
    cell_lag: np.ndarray
    y_block: np.ndarray
    dhat_at: np.ndarray
    xhat_at: np.ndarray
    dhat_present: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(self.cell_block.size)

    @property
    def n_z(self) -> int:
        """Length of the state z: plant states plus memory cells."""
        return self.n_states + self.n_cells

    @property
    def n_summers(self) -> int:
        return int(self.y_block.size)

    @property
    def n_v(self) -> int:
        return self.n_z + self.n_states + self.n_summers + 1

    @property
    def nnz(self) -> int:
        """Nonzeros multiplied in one vectorized step (all stages and the update)."""
        return int(sum(m.nnz for m in self.stages) + self.update.nnz)

    @cached_property
    def _expanded(self) -> tuple[sp.csr_array, sp.csr_array]:
        # forward substitution over the stages: each summer as a map of [z; w] alone
        nzw = self.n_z + self.n_states
        ymap = sp.csr_array((0, nzw))
        for stage in self.stages:
            done = ymap.shape[0]
            rows = stage[:, :nzw] + stage[:, nzw:nzw + done] @ ymap
            ymap = sp.vstack([ymap, rows], format="csr")
        ymap = sp.vstack([ymap, sp.csr_array((1, nzw))], format="csr")   # the trailing zero of v
        full = sp.csr_array(self.update[:, :nzw] + self.update[:, nzw:] @ ymap)
        pick = np.r_[self.dhat_at, self.xhat_at] - nzw
        traced = sp.vstack([full[self.n_z:], ymap[pick]], format="csr")
        return full[:self.n_z], sp.csr_array(traced)

    @property
    def Phi(self) -> sp.csr_array:
        return sp.csr_array(self._expanded[0][:, :self.n_z])

    @property
    def Gamma(self) -> sp.csr_array:
        return sp.csr_array(self._expanded[0][:, self.n_z:])

    @property
    def C(self) -> sp.csr_array:
        """Rows [u (n_inputs); dhat (n_states); xhat (n_states)] over z."""
        return sp.csr_array(self._expanded[1][:, :self.n_z])

    @property
    def D(self) -> sp.csr_array:
        return sp.csr_array(self._expanded[1][:, self.n_z:])


# ------------------------------------------------------------------ public entry points

def simulate(graph: SignalGraph | LoweredGraph, w, steps: int | None = None,
             executor: str = "vectorized") -> Trace:
    """Run graph + plant on disturbances `w` (shape (steps, n_states), w[t] = w(t)) from rest.

    `steps` defaults to len(w); if given, w must have exactly that many rows. `executor` is
    "vectorized" (sparse lowered step; default) or "reference" (block-by-block interpreter). A
    LoweredGraph (from lower(graph)) may be passed instead of the graph to skip lowering again."""
    if executor not in EXECUTORS:
        raise InputError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if isinstance(graph, LoweredGraph):
        if executor != "vectorized":
            raise InputError("a LoweredGraph runs only on the vectorized executor; pass the SignalGraph "
                             "to use the reference interpreter")
        low = graph
        n = low.n_states
    else:
        n = _closed_loop(graph)[0]
    W = _check_disturbance(w, n, steps, batched=False)
    if executor == "reference":
        return _interpret(graph, W)
    if not isinstance(graph, LoweredGraph):
        low = lower(graph)
    return _unbatch(_run_lowered(low, W[None]))


def simulate_batch(graph: SignalGraph | LoweredGraph, w, steps: int | None = None) -> Trace:
    """Vectorized runs of many disturbance sequences, lowered once: w has shape
    (batch, steps, n_states) and every Trace array gains a leading batch axis."""
    if isinstance(graph, LoweredGraph):
        low = graph
    else:
        low = lower(graph)
    W = _check_disturbance(w, low.n_states, steps, batched=True)
    # all sequences advance together: one sparse x dense product per stage and step (measured
    # 10-20% cheaper per sequence than separate mat-vecs at 8-64 sequences on the 500-node ring)
    return _run_lowered(low, W)


def delay_free_schedule(graph: SignalGraph) -> list[np.ndarray]:
    """Topological levels of the feedthrough blocks over the delay-free edges: every block in level
    l reads only stored state, sources, and blocks of levels < l. Raises GraphError on an algebraic
    loop, naming its blocks port by port (the exception's `cycle` holds the block ids)."""
    ft = graph.has_feedthrough()
    nb = graph.n_blocks
    src = graph.src.astype(np.int64)
    dst = graph.dst.astype(np.int64)
    inner = ft[src] & ft[dst]
    s, d = src[inner], dst[inner]
    adj = sp.csr_array((np.ones(s.size, dtype=np.int8), (s, d)), shape=(nb, nb))
    # counted on the CSR pattern, where parallel edges (one signal into two summer ports) are one entry
    indeg = np.bincount(adj.indices, minlength=nb)
    frontier = np.flatnonzero(ft & (indeg == 0))
    done = np.zeros(nb, dtype=bool)
    levels = []
    # Kahn's algorithm one whole level at a time: a handful of NumPy calls per level, not per block
    while frontier.size:
        levels.append(frontier)
        done[frontier] = True
        starts, ends = adj.indptr[frontier], adj.indptr[frontier + 1]
        succ = adj.indices[_ranges(starts, ends)].astype(np.int64)
        if succ.size == 0:
            break
        indeg -= np.bincount(succ, minlength=nb)
        cand = np.unique(succ)
        frontier = cand[indeg[cand] == 0]
    stuck = ft & ~done
    if np.any(stuck):
        _raise_algebraic_loop(graph, s, d, stuck)
    return levels


def lower(graph: SignalGraph) -> LoweredGraph:
    """Lower graph + plant to the staged sparse step (see LoweredGraph). Built once, vectorized per
    topological level (a few NumPy calls per level, none per block)."""
    n, m, A, B = _closed_loop(graph)
    levels = delay_free_schedule(graph)
    nb = graph.n_blocks
    kind = graph.kind
    summer = kind == BlockKind.SUMMER
    cells = _memory_cells(graph, n)
    nz = n + cells.count
    nzw = nz + n

    src = graph.src.astype(np.int64)
    dst = graph.dst.astype(np.int64)
    coef = _edge_coefficients(graph)
    state_col = _state_column(graph, src, cells, n, nz)     # -1 where the source is instantaneous

    # Fold single-input feedthrough blocks: block b = mult[b] * (v[root] if root < nzw, else the
    # output of summer root - nzw). stage[b]: the summer stage b waits for (0: none).
    in_edge = np.full(nb, -1, dtype=np.int64)
    single = ~summer[dst] & (kind[dst] != BlockKind.PLANT)
    in_edge[dst[single]] = np.flatnonzero(single)
    root = np.full(nb, -1, dtype=np.int64)
    mult = np.zeros(nb)
    stage = np.zeros(nb, dtype=np.int64)
    root[summer] = nzw + np.flatnonzero(summer)
    mult[summer] = 1.0
    summer_in = np.flatnonzero(summer[dst])
    summer_in = summer_in[np.argsort(dst[summer_in], kind="stable")]

    def edge_source(e):
        """(root, multiplier, stage) an edge delivers, from the already-folded source blocks."""
        s_ = src[e]
        stored = state_col[e] >= 0
        return (np.where(stored, state_col[e], root[s_]), np.where(stored, 1.0, mult[s_]),
                np.where(stored, 0, stage[s_]))

    summer_dst = dst[summer_in]
    for level in levels:
        folded = level[~summer[level]]
        e = in_edge[folded]
        r, mu, st = edge_source(e)
        root[folded], mult[folded], stage[folded] = r, coef[e] * mu, st
        sums = level[summer[level]]
        if sums.size:
            lo, hi = np.searchsorted(summer_dst, sums.min()), np.searchsorted(summer_dst, sums.max(), "right")
            e = summer_in[lo:hi]
            e = e[np.isin(dst[e], sums)]
            _, _, st = edge_source(e)
            need = np.zeros(sums.size, dtype=np.int64)
            np.maximum.at(need, np.searchsorted(sums, dst[e]), st)   # levels are sorted block ids
            stage[sums] = need + 1                # a summer waits one stage past its latest input

    # y holds summers ordered by stage, so each stage is a contiguous block of v
    sum_blocks = np.flatnonzero(summer)
    y_block = sum_blocks[np.lexsort((sum_blocks, stage[sum_blocks]))]
    y_pos = np.full(nb, -1, dtype=np.int64)
    y_pos[y_block] = nzw + np.arange(y_block.size)
    zero = nzw + y_block.size                         # the always-zero last entry of v
    nv = zero + 1

    def edge_terms(e):
        r, mu, _ = edge_source(e)
        col = np.where(r < nzw, r, y_pos[np.maximum(r - nzw, 0)])
        return col, coef[e] * mu

    col, val = edge_terms(summer_in)
    Y = sp.csr_array((val, (y_pos[dst[summer_in]] - nzw, col)), shape=(y_block.size, nv))
    bounds = np.searchsorted(stage[y_block], np.arange(1, stage[y_block].max(initial=0) + 2))
    stages = tuple(sp.csr_array(Y[bounds[i]:bounds[i + 1]]) for i in range(bounds.size - 1))

    # update rows: x(t+1) = A x + B u + w; cell 1 of each block <- its input; cell k <- cell k-1;
    # then u itself (rows nz..nz+m-1), so the same product yields the traced plant input
    into_plant = np.flatnonzero(kind[dst] == BlockKind.PLANT)
    col, val = edge_terms(into_plant)
    U = sp.csr_array((val, (graph.dst_port[into_plant].astype(np.int64), col)), shape=(m, nv))
    into_cell = np.flatnonzero(cells.rank[dst] >= 0)
    col, val = edge_terms(into_cell)
    heads = cells.start[cells.rank[dst[into_cell]]]
    shift = np.flatnonzero(cells.lag > 1)
    cell_rows = sp.csr_array((np.r_[val, np.ones(shift.size)], (np.r_[heads, shift] - n, np.r_[col, shift - 1])),
                             shape=(cells.count, nv))
    plant_rows = sp.hstack([A, sp.csr_array((n, cells.count)), sp.identity(n, format="csr"),
                            sp.csr_array((n, nv - nzw))], format="csr") + B @ U
    update = sp.vstack([plant_rows, cell_rows, U], format="csr")

    delta_blk, xhat_blk = _traced_blocks(graph, n)
    return LoweredGraph(stages=tuple(_tidy(s_) for s_ in stages), update=_tidy(update), n_states=n,
                        n_inputs=m, cell_block=cells.block_of, cell_lag=cells.lag_of, y_block=y_block,
                        dhat_at=np.where(delta_blk >= 0, y_pos[delta_blk], zero),
                        xhat_at=np.where(xhat_blk >= 0, y_pos[xhat_blk], zero), dhat_present=delta_blk >= 0)


# ------------------------------------------------------------------ checks

def _closed_loop(graph) -> tuple[int, int, sp.csr_array, sp.csr_array]:
    """(n_states, n_inputs, A, B) of a graph the executors can run: a SignalGraph (validated when it
    was built) with a plant block and the plant matrices in graph.plant."""
    if not isinstance(graph, SignalGraph):
        raise InputError(f"simulate needs a SignalGraph (from GraphBuilder.build or compile_maps), "
                         f"got {type(graph).__name__}")
    if graph.plant_block is None:
        raise InputError("the graph has no plant block, so there is nothing to close the loop with; "
                         "compile with the plant (compile_maps(..., plant_block=True)) or add a "
                         "BlockKind.PLANT block")
    if not graph.plant.has_matrices:
        raise InputError("the graph's PlantInfo has no plant matrices A and B; the executors read "
                         "x(t+1) = A x + B u + w from graph.plant.A and graph.plant.B")
    return graph.n_states, graph.n_inputs, graph.plant.A, graph.plant.B


def _check_disturbance(w, n: int, steps, batched: bool) -> np.ndarray:
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)):
            raise InputError(f"steps must be a whole number >= 1, got {steps!r}")
        if steps < 1:
            raise InputError(f"steps must be >= 1, got {steps}")
    want = "(batch, steps, n_states)" if batched else "(steps, n_states)"
    try:
        W = np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"w must be a numeric array of shape {want}: {exc}") from None
    ndim = 3 if batched else 2
    rows = str(steps) if steps is not None else "steps"
    expected = f"(batch, {rows}, {n})" if batched else f"({rows}, {n})"
    if W.ndim != ndim or W.shape[-1] != n or (steps is not None and W.shape[-2] != steps):
        hint = ""
        if W.ndim == ndim - 1 and W.shape[-1:] == (n,):
            hint = " (one row per step: add the steps axis, e.g. w[None] for a single step)"
        elif W.ndim == ndim and W.shape[-2] == n and W.shape[-1] != n:
            hint = " (it looks transposed: pass w.T)" if not batched else " (it looks transposed)"
        raise InputError(f"w must have shape {want} = {expected}, got {W.shape}{hint}")
    if W.shape[-2] < 1:
        raise InputError("steps must be >= 1, but w has no rows")
    if not np.all(np.isfinite(W)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(W))[0])
        raise InputError(f"w contains NaN or inf (first at index {bad}); disturbances must be finite")
    return W


# ------------------------------------------------------------------ lowering pieces

@dataclass(frozen=True)
class _Cells:
    """Memory-cell layout: per cell block (delay, link of latency >= 1) its first state index."""

    blocks: np.ndarray      # cell blocks, in block order
    start: np.ndarray       # state index of each cell block's cell 1
    latency: np.ndarray     # L of each cell block
    rank: np.ndarray        # per graph block: position in `blocks` (-1 elsewhere)
    block_of: np.ndarray    # per cell: owning block
    lag_of: np.ndarray      # per cell: k (it holds the block's input at t - k)
    lag: np.ndarray         # per state index (length nz): k for cells, 0 for plant states

    @property
    def count(self) -> int:
        return int(self.block_of.size)


def _memory_cells(graph: SignalGraph, n: int) -> _Cells:
    lat = graph.latency()
    blocks = np.flatnonzero(~graph.has_feedthrough() & (graph.kind != BlockKind.PLANT))
    L = lat[blocks]
    start = n + np.r_[0, np.cumsum(L)[:-1]].astype(np.int64) if blocks.size else np.zeros(0, np.int64)
    rank = np.full(graph.n_blocks, -1, dtype=np.int64)
    rank[blocks] = np.arange(blocks.size)
    block_of = np.repeat(blocks, L)
    lag_of = np.arange(block_of.size) - np.repeat(start - n, L) + 1
    return _Cells(blocks=blocks, start=start, latency=L, rank=rank, block_of=block_of, lag_of=lag_of,
                  lag=np.r_[np.zeros(n, np.int64), lag_of])


def _edge_coefficients(graph: SignalGraph) -> np.ndarray:
    """What each edge contributes per unit of its source: the sign into a summer, the gain's value
    into a gain, 1 into anything else (ir.py: signs are used by summers only)."""
    dk = graph.kind[graph.dst]
    return np.where(dk == BlockKind.SUMMER, graph.sign.astype(np.float64),
                    np.where(dk == BlockKind.GAIN, graph.value[graph.dst], 1.0))


def _state_column(graph: SignalGraph, src, cells: _Cells, n: int, nz: int) -> np.ndarray:
    """Column of v = [z; w; ...] that a stored-state source delivers: plant x_i -> i, plant w_i -> nz + i,
    a cell block -> its last cell (input at t - L); -1 for instantaneous sources."""
    col = np.full(src.size, -1, dtype=np.int64)
    plant = graph.kind[src] == BlockKind.PLANT
    port = graph.src_port.astype(np.int64)
    col[plant] = np.where(port[plant] < n, port[plant], nz + port[plant] - n)
    cell = cells.rank[src] >= 0
    r = cells.rank[src[cell]]
    col[cell] = cells.start[r] + cells.latency[r] - 1
    return col


def _traced_blocks(graph: SignalGraph, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per state i: the DELTA summer and the XHAT summer whose index is i (-1 where none)."""
    out = []
    for role in (Role.DELTA, Role.XHAT):
        blk = graph.blocks_of(BlockKind.SUMMER, role)
        idx = graph.index[blk].astype(np.int64)
        bad = (idx < 0) | (idx >= n)
        if np.any(bad):
            b = int(blk[bad][0])
            raise GraphError(f"{graph.block_name(b)} (block {b}) is a {role.name} summer with state index "
                             f"{int(graph.index[b])}, outside 0..{n - 1}; set index to the state it serves")
        uniq, counts = np.unique(idx, return_counts=True)
        if np.any(counts > 1):
            i = int(uniq[counts > 1][0])
            names = ", ".join(graph.block_name(b) for b in blk[idx == i])
            raise GraphError(f"state {i} has {int(counts[counts > 1][0])} {role.name} summers ({names}); "
                             f"each state needs at most one")
        per_state = np.full(n, -1, dtype=np.int64)
        per_state[idx] = blk
        out.append(per_state)
    return out[0], out[1]


def _tidy(M) -> sp.csr_array:
    M = sp.csr_array(M)
    M.sum_duplicates()
    M.eliminate_zeros()
    M.sort_indices()
    return M


def _ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, e) for each pair, without a Python loop."""
    lengths = ends - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts - np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    return np.arange(total) + offsets


def _raise_algebraic_loop(graph: SignalGraph, s: np.ndarray, d: np.ndarray, stuck: np.ndarray):
    # every unscheduled block has an unscheduled delay-free predecessor (else Kahn would have freed
    # it), so walking predecessors from any of them must close a cycle
    keep = stuck[s] & stuck[d]
    s, d = s[keep], d[keep]
    pred = sp.csr_array((np.ones(s.size, dtype=np.int8), (d, s)), shape=(graph.n_blocks,) * 2)
    b = int(np.flatnonzero(stuck)[0])
    seen: dict[int, int] = {}
    path: list[int] = []
    while b not in seen:
        seen[b] = len(path)
        path.append(b)
        b = int(pred.indices[pred.indptr[b]])
    cycle = path[seen[b]:][::-1]          # predecessor walk reversed: signal-flow order
    hops = []
    for a, c in zip(cycle, cycle[1:] + cycle[:1]):
        e = int(np.flatnonzero((graph.src == a) & (graph.dst == c))[0])
        hops.append(f"{graph.port_name(a, int(graph.src_port[e]), True)} -> "
                    f"{graph.port_name(c, int(graph.dst_port[e]), False)}")
    nodes = sorted({int(graph.node[x]) for x in cycle})
    err = GraphError(
        f"algebraic loop: {len(cycle)} blocks (nodes {nodes}) depend on each other within one step, "
        f"so no evaluation order exists:\n  " + "\n  ".join(hops)
        + "\n  break it with a unit delay (z^-1) or a link of latency >= 1 somewhere on the loop")
    err.cycle = tuple(cycle)
    raise err


# ------------------------------------------------------------------ vectorized run

def _run_lowered(low: LoweredGraph, W: np.ndarray) -> Trace:
    """W: (batch, steps, n). Per step: one product per stage and one for the update, in place on v
    (v has one column per sequence; a single sequence stays 1-D, on scipy's plain mat-vec)."""
    batch, steps, n = W.shape
    m, nz = low.n_inputs, low.n_z
    nzw = nz + n
    ends = np.cumsum([s.shape[0] for s in low.stages], dtype=np.int64) + nzw
    stages = [(int(e - s.shape[0]), int(e), s) for s, e in zip(low.stages, ends)]
    update, dhat_at, xhat_at = low.update, low.dhat_at, low.xhat_at
    shape = (steps, batch) if batch > 1 else (steps,)
    X, U = np.empty(shape[:1] + (n,) + shape[1:]), np.empty(shape[:1] + (m,) + shape[1:])
    dhat, xhat = np.empty_like(X), np.empty_like(X)
    v = np.zeros((low.n_v,) + shape[1:])
    Wt = np.ascontiguousarray(W.transpose(1, 2, 0)) if batch > 1 else W[0]   # (steps, n[, batch])
    for t in range(steps):
        X[t] = v[:n]
        v[nz:nzw] = Wt[t]
        for a, b, stage in stages:
            v[a:b] = stage @ v
        r = update @ v
        v[:nz] = r[:nz]
        U[t] = r[nz:]
        dhat[t] = v[dhat_at]
        xhat[t] = v[xhat_at]
    dhat[:, ~low.dhat_present] = np.nan

    def to_batch(a):
        return np.ascontiguousarray(np.moveaxis(a, -1, 0)) if batch > 1 else a[None]

    x_final = v[:n].T.copy() if batch > 1 else v[None, :n].copy()
    return Trace(x=to_batch(X), x_final=x_final, u=to_batch(U), dhat=to_batch(dhat), xhat=to_batch(xhat),
                 executor="vectorized")


def _unbatch(tr: Trace) -> Trace:
    return Trace(x=tr.x[0], x_final=tr.x_final[0], u=tr.u[0], dhat=tr.dhat[0], xhat=tr.xhat[0],
                 executor=tr.executor)


# ------------------------------------------------------------------ reference interpreter

def _interpret(graph: SignalGraph, W: np.ndarray) -> Trace:
    """Block by block, each step: stored-state blocks emit, feedthrough blocks evaluate in schedule
    order, then the plant and every delay/link take in their inputs. Deliberately plain Python: it
    is the executable form of the ir.py semantics that the vectorized executor is checked against."""
    n, m, A, B = _closed_loop(graph)
    order = [int(b) for lv in delay_free_schedule(graph) for b in lv]
    kinds = [BlockKind(int(k)) for k in graph.kind]
    plant = graph.plant_block
    values = graph.value.tolist()
    inputs: list[list[tuple[int, int, int]]] = [[] for _ in range(graph.n_blocks)]
    plant_in: list[list[tuple[int, int]]] = [[] for _ in range(m)]
    for s, sport, d, dport, sign in zip(graph.src.tolist(), graph.src_port.tolist(), graph.dst.tolist(),
                                        graph.dst_port.tolist(), graph.sign.tolist()):
        if d == plant:
            plant_in[dport].append((s, sport))
        else:
            inputs[d].append((s, sport, sign))
    lat = graph.latency().tolist()
    fifo = {b: deque([0.0] * lat[b], maxlen=lat[b]) for b in range(graph.n_blocks)
            if kinds[b] in (BlockKind.DELAY, BlockKind.LINK) and lat[b] >= 1}
    delta_blk, xhat_blk = _traced_blocks(graph, n)

    steps = W.shape[0]
    xs, us = np.zeros((steps, n)), np.zeros((steps, m))
    dhat, xhat = np.full((steps, n), np.nan), np.zeros((steps, n))
    x = np.zeros(n)
    out = [0.0] * graph.n_blocks
    for t in range(steps):
        plant_out = np.r_[x, W[t]].tolist()

        def read(s, sport):
            return plant_out[sport] if s == plant else out[s]

        for b, q in fifo.items():
            out[b] = q[0]                       # the input of L steps ago
        for b in order:
            kind = kinds[b]
            if kind == BlockKind.SUMMER:
                out[b] = sum(sign * read(s, sp_) for s, sp_, sign in inputs[b])
            elif kind == BlockKind.GAIN:
                s, sp_, _ = inputs[b][0]
                out[b] = values[b] * read(s, sp_)
            else:                               # sensor, disturbance sensor, actuator, latency-0 link
                s, sp_, _ = inputs[b][0]
                out[b] = read(s, sp_)
        u = np.array([sum(read(s, sp_) for s, sp_ in plant_in[p]) for p in range(m)])
        for b, q in fifo.items():
            s, sp_, _ = inputs[b][0]
            q.append(read(s, sp_))
        xs[t], us[t] = x, u
        for i in range(n):
            if delta_blk[i] >= 0:
                dhat[t, i] = out[delta_blk[i]]
            if xhat_blk[i] >= 0:
                xhat[t, i] = out[xhat_blk[i]]
        x = A @ x + B @ u + W[t]
    return Trace(x=xs, x_final=x, u=us, dhat=dhat, xhat=xhat, executor="reference")
