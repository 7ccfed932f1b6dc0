"""Column-wise assembly of the H2 SLS / M-Design problem: column j of (R, M) is the response to a
disturbance at state j and involves only the states within the support radius of j (plus the
boundary rows that must stay zero). Each column is an equality-constrained least-squares problem.

`assemble_column` builds the local problem (variables only on support entries); the column-wise
solver factors its KKT system directly, the monolithic solver hands all columns to cvxpy at once.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from mesocircuit.synthesis.plant import Plant, actuators_of_nodes, states_of_nodes
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["ColumnContext", "LocalColumn", "assemble_column", "solve_column_kkt", "ColumnInfeasible"]


class ColumnInfeasible(Exception):
    """Raised inside a worker when one column's constraints are inconsistent."""

    def __init__(self, column: int, residual: float):
        super().__init__(f"column {column} infeasible (constraint residual {residual:.3g})")
        self.column = column
        self.residual = residual


@dataclass(frozen=True, eq=False)
class ColumnContext:
    """Everything a worker needs to assemble any column; picklable and shared by all columns."""

    A_csr: sp.csr_array
    A_csc: sp.csc_array
    B_csr: sp.csr_array
    B_csc: sp.csc_array
    Q: sp.csr_array
    Ru: sp.csr_array
    state_node: np.ndarray
    node_states: sp.csr_array      # n_nodes x n_states incidence
    node_actuators: sp.csr_array   # n_nodes x n_inputs incidence
    node_hops: sp.csr_array        # node hop table (hop + 1) within the largest support radius
    radius_R: np.ndarray           # radius of R(k), k = 0..T
    radius_M: np.ndarray           # radius of M(k), k = 0..T
    T: int
    fir: bool
    m0_free: bool                  # M-Design (causal): M(0) is a decision variable

    @classmethod
    def build(cls, plant: Plant, problem: SynthesisProblem, node_hops: sp.csr_array,
              Q: sp.csr_array, Ru: sp.csr_array) -> "ColumnContext":
        T = problem.T
        radius = problem.radius(np.arange(T + 1))
        m0_free = problem.method == "mdesign" and problem.causal
        radius_M = radius.copy()
        if not m0_free:
            radius_M[0] = -1.0  # M(0) = 0: nothing allowed
        return cls(
            A_csr=plant.A, A_csc=sp.csc_array(plant.A), B_csr=plant.B, B_csc=sp.csc_array(plant.B),
            Q=Q, Ru=Ru, state_node=plant.state_node,
            node_states=states_of_nodes(plant), node_actuators=actuators_of_nodes(plant),
            node_hops=node_hops, radius_R=radius, radius_M=radius_M, T=T, fir=problem.fir, m0_free=m0_free,
        )


@dataclass
class LocalColumn:
    """The local problem of one column: minimize z' H z / 2 subject to C z = b, with z stacking
    r_k (k = 1..T) on their supports and m_k (k = k0..T) on theirs."""

    column: int
    H: np.ndarray
    C: np.ndarray
    b: np.ndarray
    var_kind: np.ndarray   # 0 = R entry, 1 = M entry
    var_k: np.ndarray
    var_row: np.ndarray    # global state index (R) or actuator index (M)


