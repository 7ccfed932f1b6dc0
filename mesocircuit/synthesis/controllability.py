"""What no relaxation of the supports fixes: uncontrollable modes (the PBH test), an LQR problem without a
stabilizing solution (and the actuators that would fix it), and the disturbance front the plant spreads
at `plant_speed` hops per step, which a controller reaching floor(c (k - a)) hops may never catch."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.synthesis.diagnosis import Diagnosis, Relaxation
from mesocircuit.synthesis.plant import Plant, with_actuators
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["plant_speed", "front_reachable", "complex_text", "uncontrollable_modes", "diagnose_unstabilizable",
           "PBH_LIMIT"]

# the dense PBH test (uncontrollable modes) runs up to this many states
PBH_LIMIT = 2000


def plant_speed(plant: Plant) -> int:
    """Hops per step the plant spreads a disturbance: the largest hop between nodes A couples."""
    A = sp.coo_array(plant.A)
    u, v = plant.state_node[A.row], plant.state_node[A.col]
    cross = u != v
    if not np.any(cross):
        return 0
    pairs = np.unique(np.c_[u[cross], v[cross]], axis=0)
    adjacency = plant.adjacency
    if all(adjacency[int(p), int(q)] for p, q in pairs[:10_000]):
        return 1
    from scipy.sparse.csgraph import shortest_path

    src = unique(pairs[:, 0])
    dist = shortest_path(adjacency.astype(float), unweighted=True, indices=src)
    hops = dist[np.searchsorted(src, pairs[:, 0]), pairs[:, 1]]
    return int(hops[np.isfinite(hops)].max(initial=1))


def front_reachable(comm_speed, act_delay: int, speed: int, horizon: int) -> bool:
    """Can the controller's reach floor(c (k - a)) ever catch the disturbance front s k (k < T)?"""
    if comm_speed is None or speed == 0:
        return True
    k = np.arange(1, max(horizon, 2))
    reach = np.floor(comm_speed * (k - act_delay) + 1e-9)
    return bool(np.any(reach >= speed * k))


def complex_text(lam: complex) -> str:
    """An eigenvalue as messages print it: its real part, and the imaginary part when there is one."""
    return f"{lam.real:.4g}" + ("" if abs(lam.imag) < 1e-12 else f"{lam.imag:+.4g}j")


def uncontrollable_modes(plant: Plant, unstable_only: bool = False) -> list:
    """Eigenvalues lambda of A with rank [A - lambda I, B] < n (PBH test); dense, small plants only."""
    A, B = plant.dense_A(), plant.dense_B()
    n = A.shape[0]
    modes = []
    for lam in unique(np.round(np.linalg.eigvals(A), 10)):
        if unstable_only and abs(lam) < 1.0 - 1e-9:
            continue
        pbh = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(pbh, tol=1e-8 * max(1.0, np.abs(pbh).max())) < n:
            modes.append(complex(lam))
    return modes


def _mode_nodes(plant: Plant, lam: complex) -> np.ndarray:
    """Nodes where the left eigenvector of the uncontrollable mode `lam` lives (|w| above 1e-6 of its max)."""
    A = plant.dense_A()
    vals, vecs = np.linalg.eig(A.T)
    w = np.abs(vecs[:, int(np.argmin(np.abs(vals - lam)))])
    return unique(plant.state_node[w > 1e-6 * w.max()])


def diagnose_unstabilizable(plant: Plant, problem: SynthesisProblem) -> Diagnosis:
    """LQR without a stabilizing solution: the unstable uncontrollable mode and the actuators that fix it."""
    modes = uncontrollable_modes(plant, unstable_only=True) if plant.n_states <= PBH_LIMIT else []
    if not modes:
        return Diagnosis("unknown", "the Riccati equation has no stabilizing solution, but no unstable "
                         "uncontrollable mode was found (a numerical failure?)", 0, 0)
    lam = max(modes, key=abs)
    nodes = _mode_nodes(plant, lam)
    nodes = nodes[~np.isin(nodes, plant.actuated_nodes)]
    tried = []
    for count in sorted({1, max(1, nodes.size // 2), nodes.size}):
        extra = nodes[:count]
        p2 = with_actuators(plant, extra)
        ok = not uncontrollable_modes(p2, unstable_only=True)
        tried.append(Relaxation("actuated", tuple(int(v) for v in extra), ok,
                                "stabilizable" if ok else "an unstable mode is still unreachable"))
        if ok:
            break
    return Diagnosis("unstabilizable_mode",
                     f"the mode with eigenvalue {complex_text(lam)} (|lambda| = {abs(lam):.4g} >= 1) is not reachable "
                     f"from the actuators; it lives on nodes {nodes.tolist()[:12]}", 0, int(nodes[0]) if nodes.size else 0,
                     tried=tuple(tried), at_limit=() if nodes.size else ("actuated",))
