"""The plant families: ring, chain, grid (a torus is grid(periodic=True)) and from_graph (any networkx
graph), each with A scaled to a given spectral radius and, for the generated ones, an optional relative,
seeded `jitter`; and the checks of their arguments (count, spectral radius, jitter and seed)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.plant import Plant, parse_actuated, short_value
from mesocircuit.synthesis.scale import ENTRY_MAX, check_radius_range
from mesocircuit.synthesis.topology import NodeEdges, grid_edges, path_edges, ring_edges

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["ring", "chain", "grid", "from_graph", "jitter_weights", "edge_weights", "check_count", "check_radius",
           "check_jitter"]


def _circulant_like(topology: NodeEdges, spectral_radius: float, rho: float | None = None) -> sp.csr_array:
    """A = s (I + adjacency) with s chosen so that the spectral radius of A is exactly a; `rho`, when
    known in closed form, is the spectral radius of I + adjacency."""
    adj = topology.adjacency().astype(float)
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


def check_radius(spectral_radius) -> float:
    """A plant family's spectral radius as a float: TypeError for no number, InputError unless finite, >= 0
    and within the float64 safe range (scale.check_radius_range)."""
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


def check_jitter(jitter, seed) -> tuple[float, int]:
    """(jitter, seed) as (float, int): TypeError for no number, InputError unless 0 <= jitter < 1 and seed is
    an integer >= 0."""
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
    jitter, seed = check_jitter(jitter, seed)
    out = sp.csr_array(A, dtype=float, copy=True)
    out.sort_indices()
    if jitter > 0:
        rng = np.random.default_rng(seed)
        out.data *= 1.0 + jitter * rng.uniform(-1.0, 1.0, out.data.size)
    return out


def _jittered_name(base: str, jitter: float, seed: int) -> str:
    return base if jitter == 0 else f"{base}-jitter{jitter:g}-seed{seed}"


def _single_state_plant(topology: NodeEdges, A, actuated, name: str) -> Plant:
    n = topology.n_nodes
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
    n = check_count("ring nodes", n, minimum=3)
    a = check_radius(spectral_radius)
    jitter, seed = check_jitter(jitter, seed)
    topo = ring_edges(n)  # networkx.cycle_graph(n), built only if plant.topology is read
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
    n = check_count("chain nodes", n, minimum=2)
    a = check_radius(spectral_radius)
    jitter, seed = check_jitter(jitter, seed)
    topo = path_edges(n)  # networkx.path_graph(n), likewise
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
    rows = check_count("grid rows", rows, minimum=1)
    cols = rows if cols is None else check_count("grid cols", cols, minimum=1)
    if not isinstance(periodic, (bool, np.bool_)):
        raise TypeError(f"periodic must be True or False, got {periodic!r}")
    if rows * cols < 2:
        raise InputError("a grid needs at least 2 nodes; use rows, cols >= 1 with rows*cols >= 2")
    if periodic and min(rows, cols) < 3:
        raise InputError(f"a torus (periodic grid) needs rows, cols >= 3, got {rows} x {cols}: with 1 or 2 "
                         f"rows or columns the wrap-around edge is a self-loop or repeats an edge; use a "
                         f"larger grid, or periodic = false")
    a = check_radius(spectral_radius)
    jitter, seed = check_jitter(jitter, seed)
    topo = grid_edges(rows, cols, bool(periodic))
    # Cartesian product of two paths (cycles): the adjacency eigenvalues add; a path P_k has the largest
    # eigenvalue 2 cos(pi / (k + 1)), a cycle C_k (k >= 3) the eigenvalues 2 cos(2 pi j / k), largest 2
    if periodic:
        rho = 5.0
    else:
        rho = 1.0 + sum(2.0 * np.cos(np.pi / (k + 1)) for k in (rows, cols) if k > 1)
    A = jitter_weights(_circulant_like(topo, a, rho), jitter, seed)
    base = f"torus{rows}x{cols}" if periodic else f"grid{rows}x{cols}"
    return _single_state_plant(topo, A, actuated, _jittered_name(base, jitter, seed))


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
    import networkx as nx  # the caller's graph is one: already loaded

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
    rows, cols, vals, edges = [], [], [], []
    for u, v, w in zip(*edge_weights(graph, weight)):
        i, j = index[u], index[v]
        if i == j:
            rows.append(i), cols.append(i), vals.append(w)
            continue
        edges.append((i, j))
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
        a = check_radius(spectral_radius)
        rho = float(np.max(np.abs(np.linalg.eigvals(A.toarray())))) if n <= 2000 else \
            float(abs(_largest_eigenvalue(A)))
        if rho == 0:
            raise InputError("cannot rescale to a spectral radius: A is nilpotent (all eigenvalues 0)")
        if rho < 1e-150:  # a / rho would leave float64 (and every entry with it)
            raise InputError(f"cannot rescale to a spectral radius: A's is {rho:.3g}, too small to scale up in "
                             f"float64; give edge weights of a sensible size (around 1)")
        A = sp.csr_array(A * (a / rho))
    plant = _single_state_plant(NodeEdges(n, np.array(edges, dtype=np.int64)), A, actuated, name)
    object.__setattr__(plant, "node_labels", labels)
    return plant


def _largest_eigenvalue(A: sp.csr_array) -> complex:
    from scipy.sparse.linalg import eigs

    return eigs(A, k=1, which="LM")[0][0]


def edge_weights(graph: nx.Graph, weight: str = "weight") -> tuple[list, list, np.ndarray]:
    """The graph's edges (u, v lists) and their weights as floats (default 1), each checked: numeric, finite
    and within the float64 safe range |w| <= ENTRY_MAX (A[i, j] is the weight; synthesis/scale.py)."""
    us, vs, ws = [], [], []
    for u, v, data in graph.edges(data=True):
        w = data.get(weight, 1.0)
        try:
            w = float(w)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"edge ({short_value(u)}, {short_value(v)}) has non-numeric weight {short_value(repr(w))}") from None
        if not np.isfinite(w) or abs(w) > ENTRY_MAX:
            raise InputError(f"edge ({short_value(u)}, {short_value(v)}) has weight {w:.3g}; weights must be finite and within "
                             f"[-{ENTRY_MAX:g}, {ENTRY_MAX:g}] (A[i, j] is the weight: a coupling beyond a million "
                             f"per step makes synthesis ill-conditioned in float64); rescale the weights")
        us.append(u), vs.append(v), ws.append(w)
    return us, vs, np.asarray(ws, dtype=float)




def check_count(name: str, value, minimum: int) -> int:
    """`value` (a count such as n, rows or cols, named `name` in messages) as an int >= `minimum`."""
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
