"""Output-feedback SLS synthesis (conventions section 9): the measurement y = C x + v, the four closed-loop
maps R, N, M, L with their supports, the equality-constrained H2 least-squares problem they solve, its
exact solvers (one sparse KKT factorization; an independent dense cvxpy/Clarabel formulation), and the
frozen `OutputFeedbackMaps` result.

Index shift as in section 3: x(t) = sum_k R(k) w(t-k) + N(k) v(t-k), u(t) = sum_k M(k) w(t-k) + L(k) v(t-k),
so R(0) = N(0) = M(0) = 0 and L(0) (u(t) reads y(t)) may be nonzero.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.plant import Plant, receiver_hops
from mesocircuit.synthesis.problem import SynthesisProblem, comm_latency, support_radius
from mesocircuit.synthesis.scale import check_noise, check_sensor_entries

__all__ = ["Measurement", "measurement", "parse_sensed", "OutputFeedbackMaps", "OutputFeedbackSupports",
           "supports", "assemble", "QPData", "solve_kkt", "synthesize_output_feedback", "FAMILIES",
           "OUTFB_SOLVERS", "h2_cost", "solve_assembled", "feasible"]

FAMILIES = ("R", "N", "M", "L")
OUTFB_SOLVERS = ("auto", "admm", "sparse", "kkt", "cvxpy")
# "auto" uses the ADMM (outfb_admm) above this many unknowns, the exact sparse KKT below (and whenever
# the ADMM does not converge: the exact path then solves or diagnoses the problem)
ADMM_MIN_VARS = 20000
# ... and when its local problems are small: unknowns per column (of [R; M] and [N; L]) at most this
# (without locality every column spans the network and one dense local SVD costs more than the whole
# sparse KKT)
ADMM_MAX_LOCAL = 1000
# "auto" leaves plants whose local problems all differ (jittered) to the exact path up to this many unknowns
# (the exact path is faster there: 18 s against 90 s at ring(1000)); above it the exact factor outgrows memory
ADMM_EXACT_MAX_VARS = 1_000_000
# the dense cvxpy formulation holds (T + 1) n x n expressions per map: refuse it above this many states
CVXPY_MAX_STATES = 200


# ------------------------------------------------------------------ the measurement

_NOISE_NAMES = {"sigma_w": "process_noise sigma_w", "sigma_v": "measurement_noise sigma_v"}

@dataclass(frozen=True, eq=False)
class Measurement:
    """y(t) = C x(t) + v(t): `C` (n_sensors x n_states, CSR), `sensor_node[q]` the network node of sensor q,
    `sigma_w` / `sigma_v` the standard deviations of the independent process and measurement noises."""

    C: sp.csr_array
    sensor_node: np.ndarray
    sigma_w: float = 1.0
    sigma_v: float = 0.1
    sensed: str = ""          # how C was made ("all", "even", a node list), for reports

    def __post_init__(self):
        C = self.C
        if not sp.issparse(C):
            C = np.asarray(C, dtype=float)
            if C.ndim != 2:
                raise InputError(f"C must be a 2-D matrix (n_sensors x n_states), got {C.ndim} dimension(s)")
        C = sp.csr_array(C, dtype=float)
        if C.shape[0] == 0:
            raise InputError("C has no rows: nothing is measured; sense at least one node (sensed = 'all')")
        if not np.all(np.isfinite(C.data)):
            raise InputError("C has NaN or inf entries; replace them with finite numbers")
        C.eliminate_zeros()
        C.sort_indices()
        node = np.asarray(self.sensor_node, dtype=np.int64).ravel()
        if node.size != C.shape[0]:
            raise InputError(f"sensor_node has {node.size} entries but C has {C.shape[0]} rows (one node per sensor)")
        for name in ("sigma_w", "sigma_v"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(value) or value < 0:
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
            check_noise(_NOISE_NAMES[name], float(value))
            object.__setattr__(self, name, float(value))
        check_sensor_entries(C)
        node.setflags(write=False)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "sensor_node", node)

    @property
    def n_sensors(self) -> int:
        return self.C.shape[0]

    def check(self, plant: Plant) -> None:
        """Raise InputError unless this measurement fits `plant` (columns = states, sensor nodes exist)."""
        if self.C.shape[1] != plant.n_states:
            raise InputError(f"C has {self.C.shape[1]} columns but the plant has {plant.n_states} states; "
                             f"C must be (n_sensors x n_states)")
        bad = self.sensor_node[(self.sensor_node < 0) | (self.sensor_node >= plant.n_nodes)]
        if bad.size:
            raise InputError(f"sensor_node refers to node {int(bad[0])}, but the plant has nodes 0..{plant.n_nodes - 1}")

    def replace(self, **changes) -> "Measurement":
        from dataclasses import replace

        return replace(self, **changes)


def parse_sensed(sensed, n_nodes: int) -> np.ndarray:
    """The sensed node set from 'all', 'even', 'odd' or a list of 0-based node indices."""
    from mesocircuit.synthesis.plant import parse_actuated

    try:
        return np.sort(parse_actuated(sensed, n_nodes))
    except InputError as exc:  # same rules as the actuated set; say which set was wrong
        raise InputError(str(exc).replace("actuated", "sensed")) from None


def measurement(plant: Plant, sensed="all", sigma_v: float = 0.1, sigma_w: float = 1.0) -> Measurement:
    """Each sensed node measures all of its states (C is that row selection of the identity)."""
    nodes = parse_sensed(sensed, plant.n_nodes)
    chosen = np.zeros(plant.n_nodes, dtype=bool)
    chosen[nodes] = True
    states = np.flatnonzero(chosen[plant.state_node])
    C = sp.csr_array((np.ones(states.size), (np.arange(states.size), states)), shape=(states.size, plant.n_states))
    label = sensed if isinstance(sensed, str) else ",".join(str(int(v)) for v in nodes)
    return Measurement(C=C, sensor_node=plant.state_node[states], sigma_w=sigma_w, sigma_v=sigma_v, sensed=label)


# ------------------------------------------------------------------ supports

@dataclass(frozen=True, eq=False)
class OutputFeedbackSupports:
    """Allowed entries of R(k), N(k), M(k), L(k): `entries[f][k]` = (rows, cols) int64 arrays (sorted
    row-major), f in FAMILIES; `radius[f]` the hop radius per k (-1: nothing allowed)."""

    entries: dict
    radius: dict
    shapes: dict

    def mask(self, family: str, k: int) -> sp.csr_array:
        rows, cols = self.entries[family][k]
        return sp.csr_array((np.ones(rows.size, dtype=bool), (rows, cols)), shape=self.shapes[family])

    def count(self) -> int:
        return int(sum(rows.size for f in FAMILIES for rows, _ in self.entries[f]))


def _pairs_within(node_hops: sp.csr_array, row_node: np.ndarray, col_node: np.ndarray):
    """(row index, col index, hop) of every (row, col) pair whose nodes lie within the table's radius."""
    table = sp.csr_array(node_hops[row_node][:, col_node]).tocoo()
    order = np.lexsort((table.col, table.row))
    return (table.row[order].astype(np.int64), table.col[order].astype(np.int64),
            table.data[order].astype(np.int64) - 1)


