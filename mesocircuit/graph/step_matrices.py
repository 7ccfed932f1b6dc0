"""Lowering of a SignalGraph with its plant to one step of sparse matrices (the vectorized executor's
form, see LoweredGraph), built once and vectorized per topological level. What a block does comes
from its kind's declaration (graph/kinds.py): summers are materialized, single-input feedthrough
blocks are folded into their readers as a coefficient, blocks of latency >= 1 own memory cells."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.ir import Role, SignalGraph
from mesocircuit.graph.kinds import kind_is
from mesocircuit.graph.loops import delay_free_schedule

__all__ = ["LoweredGraph", "ExpandedStep", "lower", "closed_loop", "traced_blocks"]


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

    expand() turns the same step into the classic form z(t+1) = Phi z + Gamma w and
    [u; dhat; xhat](t) = C z + D w (expanding shared summers costs fill-in; nothing is cached, so
    call expand() once when you need several of them; the Phi, Gamma, C, D properties expand anew)."""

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

    def expand(self) -> "ExpandedStep":
        """The step as z(t+1) = Phi z + Gamma w, [u; dhat; xhat](t) = C z + D w."""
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
        traced = sp.csr_array(sp.vstack([full[self.n_z:], ymap[pick]], format="csr"))
        step = full[:self.n_z]
        nz = self.n_z
        return ExpandedStep(Phi=sp.csr_array(step[:, :nz]), Gamma=sp.csr_array(step[:, nz:]),
                            C=sp.csr_array(traced[:, :nz]), D=sp.csr_array(traced[:, nz:]))

    @property
    def Phi(self) -> sp.csr_array:
        return self.expand().Phi

    @property
    def Gamma(self) -> sp.csr_array:
        return self.expand().Gamma

    @property
    def C(self) -> sp.csr_array:
        """Rows [u (n_inputs); dhat (n_states); xhat (n_states)] over z."""
        return self.expand().C

    @property
    def D(self) -> sp.csr_array:
        return self.expand().D


@dataclass(frozen=True, eq=False)
class ExpandedStep:
    """LoweredGraph.expand(): z(t+1) = Phi z + Gamma w; [u; dhat; xhat](t) = C z + D w."""

    Phi: sp.csr_array
    Gamma: sp.csr_array
    C: sp.csr_array
    D: sp.csr_array




def lower(graph: SignalGraph) -> LoweredGraph:
    """Lower graph + plant to the staged sparse step (see LoweredGraph). Built once, vectorized per
    topological level (a few NumPy calls per level, none per block)."""
    n, m, A, B = closed_loop(graph)
    levels = delay_free_schedule(graph)
    nb = graph.n_blocks
    kind = graph.kind
    summer = kind_is(kind, "evaluation", "sum")
    is_plant = kind_is(kind, "evaluation", "plant")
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
    single = ~summer[dst] & ~is_plant[dst]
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
    into_plant = np.flatnonzero(is_plant[dst])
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

    delta_blk, xhat_blk = traced_blocks(graph, n)
    return LoweredGraph(stages=tuple(_tidy(s_) for s_ in stages), update=_tidy(update), n_states=n,
                        n_inputs=m, cell_block=cells.block_of, cell_lag=cells.lag_of, y_block=y_block,
                        dhat_at=np.where(delta_blk >= 0, y_pos[delta_blk], zero),
                        xhat_at=np.where(xhat_blk >= 0, y_pos[xhat_blk], zero), dhat_present=delta_blk >= 0)


# ------------------------------------------------------------------ pieces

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
    blocks = np.flatnonzero((lat >= 1) & (~kind_is(graph.kind, "evaluation", "plant")))
    L = lat[blocks]
    start = n + np.r_[0, np.cumsum(L)[:-1]].astype(np.int64) if blocks.size else np.zeros(0, np.int64)
    rank = np.full(graph.n_blocks, -1, dtype=np.int64)
    rank[blocks] = np.arange(blocks.size)
    block_of = np.repeat(blocks, L)
    lag_of = np.arange(block_of.size) - np.repeat(start - n, L) + 1
    return _Cells(blocks=blocks, start=start, latency=L, rank=rank, block_of=block_of, lag_of=lag_of,
                  lag=np.r_[np.zeros(n, np.int64), lag_of])


def _edge_coefficients(graph: SignalGraph) -> np.ndarray:
    """What each edge contributes per unit of its source: the sign into a summed input, the
    destination's declared coefficient (graph/kinds.py: a gain's value, 1 for wires) otherwise."""
    summed = kind_is(graph.kind[graph.dst], "evaluation", "sum")
    return np.where(summed, graph.sign.astype(np.float64), graph.coefficient()[graph.dst])


def _state_column(graph: SignalGraph, src, cells: _Cells, n: int, nz: int) -> np.ndarray:
    """Column of v = [z; w; ...] that a stored-state source delivers: plant x_i -> i, plant w_i -> nz + i,
    a cell block -> its last cell (input at t - L); -1 for instantaneous sources."""
    col = np.full(src.size, -1, dtype=np.int64)
    plant = kind_is(graph.kind[src], "evaluation", "plant")
    port = graph.src_port.astype(np.int64)
    col[plant] = np.where(port[plant] < n, port[plant], nz + port[plant] - n)
    cell = cells.rank[src] >= 0
    r = cells.rank[src[cell]]
    col[cell] = cells.start[r] + cells.latency[r] - 1
    return col


def traced_blocks(graph: SignalGraph, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per state i: the DELTA summer and the XHAT summer whose index is i (-1 where none)."""
    out = []
    for role in (Role.DELTA, Role.XHAT):
        blk = np.flatnonzero(kind_is(graph.kind, "evaluation", "sum") & (graph.role == role))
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


def closed_loop(graph) -> tuple[int, int, sp.csr_array, sp.csr_array]:
    """(n_states, n_inputs, A, B) of a graph the executors can run: a SignalGraph (validated when it
    was built) with a plant block and the plant matrices in graph.plant."""
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"simulate needs a SignalGraph (from GraphBuilder.build or compile_maps), "
                        f"got {type(graph).__name__}")
    if graph.plant_block is None:
        raise InputError("the graph has no plant block, so there is nothing to close the loop with; "
                         "compile with the plant (compile_maps(..., plant_block=True)) or add a "
                         "BlockKind.PLANT block")
    if not graph.plant.has_matrices:
        raise InputError("the graph's PlantInfo has no plant matrices A and B; the executors read "
                         "x(t+1) = A x + B u + w from graph.plant.A and graph.plant.B")
    return graph.n_states, graph.n_inputs, graph.plant.A, graph.plant.B
