"""A user's plant as a test helper: 6 carts on a line, each with (position, velocity), springs k = 1 to each
neighbour and 0.3 to the ground, damping 0.2, force actuators on carts 0, 2, 4, discretized exactly (zero-order
hold, scipy) at dt = 0.2, entries of A below 1e-3 and of B below 1e-4 set to 0, A scaled by 1.05 (issue 29).
Well scaled (|A| <= 1.05, |B| <= 0.2), yet its d = 2 column problems are nearly dependent in float64."""

import numpy as np
import scipy.linalg as sla

from mesocircuit import plant_from_matrices

DT = 0.2


def cart_chain_matrices(carts: int = 6, spring: float = 1.0, ground: float = 0.3, damping: float = 0.2,
                        actuated=(0, 2, 4), dt: float = DT, scale: float = 1.05):
    """(A, B) of the discretized cart chain, states ordered (x_0, v_0, x_1, v_1, ...)."""
    n, m = 2 * carts, len(actuated)
    Ac, Bc = np.zeros((n, n)), np.zeros((n, m))
    for i in range(carts):
        neighbours = [j for j in (i - 1, i + 1) if 0 <= j < carts]
        Ac[2 * i, 2 * i + 1] = 1.0
        Ac[2 * i + 1, 2 * i] = -(spring * len(neighbours) + ground)
        Ac[2 * i + 1, 2 * i + 1] = -damping
        for j in neighbours:
            Ac[2 * i + 1, 2 * j] = spring
    for p, i in enumerate(actuated):
        Bc[2 * i + 1, p] = 1.0
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = Ac, Bc
    step = sla.expm(block * dt)          # exact zero-order hold
    A, B = step[:n, :n].copy(), step[:n, n:].copy()
    A[np.abs(A) < 1e-3] = 0.0
    B[np.abs(B) < 1e-4] = 0.0
    return scale * A, B


def cart_chain(carts: int = 6, actuated=(0, 2, 4)):
    """The cart chain as a Plant: one node per cart (state_node = cart), actuators at their carts."""
    A, B = cart_chain_matrices(carts, actuated=actuated)
    return plant_from_matrices(A, B, state_node=np.repeat(np.arange(carts), 2), actuator_node=list(actuated),
                               name="cart chain", dt=DT)