def supports(plant: Plant, problem: SynthesisProblem, meas: Measurement) -> OutputFeedbackSupports:
    """Section 9's supports: R(k), N(k), M(k) by hop <= r(k) = min(d, floor(c (k - a))) (M also
    k - 1 >= s + lambda(hop)); L(k) by hop <= min(d + 1, floor(c (k + 1 - a))) and k >= s + lambda(hop).
    R(0) = N(0) = M(0) = 0."""
    T, d, c, a, s = problem.T, problem.locality, problem.comm_speed, problem.act_delay, problem.sense_delay
    ks = np.arange(T + 1)
    r = support_radius(ks, d, c, a)
    rL = support_radius(ks + 1, None if d is None else d + 1, c, a)
    rmax = float(max(r.max(), rL.max()))
    node_hops = receiver_hops(plant, problem.directed, rmax if np.isfinite(rmax) else None)  # [row node, col node]
    sn, an, qn = plant.state_node, plant.actuator_node, meas.sensor_node
    pairs = {"R": _pairs_within(node_hops, sn, sn), "N": _pairs_within(node_hops, sn, qn),
             "M": _pairs_within(node_hops, an, sn), "L": _pairs_within(node_hops, an, qn)}
    radius = {"R": r.copy(), "N": r.copy(), "M": r.copy(), "L": rL.copy()}
    for f in ("R", "N", "M"):
        radius[f][0] = -1.0
    entries = {}
    for f in FAMILIES:
        rows, cols, hops = pairs[f]
        per_k = []
        for k in ks:
            keep = hops <= radius[f][k]
            if s and f in ("M", "L"):  # with s = 0 the radius rule already implies these lags
                lag = comm_latency(hops, c, a) + s
                keep &= (k - 1 >= lag) if f == "M" else (k >= lag)
            per_k.append((rows[keep], cols[keep]))
        entries[f] = per_k
    shapes = {"R": (plant.n_states, plant.n_states), "N": (plant.n_states, meas.n_sensors),
              "M": (plant.n_inputs, plant.n_states), "L": (plant.n_inputs, meas.n_sensors)}
    return OutputFeedbackSupports(entries=entries, radius=radius, shapes=shapes)


# ------------------------------------------------------------------ the QP: minimize z' H z subject to C z = b

@dataclass(frozen=True, eq=False)
class QPData:
    """The output-feedback problem as one equality-constrained least-squares: z stacks every support
    entry of R, N, M, L (family, k, row, col); `H` (symmetric PSD) weighs them, `C z = b` is section 9's
    feasibility; `eq_family`/`eq_k` say which equation block (0 col R-M, 1 col N-L, 2 row R-N, 3 row M-L,
    4 R(1) = I) and step each row of C belongs to, `eq_row`/`eq_col` its matrix entry."""

    H: sp.csr_array
    C: sp.csr_array
    b: np.ndarray
    var_family: np.ndarray
    var_k: np.ndarray
    var_row: np.ndarray
    var_col: np.ndarray
    eq_family: np.ndarray
    eq_k: np.ndarray
    eq_row: np.ndarray
    eq_col: np.ndarray
    T: int

    @property
    def n_vars(self) -> int:
        return self.var_k.size


EQUATION_NAMES = ("column R-M: R(k+1) = A R(k) + B M(k)", "column N-L: N(k+1) = A N(k) + B L(k)",
                  "row R-N: R(k+1) = R(k) A + N(k) C", "row M-L: M(k+1) = M(k) A + L(k) C", "R(1) = I")


def _csc_expand(mat_csc: sp.csc_array, idx: np.ndarray):
    """For each position in `idx` (a column of mat), the (repeat position, row, value) of its entries."""
    starts, stops = mat_csc.indptr[idx], mat_csc.indptr[idx + 1]
    counts = (stops - starts).astype(np.int64)
    total = int(counts.sum())
    pos = np.repeat(np.arange(idx.size), counts)
    flat = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(total)
    return pos, mat_csc.indices[flat].astype(np.int64), mat_csc.data[flat]


