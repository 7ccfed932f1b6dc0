"""The loop an output-feedback graph implements (conventions section 9), from its kept gains and its C: the
read-back matrices' indices (R_, M_, N_, L_), the loop polynomial over s = [x; beta] (`loop_polynomial`), the
structural test that every closed-loop map is finite (`finite_loop`), and its health (`loop_health`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.methods import Method
from mesocircuit.linalg.companion import ROUNDOFF_UNITS, companion_radius_of
from mesocircuit.linalg.spectral import SpectralRadius
from mesocircuit.realizations.base import Gains
from mesocircuit.realizations.health import HealthReport, health_report

__all__ = ["R_", "M_", "N_", "L_", "loop_polynomial", "finite_loop", "loop_health"]

# the read-back matrices of an output-feedback graph's gains
R_, M_, N_, L_ = 0, 1, 2, 3


def loop_polynomial(A, B, C, gains: Gains, T: int) -> list:
    """D_1 .. D_{T+1} of the executed loop s(t) + sum_j D_j s(t-j) = 0 over s = [x; beta] (2n), from
    x(t) = A x(t-1) + B u(t-1), u(t) = sum M(k) beta(t+1-k) + sum L(k) C x(t-k) and
    beta(t) = -sum R(k) beta(t+1-k) - sum N(k) C x(t-k): G_j[x, x] = A [j = 1] + B L(j-1) C, G_j[x, beta] = B M(j),
    G_j[beta, x] = -N(j) C, G_j[beta, beta] = -R(j+1); D_j = -G_j."""
    n, m = B.shape
    p = C.shape[0]
    A, B, C = sp.csr_array(A), sp.csr_array(B), sp.csr_array(C)
    R = gains.elements(R_, T + 3, n, n)
    M = gains.elements(M_, T + 2, m, n)
    N = gains.elements(N_, T + 2, n, p)
    L = gains.elements(L_, T + 2, m, p)
    D = []
    for j in range(1, T + 2):
        xx = B @ L[j - 1] @ C + (A if j == 1 else sp.csr_array((n, n)))
        G = sp.block_array([[xx, B @ M[j]], [-(N[j] @ C), -R[j + 1]]], format="csr")
        G.eliminate_zeros()
        D.append(sp.csr_array(-G))
    return D


def loop_health(plant, C, gains: Gains, T: int, fir) -> HealthReport:
    """HealthReport of the loop the kept gains of horizon T implement with the plant and the measurement C: the
    radius of the polynomial loop of `loop_polynomial` (companion over s's history; linalg/companion.py's
    companion_radius_of: dense when small; above that exact through the Fourier modes of the plant's node
    translation when the loop's D_k are block-circulant under it, s's x and beta parts both belonging to
    their state's node; else periodic blocks reduced exactly and large ones bracketed)."""
    if finite_loop(plant.A, plant.B, C, gains, T):
        # nilpotent by structure, decided before any eigenvalue: the companion below has every pole at 0, but
        # only through cancellations, so its dense eigenvalues would show round-off as |lambda| ~ 1e-16^(1/k)
        return health_report(Method.SLS.value, not fir, None, None, _finite_note())
    D = loop_polynomial(plant.A, plant.B, C, gains, T)
    owner = None if plant.state_node is None else np.r_[plant.state_node, plant.state_node]
    rho = companion_radius_of(D, plant=plant if owner is not None else None, owner=owner)
    rho = type(rho)(rho.value, rho.lower, rho.upper, rho.exact,
                    f"output-feedback loop over s = [x; beta] from the graph's gains: {rho.note}")
    return health_report(Method.SLS.value, not fir, None, None, rho)


def _finite_note() -> SpectralRadius:
    return SpectralRadius(0.0, 0.0, 0.0, True, "exact: the kept gains meet both feasibility recursions of conventions "
                          "section 9 and the FIR ends (to round-off), so every closed-loop map of the loop is finite "
                          "and every pole is at 0")


def finite_loop(A, B, C, gains: Gains, T: int) -> bool:
    """Whether the kept gains R~ (R~(1) = I), M~, N~, L~ meet every equation of conventions section 9 with the FIR
    ends (X(T+1) = 0) to the round-off of the terms forming each one (ROUNDOFF_UNITS unit round-offs per
    product summed, at the largest term of its equation family): then x, u, beta answer every injected signal
    with finite responses, so the loop is nilpotent (every pole at 0), exactly."""
    n, m = B.shape
    p = C.shape[0]
    A, B, C = sp.csr_array(A), sp.csr_array(B), sp.csr_array(C)
    R = gains.elements(R_, T + 2, n, n)
    M = gains.elements(M_, T + 2, m, n)
    N = gains.elements(N_, T + 2, n, p)
    L = gains.elements(L_, T + 2, m, p)
    R[1] = sp.identity(n, format="csr")
    widest = max(int(np.diff(x.indptr).max(initial=0)) for x in (A, B, sp.csr_array(A.T), sp.csr_array(C.T)))
    unit = np.finfo(float).eps * ROUNDOFF_UNITS * (1 + 2 * widest)
    # each equation: the next element, then the (left factor, element) products that should sum to it
    families = (
        [(R[k + 1], ((A, R[k]), (B, M[k]))) for k in range(1, T + 1)],
        [(R[k + 1], ((R[k], A), (N[k], C))) for k in range(1, T + 1)],
        [(N[1], ((B, L[0]),))] + [(N[k + 1], ((A, N[k]), (B, L[k]))) for k in range(1, T + 1)],
        [(M[1], ((L[0], C),))] + [(M[k + 1], ((M[k], A), (L[k], C))) for k in range(1, T + 1)],
    )
    for family in families:
        scale, worst = 0.0, 0.0
        for nxt, products in family:
            residual = sp.csr_array(nxt) - sum(sp.csr_array(a @ b) for a, b in products)
            worst = max(worst, float(abs(residual).max()) if residual.nnz else 0.0)
            scale = max([scale, float(abs(nxt).max()) if nxt.nnz else 0.0]
                        + [float(sp.csr_array(abs(a) @ abs(b)).max()) if (a.nnz and b.nnz) else 0.0
                           for a, b in products])
        if worst > unit * scale:
            return False
    return True

