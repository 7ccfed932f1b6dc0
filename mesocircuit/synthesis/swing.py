"""A multi-state networked plant: the swing equation of a power grid, two states per bus (angle theta
and frequency omega), discretized so that A couples only neighbouring buses.

    m_i d(omega_i)/dt = -d_i omega_i - sum_j b_ij (theta_i - theta_j) + u_i + w_i,   d(theta_i)/dt = omega_i

Symplectic (semi-implicit) Euler with step dt: omega(t+1) = omega + dt M^-1 (-D omega - L theta + u),
theta(t+1) = theta + dt omega(t+1), with L the susceptance-weighted Laplacian. Unlike the exact
zero-order hold (a dense matrix exponential) this keeps A as sparse as the grid.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.plant import Plant

__all__ = ["swing_plant"]


def swing_plant(graph: nx.Graph, inertia, damping, dt: float = 0.1, generators=None,
                susceptance: str = "susceptance", name: str = "swing") -> Plant:
    """A power-grid swing-equation plant on a network of buses, discretized: two states per bus.

    Every bus (a node of `graph`, in sorted order; the labels are kept in `Plant.node_labels`)
    has an angle and a frequency state, ordered (theta_0, omega_0, theta_1, omega_1, ...); the
    lines couple the angles through their susceptances. The step is semi-implicit with sampling
    time `dt`; a generator's input drives its bus's frequency (and, through the step, its angle).

    Parameters
    ----------
    graph : networkx.Graph
        The buses and lines, at least 2 buses.
    inertia : float or array_like
        The inertia m_i > 0 of each bus (a scalar for all).
    damping : float or array_like
        The damping d_i >= 0 of each bus (a scalar for all).
    dt : float, default 0.1
        The sampling time in seconds, > 0.
    generators : sequence of int, optional
        The 0-based buses with an actuator (default: every bus).
    susceptance : str, default "susceptance"
        The edge attribute holding each line's susceptance b_ij >= 0 (edges without it: 1).
    name : str, default "swing"
        The plant's name.

    Returns
    -------
    Plant
        2 states per bus, one actuator per generator.

    Raises
    ------
    TypeError
        `graph` is not a networkx graph.
    InputError
        Fewer than 2 buses, a non-positive dt, a negative or non-finite susceptance, inertia or
        damping, per-bus values of the wrong length, or generators out of range or repeated.

    Examples
    --------
    >>> import networkx as nx
    >>> import mesocircuit as mc
    >>> plant = mc.swing_plant(nx.path_graph(3), inertia=1.0, damping=0.5, dt=0.1, generators=[0, 2])
    >>> plant.n_nodes, plant.n_states, plant.state_node.tolist(), plant.actuator_node.tolist()
    (3, 6, [0, 0, 1, 1, 2, 2], [0, 2])
    """
    if not isinstance(graph, nx.Graph):
        raise TypeError(f"swing_plant needs a networkx graph of the buses, got {type(graph).__name__}")
    if graph.number_of_nodes() < 2:
        raise InputError("swing_plant needs a networkx graph with at least 2 buses")
    labels = tuple(sorted(graph.nodes))
    index = {label: i for i, label in enumerate(labels)}
    N = len(labels)
    m = _per_bus("inertia", inertia, N)
    d = _per_bus("damping", damping, N, allow_zero=True)
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a positive sampling time, got {dt}")
    rows, cols, vals = [], [], []
    for u, v, data in graph.edges(data=True):
        b = float(data.get(susceptance, 1.0))
        if not np.isfinite(b) or b < 0:
            raise InputError(f"line ({u}, {v}) has susceptance {b}; it must be finite and >= 0")
        i, j = index[u], index[v]
        if i != j:
            rows += [i, j, i, j]
            cols += [j, i, i, j]
            vals += [-b, -b, b, b]
    L = sp.csr_array((vals, (rows, cols)), shape=(N, N))
    Minv = sp.diags_array(1.0 / m)
    # omega(t+1) = -dt M^-1 L theta + (I - dt M^-1 D) omega + dt M^-1 u ; theta(t+1) = theta + dt omega(t+1)
    w_theta = -dt * (Minv @ L)
    w_omega = sp.diags_array(1.0 - dt * d / m)
    t_theta = sp.identity(N) + dt * w_theta
    t_omega = dt * w_omega
    A = sp.block_array([[t_theta, t_omega], [w_theta, w_omega]], format="csr")
    gens = np.arange(N) if generators is None else np.asarray(generators, dtype=np.int64).ravel()
    if gens.size == 0 or gens.min() < 0 or gens.max() >= N or unique(gens).size != gens.size:
        raise InputError(f"generators must be distinct bus indices in 0..{N - 1}, got {gens.tolist()[:8]}")
    p = np.arange(gens.size)
    B = sp.csr_array((np.r_[dt * dt / m[gens], dt / m[gens]], (np.r_[gens, N + gens], np.r_[p, p])),
                     shape=(2 * N, gens.size))
    # interleave: state 2i = theta_i, 2i + 1 = omega_i
    order = np.ravel(np.stack([np.arange(N), N + np.arange(N)], axis=1))
    A = sp.csr_array(A[order][:, order])
    B = sp.csr_array(B[order])
    topo = nx.Graph()
    topo.add_nodes_from(range(N))
    topo.add_edges_from((index[u], index[v]) for u, v in graph.edges if u != v)
    return Plant(A=A, B=B, state_node=np.repeat(np.arange(N), 2), actuator_node=gens, topology=topo,
                 name=name, node_labels=labels)


def _per_bus(name: str, value, N: int, allow_zero: bool = False) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (N,)).copy() if np.ndim(value) == 0 else \
        np.asarray(value, dtype=float).ravel()
    if arr.size != N:
        raise InputError(f"{name} has {arr.size} entries but the grid has {N} buses")
    low_ok = (arr >= 0) if allow_zero else (arr > 0)
    if not np.all(np.isfinite(arr) & low_ok):
        raise InputError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'} at every bus")
    return arr
