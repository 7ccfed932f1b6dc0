"""Networked linear plants x(t+1) = A x(t) + B u(t) + w(t), with explicit state/actuator -> node maps: the
frozen, checked `Plant`, the actuated-node sets, and the node incidences of states and actuators. The plant
families (ring, chain, grid, from_graph) are in families.py, the hop tables in hops.py."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.display import plant_html, plant_repr
from mesocircuit.synthesis.scale import check_entries
from mesocircuit.synthesis.topology import NodeEdges, graph_adjacency

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["Plant", "parse_actuated", "short_value", "states_of_nodes", "actuators_of_nodes", "with_actuators"]


def _as_matrix(name: str, value, shape=None) -> sp.csr_array:
    """Validate a dense or sparse matrix: 2-D, finite, the expected shape."""
    if sp.issparse(value):
        mat = sp.csr_array(value, dtype=float)
        data = mat.data
    else:
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 2:
            raise InputError(f"{name} must be a 2-D matrix, got an array with {arr.ndim} dimension(s); "
                             f"pass a NumPy array of shape (rows, cols)")
        mat = sp.csr_array(arr)
        data = arr
    if not np.all(np.isfinite(data)):
        bad = np.argwhere(~np.isfinite(mat.toarray() if mat.shape[0] * mat.shape[1] < 10**6 else mat.data))
        raise InputError(f"{name} has NaN or inf entries (first at {tuple(int(v) for v in bad[0])}); "
                         f"replace them with finite numbers")
    if shape is not None and mat.shape != shape:
        raise InputError(f"{name} has shape {mat.shape} but {shape} was expected; "
                         f"check that it matches the number of states and actuators")
    mat.eliminate_zeros()
    mat.sort_indices()
    return mat


def short_value(value) -> str:
    """A value as a message quotes it: its text, or its head and tail when longer than 24 characters."""
    text = str(value)
    return text if len(text) <= 24 else text[:10] + "..." + text[-6:]


def parse_actuated(actuated, n_nodes: int) -> np.ndarray:
    """The actuated node set from a list of node indices or one of 'all', 'even', 'odd'."""
    if isinstance(actuated, str):
        key = actuated.strip().lower()
        if key == "all":
            return np.arange(n_nodes)
        if key == "even":
            return np.arange(0, n_nodes, 2)
        if key == "odd":
            return np.arange(1, n_nodes, 2)
        try:
            actuated = [int(tok) for tok in key.replace(",", " ").split()]
        except ValueError:
            raise InputError(f"actuated set '{actuated}' is not understood; use 'all', 'even', 'odd' "
                             f"or a list of 0-based node indices such as '0,2,4'") from None
    values = list(actuated)
    if not values:
        raise InputError("the actuated set is empty; give at least one actuated node")
    for v in values:  # checked as Python integers: no float conversion that a huge index could overflow
        integral = isinstance(v, (int, np.integer)) and not isinstance(v, bool)
        if not integral and not (isinstance(v, (float, np.floating)) and float(v).is_integer()):
            raise InputError(f"actuated nodes must be integer node indices, got {values[:8]}")
        if not 0 <= int(v) < n_nodes:
            raise InputError(f"actuated node {short_value(v)} is out of range: the plant has nodes 0..{n_nodes - 1} "
                             f"(indices are 0-based)")
    nodes = np.asarray([int(v) for v in values], dtype=np.int64)
    if unique(nodes).size != nodes.size:
        raise InputError(f"actuated set {nodes.tolist()} lists a node twice; give each node once")
    return nodes


class _Topology:
    """`Plant.topology`, always a networkx graph when read. Given as `NodeEdges` (the built-in families),
    the graph is built on the first read and kept; until then the plant's node count, adjacency and
    connectivity come from the edge array, and networkx is not imported."""

    def __get__(self, plant, owner=None):
        if plant is None:
            raise AttributeError("topology")  # no class-level value: the field stays required
        given = plant.__dict__["_topology"]
        if isinstance(given, NodeEdges):
            given = given.to_networkx()
            plant.__dict__["_topology"] = given  # from now on the graph is the topology
        return given

    def __set__(self, plant, value):
        plant.__dict__["_topology"] = value


@dataclass(frozen=True, eq=False)
class Plant:
    """A networked linear plant x(t+1) = A x(t) + B u(t) + w(t), every state and actuator at a node.

    Built directly, or by `ring`, `chain`, `grid`, `from_graph`, `swing_plant`,
    `plant_from_matrices`, `load_plant_file` or `from_statespace`. It is frozen and checked once
    when built: shapes, finite entries, node maps within the topology, every node owning a state.
    Indices are 0-based throughout.

    Parameters
    ----------
    A : array_like or scipy.sparse array, shape (n_states, n_states)
        The state matrix; stored as a CSR array.
    B : array_like or scipy.sparse array, shape (n_states, n_inputs)
        The input matrix (at least one column); stored as a CSR array.
    state_node : array_like of int, shape (n_states,)
        ``state_node[i]`` is the network node of state i.
    actuator_node : array_like of int, shape (n_inputs,)
        ``actuator_node[p]`` is the network node of actuator p.
    topology : networkx.Graph or NodeEdges
        The node graph on the integers 0..n_nodes-1 that defines hop distances (undirected:
        communication goes both ways); `NodeEdges` (synthesis/topology.py) holds it as an edge
        array, made a networkx graph only when ``plant.topology`` is read.
    name : str, default "plant"
        A name for reports and file names.
    node_labels : tuple, default ()
        The original labels of the nodes when they were relabeled 0..n_nodes-1 (e.g. by
        `from_graph`); empty when the nodes are their own labels.
    dt : float, optional
        The sampling time in seconds (None: not stated).
    discretization : str, optional
        How a continuous-time plant was made discrete (e.g. a zero-order hold); None when it was
        given in discrete time.

    Attributes
    ----------
    A, B : scipy.sparse.csr_array
        The plant matrices.
    state_node, actuator_node : numpy.ndarray of int
        The node of each state and of each actuator.
    topology : networkx.Graph
        The node graph of hop distances.
    adjacency : scipy.sparse.csr_array
        Its undirected adjacency (n_nodes x n_nodes, int8 ones, no self-loops), which the hop
        tables walk.
    name, node_labels, dt, discretization
        As given.
    n_states, n_inputs, n_nodes : int
        The number of states (n), actuators (m) and network nodes.
    actuated_nodes : numpy.ndarray of int
        The sorted nodes that hold at least one actuator.

    Raises
    ------
    TypeError
        `topology` is neither a networkx graph nor `NodeEdges`.
    InputError
        A matrix that is not 2-D, holds NaN or inf, or has the wrong shape; a node map of the wrong
        length or naming a node outside the topology; topology nodes other than 0..N-1; a node
        without a state.

    Examples
    --------
    >>> import numpy as np, networkx as nx
    >>> import mesocircuit as mc
    >>> plant = mc.Plant(A=np.array([[1.0, 0.2], [0.2, 1.0]]), B=np.array([[1.0], [0.0]]),
    ...                  state_node=[0, 1], actuator_node=[0], topology=nx.path_graph(2), name="pair")
    >>> plant.n_states, plant.n_inputs, plant.n_nodes
    (2, 1, 2)
    >>> plant.A.shape, plant.actuated_nodes.tolist()
    ((2, 2), [0])
    """

    A: sp.csr_array
    B: sp.csr_array
    state_node: np.ndarray
    actuator_node: np.ndarray
    topology: nx.Graph = _Topology()
    name: str = "plant"
    node_labels: tuple = field(default=())
    dt: float | None = None
    discretization: str | None = None

    def __repr__(self) -> str:  # one line, for notebooks and logs (synthesis/display.py)
        return plant_repr(self)

    def _repr_html_(self) -> str:
        return plant_html(self)

    def __post_init__(self):
        A = _as_matrix("A", self.A)
        if A.shape[0] != A.shape[1]:
            raise InputError(f"A must be square, got shape {A.shape}")
        n = A.shape[0]
        B = _as_matrix("B", self.B)
        if B.shape[0] != n:
            raise InputError(f"B has {B.shape[0]} rows but A has {n} states; B must be (n_states x n_inputs)")
        if B.shape[1] == 0:
            raise InputError("B has no columns: the plant has no actuators; give at least one actuated node")
        n_nodes = _check_topology(self.__dict__["_topology"])
        state_node = np.asarray(self.state_node, dtype=np.int64).ravel()
        actuator_node = np.asarray(self.actuator_node, dtype=np.int64).ravel()
        if state_node.size != n:
            raise InputError(f"state_node has {state_node.size} entries but the plant has {n} states")
        if actuator_node.size != B.shape[1]:
            raise InputError(f"actuator_node has {actuator_node.size} entries but B has {B.shape[1]} columns")
        for label, arr in (("state_node", state_node), ("actuator_node", actuator_node)):
            bad = arr[(arr < 0) | (arr >= n_nodes)]
            if bad.size:
                raise InputError(f"{label} refers to node {int(bad[0])}, but the topology has nodes "
                                 f"0..{n_nodes - 1}")
        check_entries(A, B)  # the float64 safe range (synthesis/scale.py), before anything is solved
        if unique(state_node).size != n_nodes:
            missing = sorted(set(range(n_nodes)) - set(state_node.tolist()))
            raise InputError(f"topology node(s) {missing[:5]} own no state; every node needs at least one state")
        for name, value in (("A", A), ("B", B), ("state_node", state_node), ("actuator_node", actuator_node)):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)
        if not self.node_labels:
            object.__setattr__(self, "node_labels", tuple(range(n_nodes)))
        if self.dt is not None:
            from mesocircuit.synthesis.discretize import check_sampling_time

            object.__setattr__(self, "dt", check_sampling_time(self.dt, "Plant"))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_nodes(self) -> int:
        given = self.__dict__["_topology"]
        return given.n_nodes if isinstance(given, NodeEdges) else given.number_of_nodes()

    @property
    def adjacency(self) -> sp.csr_array:
        given = self.__dict__["_topology"]
        return given.adjacency() if isinstance(given, NodeEdges) else graph_adjacency(given)

    @property
    def actuated_nodes(self) -> np.ndarray:
        return unique(self.actuator_node)

    def is_connected(self) -> bool:
        return self._components() == 1

    def _components(self) -> int:
        """The number of connected components of the topology."""
        from scipy.sparse.csgraph import connected_components

        return int(connected_components(self.adjacency, directed=False, return_labels=False))

    def require_connected(self, why: str) -> None:
        if not self.is_connected():
            parts = self._components()
            raise InputError(f"the topology is disconnected ({parts} components) but {why} needs a connected "
                             f"network; connect the components or synthesize each one separately")

    def dense_A(self) -> np.ndarray:
        return self.A.toarray()

    def dense_B(self) -> np.ndarray:
        return self.B.toarray()


def _check_topology(topo) -> int:
    """The node count of a topology given to `Plant`: a networkx graph on 0..N-1 or `NodeEdges`."""
    if isinstance(topo, NodeEdges):
        return topo.n_nodes
    import networkx as nx  # already loaded when the caller built a networkx graph

    if not isinstance(topo, nx.Graph):
        raise TypeError(f"the topology must be a networkx graph on the nodes 0..N-1, got {type(topo).__name__}")
    if topo.number_of_nodes() == 0:
        raise InputError("the topology is empty; give a networkx graph with at least one node")
    n_nodes = topo.number_of_nodes()
    if sorted(topo.nodes) != list(range(n_nodes)):
        raise InputError("topology nodes must be the integers 0..N-1; use from_graph() to relabel a graph")
    return n_nodes


def states_of_nodes(plant: Plant) -> sp.csr_array:
    """Incidence (n_nodes x n_states): row v lists the states that live at node v."""
    n = plant.n_states
    return sp.csr_array((np.ones(n, dtype=bool), (plant.state_node, np.arange(n))), shape=(plant.n_nodes, n))


def actuators_of_nodes(plant: Plant) -> sp.csr_array:
    """Incidence (n_nodes x n_inputs): row v lists the actuators that sit at node v."""
    m = plant.n_inputs
    return sp.csr_array((np.ones(m, dtype=bool), (plant.actuator_node, np.arange(m))), shape=(plant.n_nodes, m))


def with_actuators(plant: Plant, nodes) -> Plant:
    """The plant with one more actuator on every state of each of `nodes`."""
    states = np.flatnonzero(np.isin(plant.state_node, nodes))
    extra = sp.csr_array((np.ones(states.size), (states, np.arange(states.size))),
                         shape=(plant.n_states, states.size))
    B = sp.hstack([plant.B, extra], format="csr")
    act = np.r_[plant.actuator_node, plant.state_node[states]]
    return Plant(A=plant.A, B=B, state_node=plant.state_node, actuator_node=act, topology=plant.topology,
                 name=plant.name)
