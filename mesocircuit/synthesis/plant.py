"""Networked linear plants x(t+1) = A x(t) + B u(t) + w(t), with explicit state/actuator -> node maps.

Hop distances always come from the topology graph (networkx), never from powers of A's pattern.
Generated plants (ring, chain, grid; a torus is grid(periodic=True)) may be made heterogeneous with a
relative, seeded `jitter`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import networkx as nx
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigs

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.scale import ENTRY_MAX, check_entries, check_radius_range

__all__ = [
    "Plant",
    "ring",
    "chain",
    "grid",
    "from_graph",
    "jitter_weights",
    "parse_actuated",
    "hop_table",
    "coupling_adjacency",
    "locality_hops",
    "receiver_hops",
    "transposed",
    "hops_within",
    "state_pairs",
]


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


def _short(value) -> str:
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
            raise InputError(f"actuated node {_short(v)} is out of range: the plant has nodes 0..{n_nodes - 1} "
                             f"(indices are 0-based)")
    nodes = np.asarray([int(v) for v in values], dtype=np.int64)
    if unique(nodes).size != nodes.size:
        raise InputError(f"actuated set {nodes.tolist()} lists a node twice; give each node once")
    return nodes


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
    topology : networkx.Graph
        The node graph on the integers 0..n_nodes-1 that defines hop distances (undirected:
        communication goes both ways).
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
    name, node_labels, dt, discretization
        As given.
    n_states, n_inputs, n_nodes : int
        The number of states (n), actuators (m) and network nodes.
    actuated_nodes : numpy.ndarray of int
        The sorted nodes that hold at least one actuator.

    Raises
    ------
    TypeError
        `topology` is not a networkx graph.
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
    topology: nx.Graph
    name: str = "plant"
    node_labels: tuple = field(default=())
    dt: float | None = None
    discretization: str | None = None

    def __repr__(self) -> str:  # one line, for notebooks and logs (mesocircuit.notebook)
        from mesocircuit.notebook import plant_repr

        return plant_repr(self)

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
        topo = self.topology
        if not isinstance(topo, nx.Graph):
            raise TypeError(f"the topology must be a networkx graph on the nodes 0..N-1, got {type(topo).__name__}")
        if topo.number_of_nodes() == 0:
            raise InputError("the topology is empty; give a networkx graph with at least one node")
        n_nodes = topo.number_of_nodes()
        if sorted(topo.nodes) != list(range(n_nodes)):
            raise InputError("topology nodes must be the integers 0..N-1; use from_graph() to relabel a graph")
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
        return self.topology.number_of_nodes()

    @property
    def actuated_nodes(self) -> np.ndarray:
        return unique(self.actuator_node)

    def is_connected(self) -> bool:
        return nx.is_connected(self.topology)

    def require_connected(self, why: str) -> None:
        if not self.is_connected():
            parts = nx.number_connected_components(self.topology)
            raise InputError(f"the topology is disconnected ({parts} components) but {why} needs a connected "
                             f"network; connect the components or synthesize each one separately")

    def dense_A(self) -> np.ndarray:
        return self.A.toarray()

    def dense_B(self) -> np.ndarray:
        return self.B.toarray()


def _node_adjacency(topology: nx.Graph) -> sp.csr_array:
    n = topology.number_of_nodes()
    edges = np.array([(u, v) for u, v in topology.edges if u != v], dtype=np.int64).reshape(-1, 2)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adj = sp.csr_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n, n))
    adj.sum_duplicates()
    adj.data[:] = 1
    return adj


def hop_table(topology: nx.Graph, radius: float | None) -> sp.csr_array:
    """Node-level hop distances within `radius` hops, stored as hop + 1 (so hop 0 is not a zero).

    Breadth-first by sparse frontier products; `radius=None` means the whole (component) graph.
    """
    return _breadth_first(_node_adjacency(topology), topology.number_of_nodes(), radius)


def coupling_adjacency(plant: "Plant") -> sp.csr_array:
    """The node graph of the plant's directed couplings: entry [u, v] = 1 (u != v) when a state of node u
    drives a state of node v, A[state of v, state of u] != 0 (the edge u -> v along which a disturbance at u
    reaches v, and SLSpy's d-localization propagates)."""
    A = sp.coo_array(plant.A)
    src, dst = plant.state_node[A.col], plant.state_node[A.row]
    cross = src != dst
    n = plant.n_nodes
    adj = sp.csr_array((np.ones(int(cross.sum()), dtype=np.int8), (src[cross], dst[cross])), shape=(n, n))
    adj.sum_duplicates()
    adj.data[:] = 1
    return adj


def locality_hops(plant: "Plant", directed: bool, radius: float | None) -> sp.csr_array:
    """The hop table locality counts with, hop + 1 stored within `radius` hops: row u holds the nodes a
    disturbance at node u may reach and their hops. Undirected: hop_table on the topology (symmetric).
    Directed: along `coupling_adjacency` (entry [u, v] is the hop u -> v; its transpose [v, u] is what
    a support R(k)[i, j] or a link j -> i reads as [receiver, source])."""
    if not directed:
        return hop_table(plant.topology, radius)
    return _breadth_first(coupling_adjacency(plant), plant.n_nodes, radius)


def receiver_hops(plant: "Plant", directed: bool, radius: float | None) -> sp.csr_array:
    """`locality_hops` indexed [receiver node, source node]: the hop of a support entry R(k)[i, j] (row i's
    node, column j's node) or of a link carrying node j's signal to node i. The same table when undirected."""
    table = locality_hops(plant, directed, radius)
    return transposed(table) if directed else table


def transposed(table: sp.csr_array) -> sp.csr_array:
    """A hop table's transpose as sorted CSR (directed tables: [source, receiver] <-> [receiver, source])."""
    out = sp.csr_array(table.T)
    out.sort_indices()
    return out


def hops_within(table: sp.csr_array, radius: float) -> sp.csr_array:
    """The part of a hop table (hop + 1 stored) with hop <= radius (all of it for an infinite radius)."""
    if not np.isfinite(radius):
        return table
    out = table.copy()
    out.data = np.where(out.data - 1 <= radius, out.data, 0).astype(out.data.dtype)
    out.eliminate_zeros()
    return out



def state_pairs(node_hops: sp.csr_array, row_nodes: np.ndarray, col_nodes: np.ndarray,
                full: bool = False) -> sp.csr_array:
    """Hop table (hop + 1) lifted from node pairs to (state|actuator, state) pairs: `row_nodes[i]` and
    `col_nodes[j]` the nodes of row i and column j (`full`: every pair allowed, as LQR's maps)."""
    table = sp.csr_array(node_hops[row_nodes][:, col_nodes])
    if full:
        # LQR: every pair is allowed; pairs in different components get hop 'inf' stored as a large value
        dense = table.toarray()
        dense[dense == 0] = np.iinfo(np.int32).max
        table = sp.csr_array(dense)
    table.sort_indices()
    return table



def _breadth_first(adjacency: sp.csr_array, n: int, radius: float | None) -> sp.csr_array:
    """Hop + 1 from every row node along adjacency[u, v] (u -> v), within `radius` hops (None: all)."""
    adj = adjacency.astype(bool)
    # any radius of n hops or more reaches the whole component (a huge int is no float: compare first)
    limit = int(radius) if radius is not None and radius < n else n
    visited = sp.identity(n, dtype=bool, format="csr")
    frontier = visited.copy()
    table = sp.identity(n, dtype=np.int32, format="csr")  # hop 0 stored as 1
    for hop in range(1, limit + 1):
        reached = (frontier @ adj).astype(bool)
        new = (reached.astype(np.int8) - reached.multiply(visited).astype(np.int8)).astype(bool)
        new.eliminate_zeros()
        if new.nnz == 0:
            break
        table = table + new.astype(np.int32) * (hop + 1)
        visited = (visited + new).astype(bool)
        frontier = new
    table = sp.csr_array(table)
    table.sort_indices()
    return table


def _circulant_like(topology: nx.Graph, spectral_radius: float, rho: float | None = None) -> sp.csr_array:
    """A = s (I + adjacency) with s chosen so that the spectral radius of A is exactly a; `rho`, when
    known in closed form, is the spectral radius of I + adjacency."""
    adj = _node_adjacency(topology).astype(float)
    base = sp.identity(adj.shape[0], format="csr") + adj
    if rho is None:
        rho = _spectral_radius_nonneg(base)
    return sp.csr_array(base * (spectral_radius / rho))


def _spectral_radius_nonneg(mat: sp.csr_array) -> float:
    """Perron root of a nonnegative symmetric matrix (exact for small, Lanczos for large)."""
    n = mat.shape[0]
    if n <= 400:
        return float(np.max(np.abs(np.linalg.eigvalsh(mat.toarray()))))
    # equal row sums (regular graphs: rings, tori): the Perron root is that row sum, exactly; Lanczos
    # would need ~10^5 iterations there because the top of the spectrum is clustered
    row_sums = np.asarray(mat.sum(axis=1)).ravel()
    if row_sums.max() - row_sums.min() <= 1e-14 * row_sums.max():
        return float(row_sums.max())
    from scipy.sparse.linalg import eigsh

    return float(abs(eigsh(mat, k=1, which="LA", return_eigenvectors=False, tol=1e-12)[0]))


def _check_radius(spectral_radius) -> float:
    try:
        a = float(spectral_radius)
    except (TypeError, ValueError):
        raise TypeError(f"spectral radius must be a finite number, got {spectral_radius!r}") from None
    except OverflowError:
        raise InputError(f"spectral radius must be a finite number, got {spectral_radius!r}") from None
    if not np.isfinite(a) or a < 0:
        raise InputError(f"spectral radius must be a finite number >= 0, got {spectral_radius}; it is the "
                         f"largest |eigenvalue| of A (1.8 makes the paper's ring unstable)")
    check_radius_range(a)
    return a


def _check_jitter(jitter, seed) -> tuple[float, int]:
    try:
        j = float(jitter)
    except (TypeError, ValueError):
        raise TypeError(f"jitter must be a number in [0, 1), got {jitter!r}") from None
    except OverflowError:
        raise InputError(f"jitter must be a number in [0, 1), got {jitter!r}") from None
    if isinstance(jitter, bool) or not np.isfinite(j) or not 0.0 <= j < 1.0:
        raise InputError(f"jitter must be a number in [0, 1) (a relative perturbation: 0.1 moves every weight "
                         f"by up to 10%), got {jitter!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, float, np.integer, np.floating)):
        raise TypeError(f"seed must be an integer >= 0, got {seed!r}")
    integral = isinstance(seed, (int, np.integer))
    if not integral or int(seed) < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    return j, int(seed)


def jitter_weights(A: sp.csr_array, jitter: float, seed: int = 0) -> sp.csr_array:
    """A with every stored entry (each coupling, in each direction, and each self-weight) multiplied by
    its own factor 1 + jitter * u, u ~ Uniform(-1, 1) from numpy's default_rng(seed), drawn in CSR
    order (row-major, sorted columns), so the same (A, jitter, seed) always gives the same plant.

    For a nonnegative A the spectral radius moves by at most the same factor (Perron-Frobenius:
    (1 - jitter) A <= A' <= (1 + jitter) A elementwise)."""
    jitter, seed = _check_jitter(jitter, seed)
    out = sp.csr_array(A, dtype=float, copy=True)
    out.sort_indices()
    if jitter > 0:
        rng = np.random.default_rng(seed)
        out.data *= 1.0 + jitter * rng.uniform(-1.0, 1.0, out.data.size)
    return out


def _jittered_name(base: str, jitter: float, seed: int) -> str:
    return base if jitter == 0 else f"{base}-jitter{jitter:g}-seed{seed}"


def _single_state_plant(topology: nx.Graph, A, actuated, name: str) -> Plant:
    n = topology.number_of_nodes()
    act = parse_actuated(actuated, n)
    B = sp.csr_array((np.ones(act.size), (act, np.arange(act.size))), shape=(n, act.size))
    return Plant(A=A, B=B, state_node=np.arange(n), actuator_node=act, topology=topology, name=name)


def ring(n: int = 8, spectral_radius: float = 1.8, actuated="even", jitter: float = 0.0, seed: int = 0) -> Plant:
    """The paper's ring plant: n nodes on a cycle, A = (a/3)(I + ring adjacency), one state per node.

    The spectral radius of A is a (1.8 by default: open-loop unstable); B has one column per
    actuated node, a unit entry at that node's state. With the defaults this is the paper's example
    plant (8 nodes, actuators at nodes 0, 2, 4, 6).

    Parameters
    ----------
    n : int, default 8
        Number of nodes, at least 3.
    spectral_radius : float, default 1.8
        The spectral radius a of A (finite, >= 0).
    actuated : {"even", "odd", "all"} or sequence of int, default "even"
        The actuated nodes (0-based), or a text list such as ``"0,2,4"``.
    jitter : float, default 0.0
        Relative perturbation in [0, 1) of every entry of A, drawn independently; 0 keeps the
        ring homogeneous.
    seed : int, default 0
        Seed of the jitter (a whole number >= 0).

    Returns
    -------
    Plant
        Named ``ring<n>`` (with ``-jitter<j>-seed<s>`` appended when jittered).

    Raises
    ------
    TypeError
        A node count, spectral radius, jitter or seed that is not a number.
    InputError
        Fewer than 3 nodes, a negative or non-finite spectral radius, a jitter outside [0, 1), a
        seed that is negative or not whole, or an actuated node out of range or listed twice.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> plant = mc.ring()
    >>> plant.name, plant.n_nodes, plant.actuated_nodes.tolist()
    ('ring8', 8, [0, 2, 4, 6])
    >>> plant.B.shape
    (8, 4)
    >>> mc.ring(6, actuated="all", jitter=0.1, seed=1).name
    'ring6-jitter0.1-seed1'
    """
    n = _check_count("ring nodes", n, minimum=3)
    a = _check_radius(spectral_radius)
    jitter, seed = _check_jitter(jitter, seed)
    topo = nx.cycle_graph(n)
    A = jitter_weights(_circulant_like(topo, a), jitter, seed)
    return _single_state_plant(topo, A, actuated, _jittered_name(f"ring{n}", jitter, seed))


def chain(n: int = 8, spectral_radius: float = 1.8, actuated="even", jitter: float = 0.0, seed: int = 0) -> Plant:
    """A chain plant: n nodes on a path, A = s (I + adjacency) scaled to spectral radius a.

    One state per node; the scale s makes the spectral radius of A exactly a before any jitter.

    Parameters
    ----------
    n : int, default 8
        Number of nodes, at least 2.
    spectral_radius : float, default 1.8
        The spectral radius a of A (finite, >= 0).
    actuated : {"even", "odd", "all"} or sequence of int, default "even"
        The actuated nodes (0-based).
    jitter : float, default 0.0
        Relative perturbation in [0, 1) of every entry of A.
    seed : int, default 0
        Seed of the jitter.

    Returns
    -------
    Plant
        Named ``chain<n>``.

    Raises
    ------
    TypeError
        A node count, spectral radius, jitter or seed that is not a number.
    InputError
        Fewer than 2 nodes, or a radius, jitter, seed or actuated set out of range (as for `ring`).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> plant = mc.chain(5)
    >>> plant.name, plant.n_states, plant.actuated_nodes.tolist()
    ('chain5', 5, [0, 2, 4])
    """
    n = _check_count("chain nodes", n, minimum=2)
    a = _check_radius(spectral_radius)
    jitter, seed = _check_jitter(jitter, seed)
    topo = nx.path_graph(n)
    # path graph: adjacency eigenvalues 2 cos(pi k / (n + 1)), exact (Lanczos crawls on this spectrum)
    rho = 1.0 + 2.0 * np.cos(np.pi / (n + 1))
    A = jitter_weights(_circulant_like(topo, a, rho), jitter, seed)
    return _single_state_plant(topo, A, actuated, _jittered_name(f"chain{n}", jitter, seed))


def grid(rows: int, cols: int | None = None, spectral_radius: float = 1.8, actuated="even",
         jitter: float = 0.0, seed: int = 0, periodic: bool = False) -> Plant:
    """A 2-D grid plant of rows x cols nodes, A = s (I + adjacency) scaled to spectral radius a.

    Node r*cols + c sits at row r, column c (0-based), one state per node. With `periodic` the
    wrap-around edges in both directions make it a torus.

    Parameters
    ----------
    rows : int
        Number of rows, at least 1.
    cols : int, optional
        Number of columns, at least 1 (default: `rows`); rows * cols must be at least 2.
    spectral_radius : float, default 1.8
        The spectral radius a of A (finite, >= 0).
    actuated : {"even", "odd", "all"} or sequence of int, default "even"
        The actuated nodes (0-based node indices).
    jitter : float, default 0.0
        Relative perturbation in [0, 1) of every entry of A.
    seed : int, default 0
        Seed of the jitter.
    periodic : bool, default False
        Add the wrap-around edges (a torus; needs rows, cols >= 3).

    Returns
    -------
    Plant
        Named ``grid<rows>x<cols>``, or ``torus<rows>x<cols>`` when periodic.

    Raises
    ------
    TypeError
        `periodic` is not a bool, or a count, radius, jitter or seed is not a number.
    InputError
        Too few rows, columns or nodes, a torus smaller than 3 x 3, or a radius, jitter, seed or
        actuated set out of range.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> plant = mc.grid(3, 4)
    >>> plant.name, plant.n_nodes, plant.topology.number_of_edges()
    ('grid3x4', 12, 17)
    >>> mc.grid(3, periodic=True).topology.number_of_edges()
    18
    """
    rows = _check_count("grid rows", rows, minimum=1)
    cols = rows if cols is None else _check_count("grid cols", cols, minimum=1)
    if not isinstance(periodic, (bool, np.bool_)):
        raise TypeError(f"periodic must be True or False, got {periodic!r}")
    if rows * cols < 2:
        raise InputError("a grid needs at least 2 nodes; use rows, cols >= 1 with rows*cols >= 2")
    if periodic and min(rows, cols) < 3:
        raise InputError(f"a torus (periodic grid) needs rows, cols >= 3, got {rows} x {cols}: with 1 or 2 "
                         f"rows or columns the wrap-around edge is a self-loop or repeats an edge; use a "
                         f"larger grid, or periodic = false")
    a = _check_radius(spectral_radius)
    jitter, seed = _check_jitter(jitter, seed)
    topo = _grid_topology(rows, cols, bool(periodic))
    # Cartesian product of two paths (cycles): the adjacency eigenvalues add; a path P_k has the largest
    # eigenvalue 2 cos(pi / (k + 1)), a cycle C_k (k >= 3) the eigenvalues 2 cos(2 pi j / k), largest 2
    if periodic:
        rho = 5.0
    else:
        rho = 1.0 + sum(2.0 * np.cos(np.pi / (k + 1)) for k in (rows, cols) if k > 1)
    A = jitter_weights(_circulant_like(topo, a, rho), jitter, seed)
    base = f"torus{rows}x{cols}" if periodic else f"grid{rows}x{cols}"
    return _single_state_plant(topo, A, actuated, _jittered_name(base, jitter, seed))


def _grid_topology(rows: int, cols: int, periodic: bool = False) -> nx.Graph:
    """The grid graph with node r*cols + c (the order networkx's sorted relabeling gives), built from
    integer edge arrays: relabeling grid_2d_graph's tuple nodes costs seconds at 10^5 nodes. `periodic`
    adds the edges (r, cols-1)-(r, 0) and (rows-1, c)-(0, c)."""
    index = np.arange(rows * cols).reshape(rows, cols)
    pairs = [(index[:, :-1], index[:, 1:]), (index[:-1, :], index[1:, :])]
    if periodic:
        pairs += [(index[:, -1:], index[:, :1]), (index[-1:, :], index[:1, :])]
    edges = np.concatenate([np.stack([u.ravel(), v.ravel()], axis=1) for u, v in pairs])
    topo = nx.Graph()
    topo.add_nodes_from(range(rows * cols))
    topo.add_edges_from(edges.tolist())
    return topo


def from_graph(graph: nx.Graph, actuated="all", weight: str = "weight", self_weight: float | None = None,
               spectral_radius: float | None = None, name: str = "graph") -> Plant:
    """A plant on any networkx graph: A[i, j] is the weight of edge (i, j), one state per node.

    A[i, j] = A[j, i] = the edge's weight (default 1), A[i, i] = the self-loop's weight or
    `self_weight`; optionally A is rescaled to a spectral radius. A directed graph is made
    undirected. Nodes are relabeled 0..N-1 in sorted order; the original labels are kept in
    `Plant.node_labels`.

    Parameters
    ----------
    graph : networkx.Graph
        A non-empty graph; its nodes become the plant's nodes.
    actuated : {"all", "even", "odd"} or sequence of int, default "all"
        The actuated nodes, as 0-based indices into the sorted node labels.
    weight : str, default "weight"
        The edge attribute holding the weight (edges without it weigh 1).
    self_weight : float, optional
        The diagonal entry of every node without a self-loop (None: 0).
    spectral_radius : float, optional
        Rescale A to this spectral radius (None: keep the weights as given).
    name : str, default "graph"
        The plant's name.

    Returns
    -------
    Plant
        One state per node; ``node_labels`` holds the graph's original node labels.

    Raises
    ------
    TypeError
        `graph` is not a networkx graph.
    InputError
        An empty graph, a non-finite or out-of-range weight, an A that cannot be rescaled (all
        eigenvalues 0), or an actuated set out of range.

    Examples
    --------
    >>> import networkx as nx, numpy as np
    >>> import mesocircuit as mc
    >>> plant = mc.from_graph(nx.Graph([("a", "b"), ("b", "c")]), actuated=[1], spectral_radius=1.5)
    >>> plant.node_labels, plant.actuated_nodes.tolist()
    (('a', 'b', 'c'), [1])
    >>> round(float(np.abs(np.linalg.eigvals(plant.dense_A())).max()), 6)
    1.5
    """
    if not isinstance(graph, nx.Graph):
        raise TypeError(f"from_graph needs a networkx graph, got {type(graph).__name__}")
    if graph.number_of_nodes() == 0:
        raise InputError("from_graph needs a non-empty networkx graph")
    if graph.is_directed():
        graph = graph.to_undirected()
    try:
        labels = tuple(sorted(graph.nodes))
    except TypeError:
        labels = tuple(graph.nodes)
    index = {label: i for i, label in enumerate(labels)}
    n = len(labels)
    rows, cols, vals = [], [], []
    topo = nx.Graph()
    topo.add_nodes_from(range(n))
    for u, v, w in zip(*edge_weights(graph, weight)):
        i, j = index[u], index[v]
        if i == j:
            rows.append(i), cols.append(i), vals.append(w)
            continue
        topo.add_edge(i, j)
        rows += [i, j]
        cols += [j, i]
        vals += [w, w]
    if self_weight is not None:
        if not np.isfinite(self_weight) or abs(self_weight) > ENTRY_MAX:
            raise InputError(f"self_weight must be finite and within [-{ENTRY_MAX:g}, {ENTRY_MAX:g}] (the diagonal "
                             f"of A), got {self_weight:.3g}")
        loops = {i for i, j in zip(rows, cols) if i == j}
        for i in range(n):
            if i not in loops:
                rows.append(i), cols.append(i), vals.append(float(self_weight))
    A = sp.csr_array((np.asarray(vals, dtype=float), (rows, cols)), shape=(n, n))
    if spectral_radius is not None:
        a = _check_radius(spectral_radius)
        rho = float(np.max(np.abs(np.linalg.eigvals(A.toarray())))) if n <= 2000 else \
            float(abs(eigs(A, k=1, which="LM")[0][0]))
        if rho == 0:
            raise InputError("cannot rescale to a spectral radius: A is nilpotent (all eigenvalues 0)")
        if rho < 1e-150:  # a / rho would leave float64 (and every entry with it)
            raise InputError(f"cannot rescale to a spectral radius: A's is {rho:.3g}, too small to scale up in "
                             f"float64; give edge weights of a sensible size (around 1)")
        A = sp.csr_array(A * (a / rho))
    plant = _single_state_plant(topo, A, actuated, name)
    object.__setattr__(plant, "node_labels", labels)
    return plant


def edge_weights(graph: nx.Graph, weight: str = "weight") -> tuple[list, list, np.ndarray]:
    """The graph's edges (u, v lists) and their weights as floats (default 1), each checked: numeric, finite
    and within the float64 safe range |w| <= ENTRY_MAX (A[i, j] is the weight; synthesis/scale.py)."""
    us, vs, ws = [], [], []
    for u, v, data in graph.edges(data=True):
        w = data.get(weight, 1.0)
        try:
            w = float(w)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"edge ({_short(u)}, {_short(v)}) has non-numeric weight {_short(repr(w))}") from None
        if not np.isfinite(w) or abs(w) > ENTRY_MAX:
            raise InputError(f"edge ({_short(u)}, {_short(v)}) has weight {w:.3g}; weights must be finite and within "
                             f"[-{ENTRY_MAX:g}, {ENTRY_MAX:g}] (A[i, j] is the weight: a coupling beyond a million "
                             f"per step makes synthesis ill-conditioned in float64); rescale the weights")
        us.append(u), vs.append(v), ws.append(w)
    return us, vs, np.asarray(ws, dtype=float)


def _check_count(name: str, value, minimum: int) -> int:
    # a value that is no number at all is a TypeError; a number that is not whole or too small, an InputError
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    try:
        ivalue = int(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name} must be an integer, got {value!r}") from None
    if ivalue != value or ivalue < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return ivalue


def states_of_nodes(plant: Plant) -> sp.csr_array:
    """Incidence (n_nodes x n_states): row v lists the states that live at node v."""
    n = plant.n_states
    return sp.csr_array((np.ones(n, dtype=bool), (plant.state_node, np.arange(n))), shape=(plant.n_nodes, n))


def actuators_of_nodes(plant: Plant) -> sp.csr_array:
    m = plant.n_inputs
    return sp.csr_array((np.ones(m, dtype=bool), (plant.actuator_node, np.arange(m))), shape=(plant.n_nodes, m))