def assemble(plant: Plant, problem: SynthesisProblem, meas: Measurement, sup: OutputFeedbackSupports,
             Q: sp.csr_array, Ru: sp.csr_array) -> QPData:
    """Build H, C, b of the whole problem, vectorized per (equation block, k)."""
    T = problem.T
    n, m, p = plant.n_states, plant.n_inputs, meas.n_sensors
    A, B, Cm = sp.csr_array(plant.A), sp.csr_array(plant.B), meas.C
    # variables, ordered (family, k, row, col)
    fam, kk, rows, cols = [], [], [], []
    for fi, f in enumerate(FAMILIES):
        for k in range(T + 1):
            r, c = sup.entries[f][k]
            fam.append(np.full(r.size, fi, np.int8))
            kk.append(np.full(r.size, k, np.int32))
            rows.append(r)
            cols.append(c)
    var_family, var_k = np.concatenate(fam), np.concatenate(kk)
    var_row, var_col = np.concatenate(rows), np.concatenate(cols)
    offsets = {}
    start = 0
    for fi, f in enumerate(FAMILIES):
        for k in range(T + 1):
            size = sup.entries[f][k][0].size
            offsets[f, k] = (start, start + size)
            start += size
    n_vars = start

    def block(f, k):
        if k < 0 or k > T:
            return None
        s, e = offsets[f, k]
        return np.arange(s, e), var_row[s:e], var_col[s:e]

    # a term: (sign, family, k, how, matrix); how = "id", "left" (matrix @ X) or "right" (X @ matrix)
    left = {"A": sp.csc_array(A), "B": sp.csc_array(B)}
    right = {"A": sp.csc_array(A.T), "C": sp.csc_array(Cm.T)}  # X @ mat: entries of column l of mat.T = row l

    def contributions(terms):
        out_r, out_c, out_v, out_x = [], [], [], []
        for sign, f, k, how, name in terms:
            blk = block(f, k)
            if blk is None or blk[0].size == 0:
                continue
            idx, r, c = blk
            if how == "id":
                out_r.append(r), out_c.append(c), out_v.append(idx), out_x.append(np.full(idx.size, sign))
            elif how == "left":  # (mat X)[i, j] += mat[i, l] X[l, j]
                pos, i, val = _csc_expand(left[name], r)
                out_r.append(i), out_c.append(c[pos]), out_v.append(idx[pos]), out_x.append(sign * val)
            else:  # (X mat)[i, j] += X[i, l] mat[l, j]; mat.T's column l lists row l of mat
                pos, j, val = _csc_expand(right[name], c)
                out_r.append(r[pos]), out_c.append(j), out_v.append(idx[pos]), out_x.append(sign * val)
        if not out_r:
            return None
        return tuple(np.concatenate(x) for x in (out_r, out_c, out_v, out_x))

    blocks = []  # (family id, k, n_cols of the equation matrix, terms, rhs identity?)
    last = T if problem.fir else T - 1
    for k in range(1, last + 1):
        blocks.append((0, k, n, [(1.0, "R", k + 1, "id", None), (-1.0, "R", k, "left", "A"),
                                 (-1.0, "M", k, "left", "B")], False))
        blocks.append((2, k, n, [(1.0, "R", k + 1, "id", None), (-1.0, "R", k, "right", "A"),
                                 (-1.0, "N", k, "right", "C")], False))
    for k in range(0, last + 1):
        blocks.append((1, k, p, [(1.0, "N", k + 1, "id", None), (-1.0, "N", k, "left", "A"),
                                 (-1.0, "L", k, "left", "B")], False))
        blocks.append((3, k, n, [(1.0, "M", k + 1, "id", None), (-1.0, "M", k, "right", "A"),
                                 (-1.0, "L", k, "right", "C")], False))
    blocks.append((4, 1, n, [(1.0, "R", 1, "id", None)], True))

    tri_r, tri_c, tri_v = [], [], []
    eq_fam, eq_k, eq_row, eq_col, rhs = [], [], [], [], []
    n_eq = 0
    for fid, k, width, terms, identity in blocks:
        got = contributions(terms)
        if got is None:
            continue
        i, j, v, x = got
        key = i * width + j
        ukeys, inverse = np.unique(key, return_inverse=True)
        tri_r.append(n_eq + inverse), tri_c.append(v), tri_v.append(x)
        er, ec = ukeys // width, ukeys % width
        eq_fam.append(np.full(ukeys.size, fid, np.int8)), eq_k.append(np.full(ukeys.size, k, np.int32))
        eq_row.append(er), eq_col.append(ec)
        rhs.append((er == ec).astype(float) if identity else np.zeros(ukeys.size))
        n_eq += ukeys.size
    Cmat = sp.csr_array((np.concatenate(tri_v), (np.concatenate(tri_r), np.concatenate(tri_c))),
                        shape=(n_eq, n_vars))
    Cmat.sum_duplicates()
    Cmat.eliminate_zeros()
    H = _weights(var_family, var_k, var_row, var_col, Q, Ru, meas, T)
    return QPData(H=H, C=Cmat, b=np.concatenate(rhs), var_family=var_family, var_k=var_k, var_row=var_row,
                  var_col=var_col, eq_family=np.concatenate(eq_fam), eq_k=np.concatenate(eq_k),
                  eq_row=np.concatenate(eq_row), eq_col=np.concatenate(eq_col), T=T)


