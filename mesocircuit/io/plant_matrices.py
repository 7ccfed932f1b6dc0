"""Plants and measurements from a user's matrices (A, B, the state/actuator -> node maps, optionally
the topology; C and the sensor -> node map), with the defaults of the plant file layout
(plant_files.py): the one constructor the file loader, `mc.plant_from_matrices` and
`from_statespace` share."""

from __future__ import annotations

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.io.plant_file_limits import MAX_FILE_STATES
from mesocircuit.io.plant_rules import check_dt, check_input_matrix_shape, refuse_continuous_looking
from mesocircuit.synthesis.plant import Plant

__all__ = ["plant_from_matrices", "build_plant", "measurement_from_matrices", "default_topology"]


def default_topology(A: sp.csr_array, state_node: np.ndarray, n_nodes: int) -> nx.Graph:
    """Nodes u != v are joined when A couples a state of u with a state of v (conventions section 2)."""
    A = sp.coo_array(A)
    u, v = state_node[A.row], state_node[A.col]
    cross = u != v
    pairs = np.unique(np.sort(np.stack([u[cross], v[cross]], axis=1), axis=1), axis=0)
    graph = nx.Graph()
    graph.add_nodes_from(range(n_nodes))
    graph.add_edges_from(map(tuple, pairs.tolist()))
    return graph


def plant_from_matrices(A, B, state_node=None, actuator_node=None, edges=None, node_labels=None,
                        name: str = "plant", dt=None):
    """A Plant from matrices, by the same rules and defaults as a plant file.

    The defaults: state i at node i, each actuator at the node of the state(s) its B column
    drives, nodes joined where A couples them. An A that looks continuous-time (no positive
    diagonal entry, some negative) is refused unless `dt` says it is discrete-time, and a
    transposed B is named as such.

    Parameters
    ----------
    A : array_like or scipy.sparse array, shape (n, n)
        The discrete-time state matrix.
    B : array_like or scipy.sparse array, shape (n, m)
        The input matrix.
    state_node : array_like of int, optional
        The node of each state (0-based; default: state i at node i).
    actuator_node : array_like of int, optional
        The node of each actuator (default: the node of the state(s) B's column drives).
    edges : array_like of int, shape (k, 2), optional
        The topology's node pairs (default: nodes u != v joined when A couples them).
    node_labels : sequence, optional
        A label per node, kept for display.
    name : str, default "plant"
        The plant's name.
    dt : float, optional
        The sampling time A was discretized with (> 0).

    Returns
    -------
    Plant
        One checked plant, its topology built from `edges` or from A's couplings.

    Raises
    ------
    InputError
        Matrices of the wrong shape (a transposed B is named), non-numeric or non-finite entries,
        a continuous-looking A without dt, a non-positive dt, or node maps that do not fit.

    Examples
    --------
    >>> import numpy as np
    >>> import mesocircuit as mc
    >>> plant = mc.plant_from_matrices(np.array([[0.9, 0.1], [0.1, 0.9]]), np.array([[1.0], [0.0]]))
    >>> plant.n_nodes, plant.actuator_node.tolist(), plant.topology.number_of_edges()
    (2, [0], 1)
    """
    dt = check_dt(dt)
    check_input_matrix_shape(A, B)
    refuse_continuous_looking(A, dt=dt, how="say so with dt=<sampling time>")
    return build_plant(A, B, state_node, actuator_node, edges, node_labels, name=name)


def build_plant(A, B, state_node=None, actuator_node=None, edges=None, node_labels=None,
                name: str = "plant", where: str = "") -> Plant:
    """A Plant from matrices whose sampling time and orientation the caller has judged (plant_rules.py):
    the shapes, types and node maps checked, with the defaults of `plant_from_matrices`. `edges` may
    be a k x 2 array of node pairs or a networkx graph on nodes 0..N-1; `where` prefixes messages (a
    file, a StateSpace)."""
    at = f"{where}: " if where else ""
    A = _matrix(A, "A", at)
    B = _matrix(B, "B", at)
    if A.shape[0] != A.shape[1]:
        raise InputError(f"{at}A has shape {A.shape}; it must be square (n_states x n_states)")
    n = A.shape[0]
    if n == 0:
        raise InputError(f"{at}A is empty; the plant needs at least one state")
    if B.shape[0] != n:
        raise InputError(f"{at}B has shape {B.shape} but A has {n} states; B must be (n_states x n_inputs), "
                         f"i.e. {n} rows")
    if B.shape[1] == 0:
        raise InputError(f"{at}B has no columns: the plant has no actuators")
    state_node = np.arange(n) if state_node is None else _index_vector(state_node, "state_node", n, at)
    n_nodes = int(state_node.max()) + 1 if state_node.size else 0
    if state_node.min() < 0:
        raise InputError(f"{at}state_node[{int(np.argmin(state_node))}] = {int(state_node.min())} is negative; "
                         f"nodes are numbered 0..N-1")
    owned = np.bincount(state_node, minlength=n_nodes)
    if np.any(owned == 0):
        empty = np.flatnonzero(owned == 0)
        raise InputError(f"{at}state_node leaves node(s) {empty[:5].tolist()} without a state; nodes must be "
                         f"numbered 0..N-1 and every node needs at least one state")
    if actuator_node is None:
        actuator_node = _default_actuator_nodes(B, state_node, at)
    else:
        actuator_node = _index_vector(actuator_node, "actuator_node", B.shape[1], at)
        bad = np.flatnonzero((actuator_node < 0) | (actuator_node >= n_nodes))
        if bad.size:
            p = int(bad[0])
            raise InputError(f"{at}actuator_node[{p}] = {int(actuator_node[p])} is out of range: state_node "
                             f"defines nodes 0..{n_nodes - 1}")
    topology = _topology(edges, A, state_node, n_nodes, at)
    labels = tuple(range(n_nodes)) if node_labels is None else _labels(node_labels, n_nodes, at)
    return Plant(A=A, B=B, state_node=state_node, actuator_node=actuator_node, topology=topology, name=name,
                 node_labels=labels)



