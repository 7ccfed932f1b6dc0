"""A user's plant: a chain of carts (position, velocity per cart) joined by springs, built from matrices as a
user would (plant_from_matrices). Shared by the tests of approximate localization with FIR and of the
implemented loop's health (issue 29)."""

import numpy as np
import scipy.linalg

from mesocircuit.io.plant_matrices import plant_from_matrices


def cart_chain(carts: int = 6, spring: float = 1.0, ground: float = 0.3, damping: float = 0.2,
               actuated=(0, 2, 4), dt: float = 0.2, scale: float = 1.05):
    """Carts on a line, springs `spring` to each neighbour and `ground` to the ground, damping `damping`, force
    actuators on the carts `actuated`; exact zero-order hold at `dt` (scipy's expm of the augmented matrix),
    entries of A below 1e-3 and of B below 1e-4 set to 0, A scaled by `scale`; node = cart."""
    n = 2 * carts
    Ac = np.zeros((n, n))
    pos, vel = np.arange(0, n, 2), np.arange(1, n, 2)
    Ac[pos, vel] = 1.0
    Ac[vel, vel] = -damping
    neighbours = np.full(carts, 2.0)
    neighbours[[0, -1]] = 1.0
    Ac[vel, pos] = -(spring * neighbours + ground)
    Ac[vel[1:], pos[:-1]] = spring
    Ac[vel[:-1], pos[1:]] = spring
    Bc = np.zeros((n, len(actuated)))
    Bc[vel[list(actuated)], np.arange(len(actuated))] = 1.0
    big = np.zeros((n + Bc.shape[1],) * 2)
    big[:n, :n], big[:n, n:] = Ac, Bc
    hold = scipy.linalg.expm(big * dt)
    A, B = hold[:n, :n], hold[:n, n:]
    A[np.abs(A) < 1e-3] = 0.0
    B[np.abs(B) < 1e-4] = 0.0
    return plant_from_matrices(scale * A, B, state_node=np.repeat(np.arange(carts), 2),
                               actuator_node=list(actuated), name="carts")