def _weights(var_family, var_k, var_row, var_col, Q, Ru, meas, T) -> sp.csr_array:
    """H with z' H z = sigma_w^2 (||Q^1/2 R||^2 + ||Ru^1/2 M||^2) + sigma_v^2 (||Q^1/2 N||^2 + ||Ru^1/2 L||^2):
    entry (u, v) = sigma^2 W[row_u, row_v] for two entries of the same family, k and column."""
    sigma2 = np.array([meas.sigma_w ** 2, meas.sigma_v ** 2, meas.sigma_w ** 2, meas.sigma_v ** 2])
    n_vars = var_k.size
    width = int(max(var_col.max(initial=0), 0)) + 1
    height = int(max(var_row.max(initial=0), 0)) + 1
    group = var_family.astype(np.int64) * (T + 1) + var_k            # (family, k)
    key = (group * height + var_row) * width + var_col               # sorted ascending by construction
    rows_out, cols_out, vals_out = [], [], []
    for fi, W in ((0, Q), (1, Q), (2, Ru), (3, Ru)):
        sel = np.flatnonzero(var_family == fi)
        if sel.size == 0 or sigma2[fi] == 0:
            continue
        Wc = sp.csc_array(W)
        pos, other_row, val = _csc_expand(Wc, var_row[sel])          # W[other_row, row] (W symmetric)
        want = (group[sel][pos] * height + other_row) * width + var_col[sel][pos]
        hit = np.searchsorted(key, want)
        hit = np.minimum(hit, n_vars - 1)
        ok = key[hit] == want
        rows_out.append(sel[pos][ok]), cols_out.append(hit[ok]), vals_out.append(sigma2[fi] * val[ok])
    if not rows_out:
        return sp.csr_array((n_vars, n_vars))
    H = sp.csr_array((np.concatenate(vals_out), (np.concatenate(rows_out), np.concatenate(cols_out))),
                     shape=(n_vars, n_vars))
    H.sum_duplicates()
    return H


# ------------------------------------------------------------------ the exact solve: one sparse KKT factorization

@dataclass(frozen=True)
class KKTReport:
    """How the KKT solve converged: proximal-multiplier iterations, the final max |C z - b| and the
    stationarity residual max |2 H z + C' y| (both relative to the data's scale), the regularization."""

    iterations: int
    constraint_residual: float
    stationarity_residual: float
    regularization: float
    factor_time: float
    factor_nnz: int
    backend: str


class KKTInfeasible(Exception):
    """C z = b has no solution (the least-squares residual stays above tolerance)."""

    def __init__(self, residual: float, z: np.ndarray):
        super().__init__(f"constraint residual {residual:.3g}")
        self.residual = residual
        self.z = z


def solve_kkt(qp: QPData, tol: float = 1e-11, max_iter: int = 100, reg: float = 1e-8):
    """minimize z' H z s.t. C z = b by the proximal method of multipliers on the quasi-definite system
    [2H + rho I, C'; C, -rho I] (one sparse LDL' with AMD ordering, qdldl; each iteration one
    back-solve), after scaling every variable to unit weight and every equation to unit max-abs
    coefficient. It converges to the KKT point even when H is singular (sigma_v = 0) or C has redundant
    rows (the row and column constraints overlap). Returns (z, y, KKTReport); raises KKTInfeasible when
    C z = b has no solution (the residual stalls above tolerance)."""
    H, C, b = qp.H, qp.C, qp.b
    nv, ne = C.shape[1], C.shape[0]
    w = H.diagonal()
    # variables with zero weight (sigma_v = 0) keep their units; the others get unit weight
    D = np.where(w > 0, 1.0 / np.sqrt(np.where(w > 0, w, 1.0)), 1.0)
    Cs = sp.csr_array(C @ sp.diags_array(D))
    row_max = np.zeros(ne)
    np.maximum.at(row_max, np.repeat(np.arange(ne), np.diff(Cs.indptr)), np.abs(Cs.data))
    E = 1.0 / np.where(row_max > 0, row_max, 1.0)
    Cs = sp.csr_array(sp.diags_array(E) @ Cs)
    bs = E * b
    Hs = sp.csr_array(sp.diags_array(D) @ H @ sp.diags_array(D))
    rho = delta = reg
    K = sp.block_array([[2.0 * Hs + rho * sp.identity(nv), Cs.T], [Cs, -delta * sp.identity(ne)]], format="csc")
    t0 = time.perf_counter()
    factor, backend, nnz = _factor(K)
    factor_time = time.perf_counter() - t0
    zs, y = np.zeros(nv), np.zeros(ne)
    bnorm = max(1.0, float(np.abs(b).max(initial=0.0)))
    cres = sres = np.inf
    history, costs = [], []
    it = 0
    for it in range(1, max_iter + 1):
        sol = factor(np.concatenate([rho * zs, bs - delta * y]))
        zs, y = sol[:nv], sol[nv:]
        z = D * zs
        cres = float(np.abs(C @ z - b).max(initial=0.0)) / bnorm
        grad = 2.0 * (Hs @ zs) + Cs.T @ y
        sres = float(np.abs(grad).max(initial=0.0)) / max(1.0, float(np.abs(Cs.T @ y).max(initial=0.0)))
        history.append(cres)
        costs.append(float(zs @ (Hs @ zs)))
        settled = len(costs) >= 3 and max(abs(costs[-1] - costs[-2]), abs(costs[-2] - costs[-3])) \
            <= 1e-14 * max(abs(costs[-1]), 1e-300)
        if cres <= tol and (sres <= tol or settled):
            break
        if it >= 8 and cres > 1e-6 and history[-1] > 0.5 * history[-5]:
            raise KKTInfeasible(cres, z)  # stalled well above tolerance: the constraints are inconsistent
    z = D * zs
    if cres > 1e3 * tol:
        raise KKTInfeasible(cres, z)
    return z, y, KKTReport(iterations=it, constraint_residual=cres, stationarity_residual=sres,
                           regularization=rho, factor_time=factor_time, factor_nnz=nnz, backend=backend)