def _matrix(value, name: str, at: str) -> sp.csr_array:
    if sp.issparse(value):
        mat = sp.csr_array(value)
        data = mat.data
    else:
        try:
            mat = np.asarray(value)
        except Exception:  # noqa: BLE001 - anything array-like that NumPy cannot read
            raise InputError(f"{at}{name} is not a numeric matrix") from None
        data = mat
    if data.dtype.kind not in "biuf":
        what = "complex" if data.dtype.kind == "c" else f"of type {data.dtype}"
        raise InputError(f"{at}{name} is {what}; it must hold real numbers")
    if mat.ndim != 2:
        raise InputError(f"{at}{name} has {mat.ndim} dimension(s) (shape {mat.shape}); it must be a 2-D matrix")
    bad = ~np.isfinite(data.astype(float))
    if np.any(bad):
        if sp.issparse(mat):
            coo = sp.coo_array(mat)
            first = (int(coo.row[bad][0]), int(coo.col[bad][0]))
        else:
            first = tuple(int(v) for v in np.argwhere(bad)[0])
        raise InputError(f"{at}{name} has {int(bad.sum())} NaN or inf entr{'y' if bad.sum() == 1 else 'ies'} "
                         f"(first at {first}); replace them with finite numbers")
    return sp.csr_array(mat, dtype=float)


def _index_vector(value, name: str, size: int, at: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 2 and 1 in arr.shape:  # MATLAB stores vectors as 1 x n or n x 1
        arr = arr.ravel()
    if arr.ndim != 1:
        raise InputError(f"{at}{name} has shape {arr.shape}; it must be a vector of {size} node indices")
    if arr.size != size:
        raise InputError(f"{at}{name} has {arr.size} entries but {size} were expected (one per "
                         f"{ {'state_node': 'state', 'sensor_node': 'sensor'}.get(name, 'actuator')})")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            i = int(np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))[0])
            raise InputError(f"{at}{name}[{i}] = {arr[i]} is not an integer node index")
    elif arr.dtype.kind not in "iub":
        raise InputError(f"{at}{name} holds {arr.dtype} values; it must hold integer node indices")
    if arr.size and (arr.min() < 0 or arr.max() >= MAX_FILE_STATES):
        i = int(np.argmin(arr)) if arr.min() < 0 else int(np.argmax(arr))
        raise InputError(f"{at}{name}[{i}] = {int(arr[i])} is out of range; node indices run 0..N-1")
    return arr.astype(np.int64)


def _default_actuator_nodes(B: sp.csr_array, state_node: np.ndarray, at: str) -> np.ndarray:
    """Actuator p sits at the node of the state(s) column p of B drives; ambiguous columns refused."""
    Bc = sp.csc_array(B)
    Bc.eliminate_zeros()
    out = np.empty(B.shape[1], dtype=np.int64)
    for p in range(B.shape[1]):
        rows = Bc.indices[Bc.indptr[p]:Bc.indptr[p + 1]]
        nodes = unique(state_node[rows])
        if nodes.size == 0:
            raise InputError(f"{at}B[:, {p}] is all zero: actuator {p} drives no state; remove the column or "
                             f"give actuator_node")
        if nodes.size > 1:
            raise InputError(f"{at}B[:, {p}] drives states at nodes {nodes[:5].tolist()}, so actuator {p}'s node "
                             f"is ambiguous; give actuator_node (one node index per column of B)")
        out[p] = nodes[0]
    return out