def _gather(incidence: sp.csr_array, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (states or actuators) living at `nodes`, with the position of their node."""
    starts, stops = incidence.indptr[nodes], incidence.indptr[nodes + 1]
    counts = stops - starts
    owner = np.repeat(np.arange(nodes.size), counts)
    idx = incidence.indices[np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(counts.sum())]
    return idx, owner


def assemble_column(ctx: ColumnContext, j: int) -> LocalColumn:
    T = ctx.T
    v = ctx.state_node[j]
    row = slice(ctx.node_hops.indptr[v], ctx.node_hops.indptr[v + 1])
    nodes = ctx.node_hops.indices[row]
    node_hop = ctx.node_hops.data[row].astype(float) - 1.0
    sup_states, owner = _gather(ctx.node_states, nodes)
    sup_hop = node_hop[owner]
    act, a_owner = _gather(ctx.node_actuators, nodes)
    act_hop = node_hop[a_owner]
    order = np.argsort(act)
    act, act_hop = act[order], act_hop[order]

    # every row any support column can touch through A or B belongs to the local problem
    touched = [sup_states, _csc_rows(ctx.A_csc, sup_states), _csc_rows(ctx.B_csc, act)]
    local = np.unique(np.concatenate(touched))
    hop_local = np.full(local.size, np.inf)
    hop_local[np.searchsorted(local, sup_states)] = sup_hop

    A_loc = _dense_block(ctx.A_csr, local, local)
    B_loc = _dense_block(ctx.B_csr, local, act)
    Q_loc = _dense_block(ctx.Q, local, local)
    Ru_loc = _dense_block(ctx.Ru, act, act)

    ks = np.arange(T + 1)
    maskR = hop_local[None, :] <= ctx.radius_R[:, None]     # (T+1, nl); row 0 unused (R(0) = 0)
    maskM = act_hop[None, :] <= ctx.radius_M[:, None]        # (T+1, na)
    maskR[0] = False

    # variable layout: r_1..r_T then m_0..m_T, each on its support
    r_cnt = maskR.sum(axis=1)
    m_cnt = maskM.sum(axis=1)
    r_off = np.concatenate([[0], np.cumsum(r_cnt)])
    n_r = int(r_off[-1])
    m_off = n_r + np.concatenate([[0], np.cumsum(m_cnt)])
    n_var = int(m_off[-1])
    r_loc = [np.flatnonzero(maskR[k]) for k in ks]
    m_loc = [np.flatnonzero(maskM[k]) for k in ks]

    n_eq = T + (1 if ctx.fir else 0)
    nl = local.size
    C = np.zeros((n_eq * nl, n_var))
    b = np.zeros(n_eq * nl)
    jl = int(np.searchsorted(local, j))
    for e in range(n_eq):
        rows = slice(e * nl, (e + 1) * nl)
        if e < T:
            # r_{e+1} = A r_e + B m_e (+ e_j when e = 0)
            k_next = e + 1
            C[rows][np.asarray(r_loc[k_next]), r_off[k_next] + np.arange(r_cnt[k_next])] = 1.0
            k = e
        else:
            k = T  # FIR: A r_T + B m_T = 0
        sign = -1.0 if e < T else 1.0
        if k >= 1 and r_cnt[k]:
            C[rows, r_off[k]:r_off[k] + r_cnt[k]] = sign * A_loc[:, r_loc[k]]
        if m_cnt[k]:
            C[rows, m_off[k]:m_off[k] + m_cnt[k]] = sign * B_loc[:, m_loc[k]]
        if e == 0:
            b[jl] = 1.0
    keep = np.any(C != 0.0, axis=1) | (b != 0.0)
    C, b = C[keep], b[keep]

    H = np.zeros((n_var, n_var))
    for k in ks:
        if r_cnt[k]:
            sl = slice(r_off[k], r_off[k] + r_cnt[k])
            H[sl, sl] = 2.0 * Q_loc[np.ix_(r_loc[k], r_loc[k])]
        if m_cnt[k]:
            sl = slice(m_off[k], m_off[k] + m_cnt[k])
            H[sl, sl] = 2.0 * Ru_loc[np.ix_(m_loc[k], m_loc[k])]

    var_kind = np.concatenate([np.zeros(n_r, np.int8), np.ones(n_var - n_r, np.int8)])
    var_k = np.concatenate([np.repeat(ks, r_cnt), np.repeat(ks, m_cnt)])
    var_row = np.concatenate([local[np.concatenate(r_loc)] if n_r else np.zeros(0, np.int64),
                              act[np.concatenate(m_loc)] if n_var > n_r else np.zeros(0, np.int64)])
    return LocalColumn(column=j, H=H, C=C, b=b, var_kind=var_kind, var_k=var_k, var_row=var_row)


def _csc_rows(mat_csc: sp.csc_array, cols: np.ndarray) -> np.ndarray:
    if cols.size == 0:
        return np.zeros(0, dtype=np.int64)
    starts, stops = mat_csc.indptr[cols], mat_csc.indptr[cols + 1]
    return np.concatenate([mat_csc.indices[s:e] for s, e in zip(starts, stops)] + [np.zeros(0, np.int32)])


def _dense_block(mat: sp.csr_array, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    if rows.size == 0 or cols.size == 0:
        return np.zeros((rows.size, cols.size))
    return mat[rows][:, cols].toarray()


def solve_column_kkt(col: LocalColumn, tol: float = 1e-9) -> np.ndarray:
    """Solve the column's KKT system [H C'; C 0] [z; y] = [0; b] directly; verify the constraints."""
    n, p = col.H.shape[0], col.C.shape[0]
    K = np.zeros((n + p, n + p))
    K[:n, :n] = col.H
    K[:n, n:] = col.C.T
    K[n:, :n] = col.C
    rhs = np.concatenate([np.zeros(n), col.b])
    scale = max(1.0, float(np.abs(col.b).max(initial=0.0)))
    z = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            z = sla.solve(K, rhs, assume_a="sym", check_finite=False)[:n]
        except (sla.LinAlgError, ValueError):
            z = None
    if z is None or not np.all(np.isfinite(z)) or _violation(col, z) > tol * scale:
        # redundant or inconsistent constraints: fall back to the minimum-norm KKT solution
        sol = sla.lstsq(K, rhs, cond=1e-13, check_finite=False)[0]
        z = sol[:n]
        residual = _violation(col, z)
        if not np.all(np.isfinite(z)) or residual > 1e3 * tol * scale:
            raise ColumnInfeasible(col.column, residual)
    return z


def _violation(col: LocalColumn, z: np.ndarray) -> float:
    return float(np.abs(col.C @ z - col.b).max(initial=0.0))