def solve_sparse(qp: QPData, tol: float = 1e-11):
    """The same QP handed to Clarabel as one equality-constrained problem, factored by its supernodal,
    multithreaded LDL' (faer; QDLDL where faer is missing). With no inequality the interior-point
    method needs no iteration: one regularized KKT factorization plus Clarabel's iterative refinement.
    The answer is checked here (max |C z - b|) and raised as KKTInfeasible when it fails."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    settings.direct_solve_method = "faer" if _has_faer() else "qdldl"
    t0 = time.perf_counter()
    P = sp.csc_matrix(sp.triu(2.0 * qp.H, format="csc"))
    solver = clarabel.DefaultSolver(P, np.zeros(qp.n_vars), sp.csc_matrix(qp.C), qp.b,
                                    [clarabel.ZeroConeT(qp.C.shape[0])], settings)
    sol = solver.solve()
    elapsed = time.perf_counter() - t0
    z = np.asarray(sol.x, dtype=float)
    bnorm = max(1.0, float(np.abs(qp.b).max(initial=0.0)))
    cres = float(np.abs(qp.C @ z - qp.b).max(initial=0.0)) / bnorm if np.all(np.isfinite(z)) else np.inf
    status = str(sol.status)
    if "Infeasible" in status or cres > 1e3 * tol:
        raise KKTInfeasible(cres, z if np.all(np.isfinite(z)) else np.zeros(qp.n_vars))
    y = np.asarray(sol.z, dtype=float)
    grad = 2.0 * (qp.H @ z) + qp.C.T @ y
    sres = float(np.abs(grad).max(initial=0.0)) / max(1.0, float(np.abs(qp.C.T @ y).max(initial=0.0)))
    return z, y, KKTReport(iterations=int(sol.iterations), constraint_residual=cres, stationarity_residual=sres,
                           regularization=float(settings.static_regularization_constant), factor_time=elapsed,
                           factor_nnz=-1, backend=f"clarabel-{settings.direct_solve_method}")


@functools.lru_cache(maxsize=1)
def _has_faer() -> bool:
    import clarabel

    try:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.direct_solve_method = "faer"
        solver = clarabel.DefaultSolver(sp.csc_matrix(np.eye(1)), np.zeros(1), sp.csc_matrix(np.eye(1)), np.ones(1),
                                        [clarabel.ZeroConeT(1)], settings)
        solver.solve()
    except BaseException:  # pragma: no cover - a Clarabel build without faer
        return False
    return True


def _factor(K: sp.csc_array):
    """A solve function for the quasi-definite K: qdldl (LDL', AMD ordering; installed with cvxpy),
    else SuperLU with a symmetric fill-reducing ordering."""
    try:
        import qdldl
    except ImportError:  # pragma: no cover - qdldl ships with cvxpy
        qdldl = None
    if qdldl is not None:
        solver = qdldl.Solver(sp.csc_matrix(sp.triu(K, format="csc")))
        try:
            L, _, _ = solver.factors()
            nnz = int(L.nnz)
        except Exception:  # pragma: no cover - older qdldl without factors()
            nnz = -1
        return solver.solve, "qdldl", nnz
    from scipy.sparse.linalg import splu

    lu = splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return lu.solve, "superlu", int(lu.L.nnz + lu.U.nnz)


# ------------------------------------------------------------------ the result

@dataclass(frozen=True, eq=False)
class OutputFeedbackMaps:
    """The solved output-feedback closed loop (section 9): R(k) n x n, N(k) n x p, M(k) m x n, L(k) m x p for
    k = 0..T, CSR arrays holding only support entries. `h2_cost` is section 9's H2 (independent noises,
    stacked); `reference_cost` the centralized optimal controller with the same information (Kalman filter
    in current-estimator form + LQR; None when not computed), `normalized_cost` their ratio.
    `feasibility_residual[e]` is the max-abs violation of equation block e (EQUATION_NAMES), `residual`
    the tails A R(T) + B M(T), A N(T) + B L(T), R(T) A + N(T) C, M(T) A + L(T) C (None for FIR)."""

    plant: Plant
    problem: SynthesisProblem
    measurement: Measurement
    R: tuple
    N: tuple
    M: tuple
    L: tuple
    supports: OutputFeedbackSupports
    h2_cost: float
    reference_cost: float | None
    feasibility_residual: np.ndarray
    residual: tuple | None
    solver: str
    status: str = "optimal"
    solve_time: float = 0.0
    iterations: int = 0
    notes: tuple = field(default=())
    reference_note: str = ""
    convergence: object = None      # the ADMM's ADMMReport (iterations, residuals, classes) when it solved
    rfd: object = None              # rfd_sensors.SensorRfdRecord when rfd_sensors chose the sensors

    @property
    def horizon(self) -> int:
        return len(self.R) - 1

    @property
    def method(self) -> str:
        """The design's method as compile_maps records it: an SLS design (section 9's maps)."""
        return Method.SLS.value

    @property
    def normalized_cost(self) -> float | None:
        ref = self.reference_cost
        if ref is None or ref <= 1e-12 * max(1.0, abs(self.h2_cost)):
            return None
        return self.h2_cost / ref

    @property
    def residual_norm(self) -> float:
        return 0.0 if self.residual is None else float(max(sp.linalg.norm(r) for r in self.residual))

    def maps(self) -> dict:
        """{'R': (R(0), ..., R(T)), 'N': ..., 'M': ..., 'L': ...}: what the compiler reads."""
        return {"R": self.R, "N": self.N, "M": self.M, "L": self.L}

    def realization_gains(self) -> dict:
        """The gains of section 9's realization: beta reads R(2..T) (with a minus sign) and N(1..T)
        (minus), u reads M(1..T) on beta and L(0..T) on y."""
        T = self.horizon
        return {"beta_from_beta": {k: -self.R[k] for k in range(2, T + 1)},
                "beta_from_y": {k: -self.N[k] for k in range(1, T + 1)},
                "u_from_beta": {k: self.M[k] for k in range(1, T + 1)},
                "u_from_y": {k: self.L[k] for k in range(0, T + 1)}}


def h2_cost(maps: dict, Q, Ru, meas: Measurement) -> float:
    """sigma_w^2 sum_k (||Q^1/2 R(k)||^2 + ||Ru^1/2 M(k)||^2) + sigma_v^2 sum_k (||Q^1/2 N(k)||^2 + ||Ru^1/2 L(k)||^2)."""
    total = 0.0
    for f, W, s in (("R", Q, meas.sigma_w), ("M", Ru, meas.sigma_w), ("N", Q, meas.sigma_v), ("L", Ru, meas.sigma_v)):
        if s == 0:
            continue
        stacked = sp.hstack([sp.csr_array(x) for x in maps[f]], format="csr")
        if stacked.nnz:
            total += s * s * float(stacked.multiply(sp.csr_array(W) @ stacked).sum())
    return total


def residuals(plant: Plant, meas: Measurement, maps: dict, fir: bool):
    """Max-abs violation of each equation block of section 9 over k, and the four tails at T."""
    A, B, C = plant.A, plant.B, meas.C
    R, N, M, L = (maps[f] for f in FAMILIES)
    T = len(R) - 1
    out = np.zeros(5)

    def worst(x):
        x = sp.csr_array(x)
        return float(np.abs(x.data).max(initial=0.0))

    out[4] = worst(R[1] - sp.identity(plant.n_states, format="csr"))
    for k in range(0, T):
        if k >= 1:
            out[0] = max(out[0], worst(R[k + 1] - A @ R[k] - B @ M[k]))
            out[2] = max(out[2], worst(R[k + 1] - R[k] @ A - N[k] @ C))
        out[1] = max(out[1], worst(N[k + 1] - A @ N[k] - B @ L[k]))
        out[3] = max(out[3], worst(M[k + 1] - M[k] @ A - L[k] @ C))
    tails = (sp.csr_array(A @ R[T] + B @ M[T]), sp.csr_array(A @ N[T] + B @ L[T]),
             sp.csr_array(R[T] @ A + N[T] @ C), sp.csr_array(M[T] @ A + L[T] @ C))
    if fir:
        for e, tail in enumerate(tails):
            out[e] = max(out[e], worst(tail))
        return out, None
    return out, tails


def _maps_from_vector(qp: QPData, z: np.ndarray, sup: OutputFeedbackSupports) -> dict:
    out = {}
    start = 0
    for f in FAMILIES:
        elems = []
        for k in range(qp.T + 1):
            rows, cols = sup.entries[f][k]
            vals = z[start:start + rows.size]
            start += rows.size
            mat = sp.csr_array((vals, (rows, cols)), shape=sup.shapes[f])
            elems.append(mat)
        out[f] = tuple(elems)
    return out


# ------------------------------------------------------------------ the independent dense cvxpy formulation

def solve_cvxpy(plant: Plant, problem: SynthesisProblem, meas: Measurement, sup: OutputFeedbackSupports,
                Q, Ru) -> tuple[dict, str]:
    """Section 9 written directly as cvxpy matrix expressions (one dense variable per map and k, entries
    outside the support fixed to 0) and solved by Clarabel: a formulation that shares no assembly code
    with the KKT path, so the two check each other."""
    import cvxpy as cp

    n, m, p, T = plant.n_states, plant.n_inputs, meas.n_sensors, problem.T
    if n > CVXPY_MAX_STATES:
        raise InputError(f"the dense cvxpy formulation is for small plants (<= {CVXPY_MAX_STATES} states), this one "
                         f"has {n}; use solver 'kkt' (the sparse exact solve)")
    A, B, C = plant.dense_A(), plant.dense_B(), meas.C.toarray()
    shapes = {"R": (n, n), "N": (n, p), "M": (m, n), "L": (m, p)}
    var = {f: [cp.Variable(shapes[f]) for _ in range(T + 1)] for f in FAMILIES}
    cons = []
    for f in FAMILIES:
        for k in range(T + 1):
            outside = ~sup.mask(f, k).toarray()
            if outside.any():
                cons.append(cp.multiply(outside.astype(float), var[f][k]) == 0)
    R, N, M, L = (var[f] for f in FAMILIES)
    cons += [R[1] == np.eye(n), N[1] == B @ L[0], M[1] == L[0] @ C]
    for k in range(1, T):
        cons += [R[k + 1] == A @ R[k] + B @ M[k], N[k + 1] == A @ N[k] + B @ L[k],
                 R[k + 1] == R[k] @ A + N[k] @ C, M[k + 1] == M[k] @ A + L[k] @ C]
    if problem.fir:
        cons += [A @ R[T] + B @ M[T] == 0, A @ N[T] + B @ L[T] == 0, R[T] @ A + N[T] @ C == 0,
                 M[T] @ A + L[T] @ C == 0]
    Qh, Rh = _sqrt_psd(Q.toarray()), _sqrt_psd(Ru.toarray())
    terms = []
    for k in range(T + 1):
        if meas.sigma_w:
            terms += [meas.sigma_w ** 2 * cp.sum_squares(Qh @ R[k]), meas.sigma_w ** 2 * cp.sum_squares(Rh @ M[k])]
        if meas.sigma_v:
            terms += [meas.sigma_v ** 2 * cp.sum_squares(Qh @ N[k]), meas.sigma_v ** 2 * cp.sum_squares(Rh @ L[k])]
    prob = cp.Problem(cp.Minimize(cp.sum(terms)), cons)
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, max_iter=500)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the output-feedback problem: {exc}", status="solver_error") from None
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise KKTInfeasible(float("nan"), None)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError("the output-feedback problem was not solved", status=str(prob.status))
    out = {}
    for f in FAMILIES:
        elems = []
        for k in range(T + 1):
            mask = sup.mask(f, k)
            rows, cols = mask.nonzero()
            value = var[f][k].value  # None: a map no constraint or cost reads (e.g. L(T) at sigma_v = 0)
            vals = np.zeros(rows.size) if value is None else np.asarray(value)[rows, cols]
            elems.append(sp.csr_array((vals, (rows, cols)), shape=shapes[f]))
        out[f] = tuple(elems)
    return out, str(prob.status)


def _sqrt_psd(W: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh((W + W.T) / 2)
    return (vecs * np.sqrt(np.clip(vals, 0, None))) @ vecs.T


# ------------------------------------------------------------------ entry point

def _run_admm(qp: QPData, strict: bool, quiet: bool = True):
    """(z, ADMMReport) from the ADMM, or None when `strict` is off and it did not converge or most local
    problems differ (a jittered plant: the ADMM's slow tail loses to the exact path; the caller then
    takes it). Inconsistent local equations are the problem's infeasibility."""
    from mesocircuit.core.progress import Progress
    from mesocircuit.synthesis.outfb.admm import LocalInfeasible, NoSharing, solve_admm

    try:
        with Progress(None, "synthesis", "ADMM iterations", quiet=quiet) as bar:
            z, report = solve_admm(qp, shared_only=not strict and qp.n_vars <= ADMM_EXACT_MAX_VARS, progress=bar)
    except LocalInfeasible as exc:
        raise KKTInfeasible(exc.residual, np.zeros(qp.n_vars)) from None
    except NoSharing:
        return None
    if report.converged:
        return z, report
    if strict:
        cres = float(np.abs(qp.C @ z - qp.b).max(initial=0.0)) / max(1.0, float(np.abs(qp.b).max(initial=0.0)))
        if cres > 1e-6:  # the copies never met: inconsistent row and column equations, if the one verdict agrees
            raise _confirm_infeasible(qp, f"the output-feedback ADMM's copies never met (constraint residual "
                                          f"{cres:.2g})")
        raise SolverError(f"the output-feedback ADMM did not converge: {report.summary(timings=True)}; use solver 'sparse' "
                          f"(the exact sparse KKT)", status="not_converged")
    return None



