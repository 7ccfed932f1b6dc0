"""The input-output parametrization (IOP; Furieri, Zheng, Papachristodoulou, Kamgarpour, "An Input-Output
Parametrization of Stabilizing Controllers: Amidst Youla and System Level Synthesis", 2019), in the finite
impulse response form SLSpy synthesizes (its `IOP` with `IOP_Obj_H2`): output feedback for open-loop stable
plants, a design of its own beside SLS output feedback (conventions section 9).

The plant's transfer matrix y = G u is truncated to `taps` impulse-response taps, G(0) = 0 and
G(t) = C A^(t-1) B (t = 1..taps-1). The four closed-loop maps of y = G u + v_y, u = K y + v_u,

    [y; u] = [X W; Y Z] [v_y; v_u],   X = (I - G K)^-1, Y = K X, W = X G, Z = I + Y G,

are FIR of horizon T (X(k), W(k), Y(k), Z(k), k = 0..T) and meet SLSpy's achievability equations
[I, -G] [X W; Y Z] = [I, 0] and [X W; Y Z] [-G; I] = [0; I] at every tap. Y is the decision: X = I + G Y,
Z = I + Y G and W = G Z follow, and the equations demand that G Y, Y G and G + G Y G vanish beyond T.
The H2 objective is SLSpy's ||P_zw + P_zu Y P_yw||^2 summed over every tap, with z = [Q^1/2 x; R_u^1/2 u]
and the independent noises w (sigma_w) and v (sigma_v) side by side in the input ([sigma_w I, 0] into x,
[0, sigma_v I] into y), every transfer truncated to `taps` as SLSpy's truncate_LTI_System_to_LTI_FIR_System
does. The controller is K = Y X^-1 = Z^-1 Y. `locality` d restricts Y(k)[p, q] to hop(p, q) <= d (SLSpy's
IOP_Cons_Sparse, one mask for every k). Solved exactly: the equality-constrained least squares in Y by its
null space (dense; sized by IOP_MAX_ENTRIES).

With taps <= T + 1 the design is always feasible (K = 0 is); a useful one needs T several times the taps
(the equations above leave Y no freedom otherwise). `R`, `M`, `N`, `L` (k = 0..T) are the IOP's closed loop
in section 9's names (x and u from w, x and u from v: Pzw + Pzu Y Pyw with the plant's whole transfers): the
IOP design compares with SLS output feedback map by map."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from mesocircuit.synthesis.display import outfb_maps_repr
from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.core.methods import Method
from mesocircuit.core.threads import one_blas_thread
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.hops import receiver_hops
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["IOPMaps", "synthesize_iop", "iop_plant_taps", "IOP_MAX_ENTRIES", "IOP_MAX_STATES", "PARAMETRIZATIONS",
           "default_taps", "IOP_TAIL_TOL", "IOP_TAPS_FRACTION", "open_loop_radius"]

PARAMETRIZATIONS = ("sls", "iop")
# the dense least squares holds (T + 2 taps - 1)(n + m)(n + p) x (T + 1) m p floats: refused above this many
IOP_MAX_ENTRIES = 20_000_000
# the open-loop radius is decided by dense eigenvalues: refused above this many states
IOP_MAX_STATES = 2000
# default taps (default_taps): the first t with ||G(t)||_2 <= IOP_TAIL_TOL max_s ||G(s)||_2, at most
# IOP_TAPS_FRACTION (T + 1)
IOP_TAIL_TOL = 1e-3
IOP_TAPS_FRACTION = 0.4


@dataclass(frozen=True, eq=False)
class IOPMaps:
    """The solved IOP design: `X`, `W`, `Y`, `Z` (k = 0..T; p x p, p x m, m x p, m x m, CSR), the plant's
    `taps` impulse-response taps it was designed on, `h2_cost` (SLSpy's objective at the optimum),
    `residual` (the largest violation of the achievability equations), `tail` (the norm of the first
    dropped tap C A^(taps-1) B, what the truncation ignores) and `open_loop_radius` rho(A). `R`, `M`, `N`,
    `L` (k = 0..T) are the implemented loop's maps in section 9's names: x = R w + N v, u = M w + L v
    (L = Y)."""

    plant: Plant
    problem: SynthesisProblem
    measurement: Measurement
    X: tuple
    W: tuple
    Y: tuple
    Z: tuple
    R: tuple
    M: tuple
    N: tuple
    L: tuple
    taps: int
    h2_cost: float
    residual: float
    tail: float
    open_loop_radius: float
    solver: str = "null-space least squares (dense, exact)"
    solve_time: float = 0.0

    def __repr__(self) -> str:  # one line (synthesis/display.py)
        return outfb_maps_repr(self)

    @property
    def horizon(self) -> int:
        return len(self.Y) - 1

    @property
    def method(self) -> str:
        """compile_maps' method: the output-feedback family (the realization "iop" names the circuit)."""
        return Method.SLS.value

    @property
    def parametrization(self) -> str:
        return "iop"

    def plant_taps(self) -> list:
        """G(0..taps-1), the plant's impulse-response taps the design saw (iop_plant_taps)."""
        return iop_plant_taps(self.plant, self.measurement, self.taps)


def iop_plant_taps(plant: Plant, meas: Measurement, taps: int) -> list:
    """G(0..taps-1) dense: G(0) = 0, G(t) = C A^(t-1) B."""
    A, B, C = (sp.csr_array(x).toarray() for x in (plant.A, plant.B, meas.C))
    out = [np.zeros((C.shape[0], B.shape[1]))]
    CA = C
    for _ in range(1, taps):
        out.append(CA @ B)
        CA = CA @ A
    return out


def default_taps(plant: Plant, meas: Measurement, T: int) -> int:
    """The taps of G the IOP sees when the caller names none: the first t >= 2 with ||C A^(t-1) B||_2 <=
    IOP_TAIL_TOL max_s ||C A^(s-1) B||_2 (no more than the plant needs), at most IOP_TAPS_FRACTION (T + 1) (the FIR
    equations leave Y freedom only when T is a few times the taps: on a stable ring of 8 nodes at T = 30 the
    implemented H2 is within 0.02 % of SLS output feedback's at 12 taps, 3 % above it at 4 taps and 1.3 % at 16)."""
    cap = max(2, int(round(IOP_TAPS_FRACTION * (T + 1))))
    G = iop_plant_taps(plant, meas, cap + 1)
    norms = np.array([np.linalg.norm(g, 2) for g in G])
    peak = float(norms.max(initial=0.0))
    small = np.flatnonzero(norms[2:] <= IOP_TAIL_TOL * peak) + 2
    return int(min(cap, small[0])) if small.size else cap


def _sqrt_psd(W) -> np.ndarray:
    W = sp.csr_array(W).toarray() if sp.issparse(W) else np.asarray(W, dtype=float)
    vals, vecs = np.linalg.eigh((W + W.T) / 2)
    return (vecs * np.sqrt(np.clip(vals, 0, None))) @ vecs.T


def open_loop_radius(plant: Plant) -> float:
    """rho(A) by dense eigenvalues (InputError above IOP_MAX_STATES states: the IOP is dense anyway)."""
    n = plant.n_states
    if n > IOP_MAX_STATES:
        raise InputError(f"the IOP synthesis is dense: {n} states exceed its limit {IOP_MAX_STATES}; use "
                         f"parametrization \"sls\" (sparse) for this plant")
    return float(np.abs(np.linalg.eigvals(sp.csr_array(plant.A).toarray())).max(initial=0.0))


def _check(plant: Plant, problem: SynthesisProblem, meas: Measurement, taps: int) -> float:
    """InputError for what the IOP does not take, an unstable plant first; returns rho(A)."""
    if problem.method != Method.SLS:
        raise InputError(f"the IOP is an output-feedback design; method '{problem.method}' has none (use method 'sls')")
    rho = open_loop_radius(plant)
    if rho >= 1.0:
        raise InputError(f"the IOP parametrizes controllers of open-loop stable plants only (SLSpy's IOP truncates "
                         f"G = C (zI - A)^-1 B to an FIR); this plant's spectral radius rho(A) is {rho:.6g} >= 1: use "
                         f"parametrization \"sls\" (output-feedback SLS stabilizes unstable plants), or a stable plant")
    unsupported = [(name, getattr(problem, name)) for name, off in (
        ("comm_speed", None), ("act_delay", 0), ("sense_delay", 0), ("robust", None), ("approx_locality", None),
        ("rfd", None), ("rfd_sensors", None)) if getattr(problem, name, off) not in (off,)]
    if getattr(problem, "objective", "h2") != "h2" or getattr(problem, "l1_weight", 0.0):
        unsupported.append(("objective", getattr(problem, "objective", "h2")))
    if unsupported:
        name, value = unsupported[0]
        raise InputError(f"the IOP synthesis (parametrization \"iop\", SLSpy's IOP) takes a horizon, weights, noises "
                         f"and a locality mask on Y only; {name} = {value!r} is not supported: drop it, or use "
                         f"parametrization \"sls\"")
    meas.check(plant)
    if not isinstance(taps, (int, np.integer)) or isinstance(taps, bool) or taps < 2:
        raise InputError(f"taps (the plant's impulse-response length) must be an integer >= 2, got {taps!r}")
    n, T, m, p = plant.n_states, problem.T, plant.n_inputs, meas.n_sensors
    entries = (T + 2 * taps - 1) * (n + m) * (n + p) * (T + 1) * m * p
    if entries > IOP_MAX_ENTRIES:
        raise InputError(f"the IOP least squares would hold {entries:.3g} floats (> {IOP_MAX_ENTRIES:.0e}: T = {T}, "
                         f"{n} states, {m} inputs, {p} sensors); shorten the horizon, or use parametrization \"sls\"")
    return rho


def _y_mask(plant: Plant, problem: SynthesisProblem, meas: Measurement) -> np.ndarray:
    """(m, p) bool: the entries of Y(k) the locality allows (every k), SLSpy's IOP_Cons_Sparse."""
    m, p = plant.n_inputs, meas.n_sensors
    if problem.locality is None:
        return np.ones((m, p), dtype=bool)
    # [reader node, source node], hop + 1 stored within the radius: actuator p reads sensor q
    hops = sp.csr_array(receiver_hops(plant, problem.directed, problem.locality)).toarray()
    return hops[np.ix_(plant.actuator_node, meas.sensor_node)] > 0


def _transfers(plant: Plant, problem: SynthesisProblem, meas: Measurement, taps: int):
    """Pzw, Pzu, Pyw (taps each) of z = [Q^1/2 x; R_u^1/2 u], input [w; v] (SLSpy's LTI_FIR_System)."""
    A, B, C = (sp.csr_array(x).toarray() for x in (plant.A, plant.B, meas.C))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    Q, Ru = weight_matrices(plant, problem)
    C1 = np.vstack([_sqrt_psd(Q), np.zeros((m, n))])
    D12 = np.vstack([np.zeros((n, m)), _sqrt_psd(Ru)])
    B1 = np.hstack([meas.sigma_w * np.eye(n), np.zeros((n, p))])
    D21 = np.hstack([np.zeros((p, n)), meas.sigma_v * np.eye(p)])
    Pzw, Pzu, Pyw = [np.zeros((n + m, n + p))], [D12], [D21]
    Ak = np.eye(n)
    for _ in range(1, taps):
        Pzw.append(C1 @ Ak @ B1)
        Pzu.append(C1 @ Ak @ B)
        Pyw.append(C @ Ak @ B1)
        Ak = Ak @ A
    return Pzw, Pzu, Pyw


def _convolve(F: list, G: list, length: int | None = None) -> list:
    """(F * G)(t) = sum_s F(s) G(t - s), t = 0..len(F) + len(G) - 2 (or `length` taps)."""
    total = len(F) + len(G) - 1 if length is None else length
    out = [np.zeros((F[0].shape[0], G[0].shape[1])) for _ in range(total)]
    for s, f in enumerate(F):
        for t, g in enumerate(G):
            if s + t < total:
                out[s + t] += f @ g
    return out


def _constraints(G: list, T: int, m: int, p: int, cols: np.ndarray):
    """E, e of E y = e on y = the free entries of Y (row-major per k, then k): G Y and Y G vanish beyond T,
    and so does G + G Y G (the achievability equations with X, Z, W eliminated)."""
    L = len(G)
    rows, consts = [], []
    for tau in range(T + 1, T + L):
        blocks_gy = np.zeros((p * p, (T + 1) * m * p))
        blocks_yg = np.zeros((m * m, (T + 1) * m * p))
        for k in range(max(0, tau - L + 1), min(T, tau) + 1):
            blocks_gy[:, k * m * p:(k + 1) * m * p] = np.kron(G[tau - k], np.eye(p))
            blocks_yg[:, k * m * p:(k + 1) * m * p] = np.kron(np.eye(m), G[tau - k].T)
        rows += [blocks_gy, blocks_yg]
        consts += [np.zeros(p * p), np.zeros(m * m)]
    for tau in range(T + 1, T + 2 * L - 1):
        block = np.zeros((p * m, (T + 1) * m * p))
        for k in range(0, T + 1):
            for g in range(0, L):
                h = tau - k - g
                if 0 <= h < L:
                    block[:, k * m * p:(k + 1) * m * p] += np.kron(G[g], G[h].T)
        rows.append(block)
        consts.append(-(G[tau].ravel() if tau < L else np.zeros(p * m)))
    return np.vstack(rows)[:, cols], np.concatenate(consts)


def _objective(Pzw, Pzu, Pyw, T: int, cols: np.ndarray):
    """F, a with SLSpy's objective sum_t ||(Pzw + Pzu * Y * Pyw)(t)||^2 = ||a + F y||^2."""
    L = len(Pzw)
    nz, nw = Pzw[0].shape
    m, p = Pzu[0].shape[1], Pyw[0].shape[0]
    K = [sum((np.kron(Pzu[a], Pyw[s - a].T) for a in range(max(0, s - L + 1), min(s, L - 1) + 1)),
             np.zeros((nz * nw, m * p))) for s in range(2 * L - 1)]
    total = T + 2 * L - 1
    F = np.zeros((total * nz * nw, (T + 1) * m * p))
    for tau in range(total):
        for k in range(max(0, tau - 2 * L + 2), min(T, tau) + 1):
            F[tau * nz * nw:(tau + 1) * nz * nw, k * m * p:(k + 1) * m * p] = K[tau - k]
    a = np.concatenate([Pzw[t].ravel() if t < L else np.zeros(nz * nw) for t in range(total)])
    return F[:, cols], a


def _solve(E, e, F, a):
    """argmin ||a + F y|| subject to E y = e, through the null space of E; (y, residual of E y = e)."""
    scale = max(1.0, float(np.abs(E).max(initial=0.0)))
    y0 = np.linalg.lstsq(E, e, rcond=None)[0] if E.size else np.zeros(F.shape[1])
    residual = float(np.abs(E @ y0 - e).max(initial=0.0)) if E.size else 0.0
    if residual > 1e-9 * scale * max(1.0, float(np.abs(e).max(initial=0.0))):
        return None, residual
    basis = sla.null_space(E) if E.size else np.eye(F.shape[1])
    z = np.linalg.lstsq(F @ basis, -(a + F @ y0), rcond=None)[0]
    y = y0 + basis @ z
    return y, float(np.abs(E @ y - e).max(initial=0.0)) if E.size else 0.0


def _closed_loop(A, B, C, Y: list, T: int):
    """The implemented loop's taps 0..T in section 9's names (x = R w + N v, u = M w + L v), unweighted."""
    n = A.shape[0]
    Apow = [np.eye(n)]
    for _ in range(T):
        Apow.append(Apow[-1] @ A)
    Pxw = [np.zeros((n, n))] + Apow[:T]                    # (zI - A)^-1
    Pxu = [np.zeros(B.shape)] + [Ak @ B for Ak in Apow[:T]]
    Pyw = [np.zeros(C.shape)] + [C @ Ak for Ak in Apow[:T]]
    M = _convolve(Y, Pyw, T + 1)
    R = [Pxw[k] + x for k, x in enumerate(_convolve(Pxu, M, T + 1))]
    N = _convolve(Pxu, Y, T + 1)
    return R, M, N, [y.copy() for y in Y]


def synthesize_iop(plant: Plant, problem: SynthesisProblem, meas: Measurement, taps: int | None = None) -> IOPMaps:
    """Synthesize the FIR IOP output-feedback controller of an open-loop stable plant (module docstring).

    Parameters
    ----------
    plant : Plant
        Open-loop stable (rho(A) < 1).
    problem : SynthesisProblem
        The horizon T, the weights Q and R_u and optionally a locality d (a mask on Y). Delays, robust,
        approximate localization, rfd and the non-H2 objectives are refused.
    meas : Measurement
        y = C x + v with its noises sigma_w, sigma_v.
    taps : int, optional
        The plant's impulse-response taps the design sees (SLSpy's LTI_FIR_System horizon). Default
        `default_taps`: the first tap whose norm falls to IOP_TAIL_TOL of the largest, at most
        IOP_TAPS_FRACTION (T + 1). Above
        T + 1 the FIR problem is infeasible unless G's tail vanishes; near T + 1 it forces Y = 0 (K = 0): a
        useful IOP needs T several times the taps.

    Returns
    -------
    IOPMaps

    Raises
    ------
    InputError
        An unstable plant (the message names rho(A) and the remedy), an unsupported option, or a size
        above the dense limits.
    InfeasibleError
        No FIR IOP of horizon T exists for these taps.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> from mesocircuit.synthesis.outfb import measurement
    >>> plant = mc.chain(4, spectral_radius=0.6)
    >>> maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=10, input_weight=1.0), measurement(plant, "all"))
    >>> maps.taps, maps.residual < 1e-10, round(maps.open_loop_radius, 6)
    (4, True, 0.6)
    """
    if not isinstance(plant, Plant) or not isinstance(problem, SynthesisProblem) or not isinstance(meas, Measurement):
        raise InputError("synthesize_iop needs a Plant, a SynthesisProblem and a Measurement")
    T = problem.T
    taps = default_taps(plant, meas, T) if taps is None else taps
    rho = _check(plant, problem, meas, taps)
    start = time.perf_counter()
    m, p = plant.n_inputs, meas.n_sensors
    # one BLAS thread: the same bits in any process, so the gains kept at the tolerance do not depend on it
    with one_blas_thread():
        G = iop_plant_taps(plant, meas, taps + 1)
        tail = float(np.linalg.norm(G[taps], 2)) if taps < len(G) else 0.0
        G = G[:taps]
        cols = np.flatnonzero(np.tile(_y_mask(plant, problem, meas).ravel(), T + 1))
        E, e = _constraints(G, T, m, p, cols)
        F, a = _objective(*_transfers(plant, problem, meas, taps), T, cols)
        y, residual = _solve(E, e, F, a)
        if y is None:
            raise InfeasibleError(f"no FIR IOP of horizon T = {T} exists on {taps} plant taps (the achievability "
                                  f"equations leave a residual {residual:.3g}): use taps <= T + 1 (the default), or a "
                                  f"longer horizon")
        full = np.zeros((T + 1) * m * p)
        full[cols] = y
        Y = [full[k * m * p:(k + 1) * m * p].reshape(m, p) for k in range(T + 1)]
        cost = float(np.sum((a + F @ y) ** 2))
        X = [np.eye(p) * (k == 0) + x for k, x in enumerate(_convolve(G, Y, T + 1))]
        Z = [np.eye(m) * (k == 0) + z for k, z in enumerate(_convolve(Y, G, T + 1))]
        W = _convolve(G, Z, T + 1)
        A, B, C = (sp.csr_array(x).toarray() for x in (plant.A, plant.B, meas.C))
        R, M, N, L = _closed_loop(A, B, C, Y, T)

    def csr(mats):
        out = []
        for x in mats:
            c = sp.csr_array(x)
            c.eliminate_zeros()
            out.append(c)
        return tuple(out)

    return IOPMaps(plant=plant, problem=problem, measurement=meas, X=csr(X), W=csr(W), Y=csr(Y), Z=csr(Z),
                   R=csr(R), M=csr(M), N=csr(N), L=csr(L), taps=int(taps), h2_cost=cost, residual=residual,
                   tail=tail, open_loop_radius=rho, solve_time=time.perf_counter() - start)
