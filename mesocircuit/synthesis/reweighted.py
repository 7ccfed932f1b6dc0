"""The weighted H2 solves RFD's reweighting repeats (synthesis/rfd.py), with their setup built once: the hop
tables, the column context, the batched layout and the work plan are built per set of active actuators (it
changes a few times per run), and only the input weight R_u + diag(extra) changes between iterations. Where
every column has the same local problem (no locality, no speed or delay limit: each column's support is the
whole network), one KKT factorization serves every column per iteration (a multi-right-hand-side solve) instead
of one per column. Each solve is the same exact column-wise optimum `synthesize` computes (the same round-off
acceptance test; a column that fails it is redone by the per-column rank-revealing solver)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, NumericalError
from mesocircuit.synthesis.batched import batched_context, plan_batches, solve_columns
from mesocircuit.synthesis.classes import column_classes, expand_representatives
from mesocircuit.synthesis.columns import (FEASIBILITY_FACTOR, ColumnContext, ColumnInfeasible,
                                           ColumnNumericalFailure, assemble_column, solve_column_kkt)
from mesocircuit.synthesis.maps import maps_from_triplets
from mesocircuit.synthesis.plant import Plant
from mesocircuit.core.threads import one_blas_thread

__all__ = ["ReweightedH2", "actuator_subplant", "shares_one_problem", "solve_shared_columns"]

_EPS = float(np.finfo(float).eps)
_FAST_PATH_ACCURACY = 1e-11   # as columns.py: the refinement step must show the factorized solve accurate


def actuator_subplant(plant: Plant, keep: np.ndarray) -> Plant:
    """`plant` with only the actuators `keep` (columns of B, in their order)."""
    keep = np.asarray(keep, dtype=np.int64)
    return Plant(A=plant.A, B=sp.csr_array(plant.B[:, keep]), state_node=plant.state_node,
                 actuator_node=plant.actuator_node[keep], topology=plant.topology, name=plant.name,
                 node_labels=plant.node_labels, dt=plant.dt, discretization=plant.discretization)


class ReweightedH2:
    """`solve(act, weight)`: the H2 design (R, M lists of CSR, k = 0..T) of `plant` with the actuators `act`
    only (indices, in order) and the input weight `weight` (their R_u block plus the reweighting's diagonal)."""

    def __init__(self, plant: Plant, problem, Q: sp.csr_array, wide_hops: sp.csr_array, node_hops: sp.csr_array,
                 share_identical: bool = True):
        """`wide_hops`, `node_hops`: the hop tables of radius rmax + 1 and rmax (as synthesize builds them)."""
        self.plant, self.problem, self.Q, self.share = plant, problem, Q, share_identical
        self.wide, self.node_hops = wide_hops, node_hops
        self._key, self._setup = None, None

    def _prepare(self, act: np.ndarray):
        key = act.tobytes()
        if self._key == key:
            return self._setup
        plant = self.plant if act.size == self.plant.n_inputs else actuator_subplant(self.plant, act)
        ctx = ColumnContext.build(plant, self.problem, self.node_hops, self.Q,
                                  sp.csr_array(sp.identity(act.size, format="csr")))
        if not self.problem.directed:
            ctx = batched_context(ctx, plant, self.wide)
        # the variables and constraints every column shares (its weights are set per solve), or False
        shared = shares_one_problem(ctx) and assemble_column(ctx, 0)
        self._key, self._setup = key, (plant, ctx, shared)
        return self._setup

    def solve(self, act: np.ndarray, weight) -> tuple[list, list]:
        act = np.asarray(act, dtype=np.int64)
        plant, ctx, shared = self._prepare(act)
        Ru = sp.csr_array(sp.diags_array(np.asarray(weight, float)) if np.ndim(weight) == 1 else weight)
        ctx = replace(ctx, Ru=Ru)
        try:
            if shared is not False:
                with one_blas_thread():   # threaded BLAS on these sizes only loses, above all on a busy machine
                    triplets = solve_shared_columns(ctx, plant.n_states, shared)
            else:
                triplets = self._solve_columns(ctx, plant)
        except ColumnInfeasible as exc:
            raise InfeasibleError(f"no closed loop meets the constraints for a disturbance at state {exc.column} "
                                  f"with these actuators") from None
        except ColumnNumericalFailure as exc:
            raise NumericalError(f"numerical failure, not an infeasibility: {exc}") from None
        return maps_from_triplets(triplets, plant, self.problem.T)

    def _solve_columns(self, ctx, plant):
        n = plant.n_states
        if self.share and not self.problem.directed:
            classes = column_classes(plant, ctx.Q, ctx.Ru, float(ctx.radius_R.max()), self.wide)
        else:
            classes = column_classes(plant, ctx.Q, ctx.Ru, np.inf, self.wide)
        reps = classes.representative
        chunks = plan_batches(ctx.layout, reps, ctx.T) if ctx.layout is not None else [reps]
        parts = [solve_columns(ctx, c) for c in chunks]
        triplets = tuple(np.concatenate(p) for p in zip(*parts))
        if classes.n_classes < n:
            triplets = expand_representatives(classes, plant, reps, triplets)
        return triplets


def shares_one_problem(ctx) -> bool:
    """Whether every column's local problem has the same variables, constraints and Hessian: no batched layout,
    no sensing delay and every support radius infinite (no locality, no speed or delay limit), so each column's
    support is the whole network and only the right-hand side e_j differs."""
    return (ctx.layout is None and ctx.problem is None and bool(np.all(np.isinf(ctx.radius_R[1:])))
            and bool(np.all(np.isinf(ctx.radius_M[0 if ctx.m0_free else 1:]))))


def solve_shared_columns(ctx, n: int, first=None):
    """(kind, k, row, col, value) triplets of every column when `shares_one_problem(ctx)` (`first`: column 0's
    assembled problem, when the caller keeps it). Every column has the same variables, constraints and Hessian (supports are the whole network): one
    sparse LU of the KKT system [H C'; C 0] (C is block bidiagonal in time, so the factor stays sparse), n
    right-hand sides (e_j at equation 0), one refinement step; a column that fails the accuracy or round-off
    test (or every column, when the factorization fails) is redone by columns.solve_column_kkt."""
    from scipy.sparse.linalg import splu

    first = assemble_column(ctx, 0) if first is None else first
    H = _hessian(ctx, first)
    C = sp.csc_array(first.C)
    nv, p = H.shape[0], C.shape[0]
    at = np.full(n, -1)
    zero = np.flatnonzero(first.eq_k == 0)
    at[first.eq_row[zero]] = zero
    K = sp.csc_array(sp.block_array([[H, C.T], [C, None]], format="csc"))
    rhs = np.zeros((nv + p, n))
    good = at >= 0
    rhs[nv + at[good], np.flatnonzero(good)] = 1.0
    Z = np.zeros((nv, n))
    ok = np.zeros(n, dtype=bool)
    with np.errstate(all="ignore"):
        try:
            lu = splu(K)
            sol = lu.solve(rhs)
            correction = lu.solve(rhs - K @ sol)
        except RuntimeError:   # exactly singular (redundant constraints): the rank-revealing path decides
            sol = None
        if sol is not None and np.all(np.isfinite(sol)) and np.all(np.isfinite(correction)):
            Z = sol[:nv] + correction[:nv]
            size = np.maximum(np.abs(Z).max(axis=0, initial=0.0), np.finfo(float).tiny)
            ok = np.abs(correction[:nv]).max(axis=0, initial=0.0) <= _FAST_PATH_ACCURACY * size
            B = rhs[nv:]
            miss = np.abs(C @ Z - B).max(axis=0, initial=0.0)
            row_sum = float(np.abs(C).sum(axis=1).max(initial=0.0)) if C.nnz else 0.0
            # columns.feasibility_tolerance with |C|_inf computed once (|b|_inf = 1)
            ok &= miss <= FEASIBILITY_FACTOR * _EPS * (row_sum * np.abs(Z).max(axis=0, initial=0.0) + 1.0)
    ok &= good
    for j in np.flatnonzero(~ok):
        Z[:, j] = solve_column_kkt(assemble_column(ctx, int(j)))
    return (np.tile(first.var_kind, n), np.tile(first.var_k, n), np.tile(first.var_row, n),
            np.repeat(np.arange(n, dtype=np.int64), nv), Z.T.ravel())


def _hessian(ctx, first) -> sp.csc_array:
    """The column's H for the current weights: diagonal (2 Q, 2 R_u on the supports) when both weights are,
    else the assembled one."""
    q, r = ctx.Q.diagonal(), ctx.Ru.diagonal()
    if (ctx.Q - sp.diags_array(q)).count_nonzero() == 0 and (ctx.Ru - sp.diags_array(r)).count_nonzero() == 0:
        return sp.csc_array(sp.diags_array(2.0 * np.where(first.var_kind == 0, q[first.var_row],
                                                          r[np.where(first.var_kind == 1, first.var_row, 0)])))
    return sp.csc_array(assemble_column(ctx, 0).H)