def _confirm_infeasible(qp: QPData, claim: str) -> KKTInfeasible:
    """The one feasibility verdict of output feedback (section 9): another solver's "infeasible" stands
    only when the exact sparse solve (solve_sparse: Clarabel's LDL' and max |C z - b| <= 1e3 tol) fails
    too; then its KKTInfeasible (residual and least-squares iterate) is returned. When the sparse solve
    succeeds the claim was a solver's failure on a feasible problem: SolverError."""
    try:
        solve_sparse(qp)
    except KKTInfeasible as exc:
        return exc
    raise SolverError(f"{claim}, but the exact sparse solve finds a closed loop that meets every constraint; "
                      f"use solver 'sparse' (or 'auto')", status="not_converged")


def solve_assembled(qp: QPData, plant: Plant, meas: Measurement, solver: str = "auto", quiet: bool = True):
    """Solve the assembled problem `qp` as synthesize_output_feedback does for `solver` (any of
    OUTFB_SOLVERS but "cvxpy"): returns (z, status, solver name, iterations, note, ADMMReport or None).
    Raises KKTInfeasible only on the one verdict (the exact sparse solve fails, or the ADMM finds a
    local problem whose equations are inconsistent, which no global solution survives): the proximal
    KKT's stall heuristic alone never calls a problem infeasible. The infeasibility diagnosis
    (outfb_diagnose) re-solves its relaxations through this function, so its verdicts are compile's."""
    local = qp.n_vars / max(1, plant.n_states + meas.n_sensors)
    admm = None
    if solver == "admm" or (solver == "auto" and qp.n_vars >= ADMM_MIN_VARS and local <= ADMM_MAX_LOCAL):
        admm = _run_admm(qp, strict=solver == "admm", quiet=quiet)
    if admm is not None:
        z, convergence = admm
        return z, "optimal", "admm", convergence.iterations, convergence.summary(), convergence
    if solver == "kkt":
        try:
            z, _, rep = solve_kkt(qp)
        except KKTInfeasible:
            raise _confirm_infeasible(qp, "the proximal KKT method stalled") from None
        # no wall times in the notes: they go into the report JSON, the same for the same problem
        how = (f"sparse KKT ({rep.backend} LDL', AMD ordering, factor {rep.factor_nnz} nonzeros), "
               f"{rep.iterations} proximal-multiplier iteration(s)")
        name = f"kkt-{rep.backend}"
    else:
        z, _, rep = solve_sparse(qp)
        how = f"sparse KKT ({rep.backend} supernodal LDL' + iterative refinement)"
        name = rep.backend
    note = (f"{how}: {qp.n_vars} unknowns, {qp.C.shape[0]} equations; constraint residual "
            f"{rep.constraint_residual:.2g}, stationarity residual {rep.stationarity_residual:.2g}")
    return z, "optimal", name, rep.iterations, note, None