def _topology(edges, A, state_node, n_nodes: int, at: str) -> nx.Graph:
    if edges is None:
        return default_topology(A, state_node, n_nodes)
    if isinstance(edges, nx.Graph):
        if sorted(edges.nodes) != list(range(edges.number_of_nodes())) or edges.number_of_nodes() != n_nodes:
            raise InputError(f"{at}the topology graph must have the nodes 0..{n_nodes - 1} (one per node of "
                             f"state_node), got {edges.number_of_nodes()} nodes")
        graph = nx.Graph()
        graph.add_nodes_from(range(n_nodes))
        graph.add_edges_from((u, v) for u, v in edges.edges if u != v)
        return graph
    arr = np.asarray(edges)
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{at}edges has shape {arr.shape}; it must be k x 2 (one node pair per row)")
    if arr.dtype.kind == "f" and (not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
        raise InputError(f"{at}edges holds non-integer entries; each row is a pair of 0-based node indices")
    if arr.dtype.kind not in "iubf":
        raise InputError(f"{at}edges holds {arr.dtype} values; it must hold integer node indices")
    arr = arr.astype(np.int64)
    bad = np.flatnonzero(((arr < 0) | (arr >= n_nodes)).any(axis=1))
    if bad.size:
        r = int(bad[0])
        raise InputError(f"{at}edges[{r}] = {arr[r].tolist()} names a node outside 0..{n_nodes - 1} "
                         f"(the nodes state_node defines)")
    graph = nx.Graph()
    graph.add_nodes_from(range(n_nodes))
    graph.add_edges_from((int(u), int(v)) for u, v in arr if u != v)
    return graph


def _labels(value, n_nodes: int, at: str) -> tuple:
    arr = np.asarray(value).ravel()
    if arr.size != n_nodes:
        raise InputError(f"{at}node_labels has {arr.size} entries but the plant has {n_nodes} nodes")
    return tuple(v.item() if hasattr(v, "item") else v for v in arr)


def measurement_from_matrices(plant: Plant, C, sensor_node=None, sigma_v: float = 0.1, sigma_w: float = 1.0,
                              where: str = "", sensed: str = "C"):
    """A Measurement y = C x + v of `plant` from a matrix C (p x n_states, dense or sparse) and, optionally,
    the node of each sensor (default: the node of the states row q reads; ambiguous rows refused)."""
    from mesocircuit.synthesis.outfb import Measurement
    from mesocircuit.synthesis.scale import check_sensor_entries

    at = f"{where}: " if where else ""
    C = _matrix(C, "C", at)
    n = plant.n_states
    if C.shape[1] != n:
        raise InputError(f"{at}C has shape {C.shape} but the plant has {n} states; C must be (n_sensors x "
                         f"n_states), i.e. {n} columns")
    if C.shape[0] == 0:
        raise InputError(f"{at}C has no rows: nothing is measured; give C one row per sensor")
    check_sensor_entries(C, at)   # the safe range A and B have (synthesis/scale.py)
    if sensor_node is None:
        sensor_node = _default_row_nodes(C, plant.state_node, at)
    else:
        sensor_node = _index_vector(sensor_node, "sensor_node", C.shape[0], at)
        bad = np.flatnonzero(sensor_node >= plant.n_nodes)
        if bad.size:
            q = int(bad[0])
            raise InputError(f"{at}sensor_node[{q}] = {int(sensor_node[q])} is out of range: the plant has nodes "
                             f"0..{plant.n_nodes - 1}")
    return Measurement(C=C, sensor_node=sensor_node, sigma_w=sigma_w, sigma_v=sigma_v, sensed=sensed)


def _default_row_nodes(C: sp.csr_array, state_node: np.ndarray, at: str) -> np.ndarray:
    """Sensor q sits at the node of the state(s) row q of C reads (vectorized; ambiguous rows refused)."""
    C = sp.csr_array(C)
    C.eliminate_zeros()
    counts = np.diff(C.indptr)
    if np.any(counts == 0):
        q = int(np.flatnonzero(counts == 0)[0])
        raise InputError(f"{at}C[{q}, :] is all zero: sensor {q} measures nothing; remove the row or give "
                         f"sensor_node")
    row = np.repeat(np.arange(C.shape[0]), counts)
    nodes = state_node[C.indices]
    lo = np.full(C.shape[0], np.iinfo(np.int64).max)
    hi = np.full(C.shape[0], -1)
    np.minimum.at(lo, row, nodes)
    np.maximum.at(hi, row, nodes)
    if np.any(lo != hi):
        q = int(np.flatnonzero(lo != hi)[0])
        raise InputError(f"{at}C[{q}, :] reads states at nodes {int(lo[q])} and {int(hi[q])}, so sensor {q}'s node "
                         f"is ambiguous; give sensor_node (one node index per row of C)")
    return lo.astype(np.int64)