def feasible(plant: Plant, problem: SynthesisProblem, meas: Measurement) -> bool:
    """Does section 9's problem have a solution, by compile's own path (solve_assembled with solver
    "auto")? The one verdict the infeasibility diagnosis gives each relaxation it tries."""
    from mesocircuit.synthesis.weights import weight_matrices

    Q, Ru = weight_matrices(plant, problem)
    qp = assemble(plant, problem, meas, supports(plant, problem, meas), Q, Ru)
    try:
        solve_assembled(qp, plant, meas, "auto")
    except KKTInfeasible:
        return False
    return True


def synthesize_output_feedback(plant: Plant, problem: SynthesisProblem, meas: Measurement,
                               solver: str = "auto", reference: bool | None = None,
                               quiet: bool = True) -> OutputFeedbackMaps:
    """Solve section 9's output-feedback problem. `solver`: "sparse" (the assembled QP, one supernodal
    sparse LDL' in Clarabel: exact), "kkt" (the same QP by the proximal method of multipliers on one
    qdldl factorization: exact, slower), "cvxpy" (an independent dense Clarabel formulation, small
    plants), "admm" (consensus ADMM over column-wise and row-wise local problems, outfb_admm: iterated
    to outfb_admm.ADMM_TOL relative residuals; its ADMMReport in `convergence`) or "auto" (the ADMM above
    ADMM_MIN_VARS unknowns with local problems of at most ADMM_MAX_LOCAL unknowns per column, at least
    half of them shared, e.g. a homogeneous ring, or above ADMM_EXACT_MAX_VARS unknowns whatever their
    sharing; else, or when it does not converge, "sparse"). Whatever the solver, "infeasible" is one
    verdict, the exact sparse solve's (solve_assembled), which the infeasibility diagnosis shares.
    `reference`: compute the centralized optimal cost that normalizes the H2 cost (with the controller's
    information: y(0..t-s) under a sensing delay s; outfb_reference) (None: through the
    Fourier decomposition when plant and sensors are translation invariant, else densely up to
    AUTO_DENSE_LIMIT states). `quiet` False: the ADMM's iterations, residual and time left on stderr
    (mesocircuit/core/progress.py). Raises InputError, InfeasibleError (with a checked diagnosis) or
    SolverError."""
    from mesocircuit.synthesis.objectives import couples_columns, objective_name
    from mesocircuit.synthesis.weights import weight_matrices

    if not isinstance(plant, Plant):
        raise InputError(f"synthesize_output_feedback needs a Plant, got {type(plant).__name__}")
    if not isinstance(problem, SynthesisProblem):
        raise InputError(f"synthesize_output_feedback needs a SynthesisProblem, got {type(problem).__name__}")
    if not isinstance(meas, Measurement):
        raise InputError(f"synthesize_output_feedback needs a Measurement, got {type(meas).__name__}")
    if problem.method != Method.SLS:
        raise InputError(f"output feedback is synthesized by SLS; method '{problem.method}' has no output-feedback "
                         f"form here (use method 'sls')")
    if couples_columns(problem):  # synthesis/objectives.py: state feedback only (as SLSpy's)
        raise InputError(f"objective {objective_name(problem)!r} is for state feedback; output feedback minimizes "
                         f"H2: use objective \"h2\" with l1_weight 0")
    if solver not in OUTFB_SOLVERS:
        raise InputError(f"output-feedback solver '{solver}' is unknown; choose one of {', '.join(OUTFB_SOLVERS)}")
    meas.check(plant)
    if problem.rfd_sensors is not None:   # sensor selection: penalized stage, kept sensors, re-solve (rfd_sensors.py)
        from mesocircuit.synthesis.outfb.sensors import synthesize_sensor_rfd

        return synthesize_sensor_rfd(plant, problem, meas, solver=solver, reference=reference, quiet=quiet)
    if problem.locality is None:
        plant.require_connected("output-feedback synthesis without a locality bound")
    from mesocircuit.synthesis.outfb.size import check_output_feedback_size

    check_output_feedback_size(plant, problem, meas, solver)   # refused by estimate, before anything is built
    Q, Ru = weight_matrices(plant, problem)
    start = time.perf_counter()
    sup = supports(plant, problem, meas)
    qp = None
    notes = []
    iterations = 0
    convergence = None
    try:
        if solver == "cvxpy":
            maps, status = solve_cvxpy(plant, problem, meas, sup, Q, Ru)
            name = "cvxpy-clarabel"
        else:
            qp = assemble(plant, problem, meas, sup, Q, Ru)
            z, status, name, iterations, note, convergence = solve_assembled(qp, plant, meas, solver, quiet=quiet)
            maps = _maps_from_vector(qp, z, sup)
            notes.append(note)
    except KKTInfeasible as exc:
        from mesocircuit.synthesis.outfb.diagnose import diagnose_output_feedback

        if solver == "cvxpy":  # Clarabel's dense status is confirmed (and the failing equations located)
            qp = assemble(plant, problem, meas, sup, Q, Ru)  # by the one verdict every path shares
            exc = _confirm_infeasible(qp, "cvxpy's Clarabel reported the output-feedback problem infeasible")
        raise diagnose_output_feedback(plant, problem, meas, exc.residual, qp=qp, z=exc.z) from None
    elapsed = time.perf_counter() - start
    feas, tails = residuals(plant, meas, maps, problem.fir)
    cost = h2_cost(maps, Q, Ru, meas)
    ref, ref_note = None, "not computed"
    if reference is not False:
        from mesocircuit.synthesis.outfb.reference import (AUTO_DENSE_LIMIT, centralized_h2, fourier_centralized_h2,
                                                           information_text)

        s = problem.sense_delay  # the reference reads what the controller reads: y(0..t-s)
        try:
            fourier = fourier_centralized_h2(plant, meas, Q, Ru, sense_delay=s)
            if fourier is not None:
                ref, ref_note = fourier
            elif reference or plant.n_states <= AUTO_DENSE_LIMIT:
                ref = centralized_h2(plant, meas, Q, Ru, sense_delay=s)
                ref_note = f"centralized optimal (Kalman current estimator + LQR), {information_text(s)}"
            else:
                ref_note = (f"not computed: {plant.n_states} states exceed the default dense-Riccati limit "
                            f"{AUTO_DENSE_LIMIT} and no Fourier decomposition applies (plant or sensors not "
                            f"translation invariant); pass reference=True to force the dense O(n^3) solves")
        except InfeasibleError as exc:
            ref, ref_note = None, f"no centralized reference: {str(exc).splitlines()[0]}"
    return OutputFeedbackMaps(
        plant=plant, problem=problem, measurement=meas, R=maps["R"], N=maps["N"], M=maps["M"], L=maps["L"],
        supports=sup, h2_cost=cost, reference_cost=ref, feasibility_residual=feas, residual=tails,
        solver=name, status=status, solve_time=elapsed, iterations=iterations, notes=tuple(notes),
        reference_note=ref_note, convergence=convergence)
