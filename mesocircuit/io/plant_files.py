"""Plants a user brings: matrices (A, B, the state/actuator -> node maps, optionally the topology)
from Python, from `.npz` or `.mat` files (topologies from graph files: graph_files.py). Files are
data, never code (conventions section 2): an `.npz` member is never unpickled (object arrays are
refused), only the known entries are read, and each only after every one of their headers (dtype,
shape, the bytes the zip directory says the member holds) was checked against the byte limit
(MAX_PLANT_BYTES); a `.mat` file likewise through whosmat and a count of what its compressed
variables inflate to. Each malformed or hostile file gets one InputError naming the file (escaped,
display.py) and the array, and what is wrong.

File layout (`.npz` and `.mat` use the same names, all indices 0-based):
  A               n x n, discrete time: x(t+1) = A x(t) + B u(t) + w(t)
  B               n x m
  state_node      length n, optional (default: state i lives at node i)
  actuator_node   length m, optional (default: the node of the state(s) B's column drives)
  edges           k x 2 node pairs, optional (default: nodes u != v joined when A couples them)
  node_labels     length N strings or numbers, optional (kept for display)
  dt              scalar, optional: the sampling time A was discretized with (> 0); dt = 0 marks a
                  continuous-time x' = A x + B u, discretized by zero-order hold when the reader gives the
                  sampling time (`dt=`, the spec key plant.dt, --dt; synthesis/discretize.py), else refused
  C               p x n, optional (output feedback, conventions section 9): y(t) = C x(t) + v(t); dense or
                  sparse like A and B. State feedback ignores it; `load_output_plant_file` reads it.
  sensor_node     length p, optional (only with C): the node of sensor q (default: the node of the
                  state(s) row q of C reads; a row reading states at several nodes must be placed)
In `.npz`, a scipy sparse A, B or C is stored as the arrays `scipy.sparse.save_npz` writes, each
prefixed with the matrix name and a double underscore: A__format, A__shape, A__data, A__indices,
A__indptr (CSR/CSC) or A__row, A__col (COO). `save_plant_npz` writes this layout. In `.mat`, MATLAB
sparse matrices are read as they are.
"""

from __future__ import annotations

import lzma
import struct
import zipfile
import zlib
from pathlib import Path

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.display import display_path, excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.plant import Plant
from mesocircuit.io.plant_rules import check_input_matrix_shape, refuse_continuous_looking

__all__ = ["plant_from_matrices", "load_plant_file", "discretized_plant", "load_output_plant_file", "measurement_from_matrices",
           "save_plant_npz", "load_edge_graph", "plant_from_edge_file",
           "default_topology", "plant_bytes_limit", "MAX_FILE_STATES", "MAX_DENSE_ENTRIES", "MAX_PLANT_BYTES"]

# refused before anything is read: more states than the spec's node limit, or a dense array beyond
# 2^28 entries; a sparse matrix may hold at most this many stored entries
MAX_FILE_STATES = 10**6
MAX_DENSE_ENTRIES = 2**28
MAX_SPARSE_ENTRIES = 2 * 10**8
# and, summed over the arrays that are read (unknown .npz members and .mat variables never are), at
# most this many bytes (1 GiB: a dense 11585 x 11585 A; also at most a quarter of the memory available,
# plant_bytes_limit), from the .npy headers and zip directory, or whosmat and a streaming inflate count,
# before anything is inflated; node labels at most this many characters
MAX_PLANT_BYTES = 2**30
MAX_LABEL_CHARS = 256
_KNOWN = ("A", "B", "state_node", "actuator_node", "edges", "node_labels", "dt", "C", "sensor_node")
_MATRICES = ("A", "B", "C")   # the members that may be stored sparse
_SPARSE_PARTS = ("format", "shape", "data", "indices", "indptr", "row", "col")


# ---------------------------------------------------------------- matrices -> Plant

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
                        name: str = "plant", where: str = "") -> Plant:
    """A Plant from matrices, with the defaults of the module docstring. `edges` may be a k x 2
    array of node pairs or a networkx graph on nodes 0..N-1; `where` prefixes messages (a file)."""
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


# ---------------------------------------------------------------- .npz / .mat files

def load_plant_file(path, name: str | None = None, dt: float | None = None) -> Plant:
    """Read a plant from a `.npz` or `.mat` file: A, B and optionally the node maps and topology.

    The file holds A (n x n, discrete time), B (n x m) and optionally ``state_node`` (default:
    state i at node i), ``actuator_node`` (default: the node of the state(s) B's column drives),
    ``edges`` (k x 2 node pairs; default: nodes joined where A couples them), ``node_labels`` and
    ``dt`` (the sampling time; dt = 0 marks a continuous-time A); all indices 0-based. Files are
    data, never code: an `.npz` member is never unpickled, and every header is checked against the
    1 GiB limit before anything is inflated. C and ``sensor_node``, if present, are checked but
    play no part (state feedback). `save_plant_npz` writes this layout.

    Parameters
    ----------
    path : str or pathlib.Path
        The `.npz` or `.mat` file.
    name : str, optional
        The plant's name (default: the file's stem).
    dt : float, optional
        The sampling time for a file that declares continuous time (dt = 0 in it), which is then
        discretized by zero-order hold (the plant's `discretization` says so); a file without
        dt = 0 refuses it.

    Returns
    -------
    Plant
        Named `name` (default: the file's stem), with the file's sampling time as ``dt``.

    Raises
    ------
    TypeError
        `path` is not a str or path-like.
    InputError
        A missing, malformed, hostile or too large file; an array of the wrong shape or type (the
        message names the file and the array); an A that looks continuous-time without dt.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import mesocircuit as mc
    >>> ring = mc.ring()
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder) / "ring.npz"
    ...     mc.save_plant_npz(path, ring.A, ring.B, actuator_node=ring.actuator_node)
    ...     plant = mc.load_plant_file(path)
    >>> plant.name, plant.n_states, plant.actuator_node.tolist()
    ('ring', 8, [0, 2, 4, 6])
    """
    return _load(path, name, dt)[0]


def load_output_plant_file(path, name: str | None = None, sigma_v: float = 0.1, sigma_w: float = 1.0,
                           dt: float | None = None):
    """(Plant, Measurement or None) from `.npz` or `.mat`: the plant as `load_plant_file` reads it and,
    when the file holds C, the measurement y = C x + v (sensor_node from the file or its default; a
    zero-order hold leaves C as it is: y is sampled at the same instants as x)."""
    plant, arrays, where = _load(path, name, dt)
    if "C" not in arrays:
        if "sensor_node" in arrays:
            raise InputError(f"{where}: holds sensor_node but no C; store C (n_sensors x n_states) beside it, or "
                             f"drop sensor_node")
        return plant, None
    return plant, measurement_from_matrices(plant, arrays["C"], arrays.get("sensor_node"), sigma_v=sigma_v,
                                            sigma_w=sigma_w, where=where)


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


def _load(path, name: str | None, sampling: float | None = None):
    """(Plant, the arrays read, the escaped path) of a plant file; `sampling` discretizes a file with dt = 0."""
    path = Path(path)
    where = display_path(path)
    if not path.is_file():
        raise InputError(f"plant file {where} does not exist (or is not a file)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = _read_npz(path, where)
    elif suffix == ".mat":
        arrays = _read_mat(path, where)
    else:
        raise InputError(f"plant file {where} has suffix {excerpt(path.suffix)}; give a .npz (NumPy) or .mat "
                         f"(MATLAB) file holding A and B")
    if "dt" in arrays:
        dt = np.asarray(arrays["dt"])
        if dt.dtype.kind not in "biuf":
            what = "complex" if dt.dtype.kind == "c" else f"of type {dt.dtype}"
            raise InputError(f"{where}: dt is {what}; it must be one real number > 0 (the sampling time)")
        dt = dt.astype(float).ravel()
        if dt.size != 1 or not np.isfinite(dt[0]) or dt[0] < 0:
            raise InputError(f"{where}: dt must be one number >= 0 (the sampling time), got {dt.tolist()[:4]}")
        if dt[0] == 0 and sampling is None:
            raise InputError(f"{where}: dt = 0 marks A as continuous-time; mesocircuit needs the discrete-time "
                             f"plant x(t+1) = A x(t) + B u(t): give the sampling time to have it discretized by "
                             f"zero-order hold (--dt SECONDS, the spec key plant.dt, or load_plant_file(path, dt=...)), "
                             f"or discretize it yourself (control.c2d, scipy.signal.cont2discrete) and store dt > 0")
        if dt[0] > 0 and sampling is not None and float(sampling) != dt[0]:
            raise InputError(f"{where}: the file is discrete-time with dt = {dt[0]:g}, but dt = {float(sampling):g} was "
                             f"given to discretize it; drop the dt you gave (--dt, plant.dt), or store dt = 0 with the "
                             f"continuous-time A and B")
        file_dt = float(dt[0])
    else:
        if sampling is not None:
            raise InputError(f"{where} does not declare continuous time (it holds no dt), so the dt given has nothing "
                             f"to discretize; store dt = 0 beside a continuous-time A to have it discretized, or "
                             f"dt = <sampling time> if A already is discrete-time (and drop --dt / plant.dt)")
        refuse_continuous_looking(arrays["A"], where, how="store dt = <sampling time> beside it (or dt = 0 and give "
                                                          "--dt to have it discretized here)")
        file_dt = None
    check_input_matrix_shape(arrays["A"], arrays["B"], where)
    plant = plant_from_matrices(arrays["A"], arrays["B"], arrays.get("state_node"), arrays.get("actuator_node"),
                                arrays.get("edges"), arrays.get("node_labels"),
                                name=name or path.stem, where=where)
    if file_dt == 0:
        plant = discretized_plant(plant, sampling, "plant file (dt = 0 in it)", where)
    elif file_dt is not None:
        plant = _with_dt(plant, file_dt)
    return plant, arrays, where


def _with_dt(plant: Plant, dt: float | None, discretization: str | None = None, A=None, B=None) -> Plant:
    return Plant(A=plant.A if A is None else A, B=plant.B if B is None else B, state_node=plant.state_node,
                 actuator_node=plant.actuator_node, topology=plant.topology, name=plant.name,
                 node_labels=plant.node_labels, dt=dt, discretization=discretization)


def discretized_plant(plant: Plant, dt: float, source: str, where: str = "") -> Plant:
    """`plant`, whose A and B are continuous-time, sampled every `dt` with a zero-order hold (synthesis/
    discretize.py). The node maps and the topology stay those of the continuous plant: exp(A dt) couples
    nodes beyond their physical neighbours (with entries that fall off with the hop count), and the
    communication network a controller uses is the physical one."""
    from mesocircuit.synthesis.discretize import discretization_note, discretize

    Ad, Bd = discretize(plant.A, plant.B, dt, where)
    return _with_dt(plant, float(dt), discretization_note(float(dt), source), A=Ad, B=Bd)


def plant_bytes_limit() -> int:
    """The most bytes the arrays a plant file's known entries hold may add up to: MAX_PLANT_BYTES, and
    no more than a quarter of the memory available now (reading, converting to float and to CSR
    holds a few copies)."""
    from mesocircuit.core.memory import available_memory

    return min(MAX_PLANT_BYTES, available_memory() // 4)


def _names(names) -> str:
    """Member names found in a file, for a message: at most five, each a short escaped excerpt."""
    names = sorted(names)
    shown = ", ".join(excerpt(n, 24) for n in names[:5])
    return (shown + (f" and {len(names) - 5} more" if len(names) > 5 else "")) or "none"


def _require_a_and_b(names, where: str) -> None:
    """Refuse a file without A and B (dense, or as sparse parts) before anything in it is read."""
    if "A" not in names and "A__data" not in names and {"format", "shape", "data"} <= set(names):
        raise InputError(f"{where} holds a single sparse matrix (scipy.sparse.save_npz); a plant file needs A and B: "
                         f"store them with mesocircuit.save_plant_npz, or as A__data, A__indices, ... (see "
                         f"'Plants and files' in the user guide, docs/guide/01-plants.md)")
    for key in ("A", "B"):
        if key not in names and f"{key}__data" not in names:
            raise InputError(f"{where}: no array named '{key}' (found: {_names(names)}); a plant file holds "
                             f"A (n x n) and B (n x m)")


def _wanted(key: str) -> bool:
    """Is this member read? The known entries and A's / B's sparse parts; anything else stays unread."""
    if key in _KNOWN:
        return True
    matrix, sep, part = key.partition("__")
    return bool(sep) and matrix in _MATRICES and part in _SPARSE_PARTS


def _kinds_for(key: str) -> str:
    """The dtype kinds an entry may have (NumPy's dtype.kind letters)."""
    if key == "node_labels":
        return "biufUS"
    if key.endswith("__format"):
        return "US"
    if key.endswith(("__shape", "__indices", "__indptr", "__row", "__col")):
        return "iu"
    return "biuf"


# zip members numpy.savez writes are stored or deflated; zipfile can also read these
_ZIP_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate", zipfile.ZIP_BZIP2: "bzip2",
                zipfile.ZIP_LZMA: "lzma"}
_CHUNK = 1 << 21
# what reading a damaged or foreign zip member can raise (zlib/bz2/lzma streams, CRC, truncation)
_MEMBER_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError,
                  SyntaxError, TypeError, lzma.LZMAError)


def _read_npz(path: Path, where: str) -> dict:
    """The known members of an .npz, read only after every one of their headers was checked: the
    zip directory says how many bytes each member inflates to, the .npy header what it declares;
    both must agree, and their sum must be within plant_bytes_limit(). Unknown members stay unread."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as exc:
        raise InputError(f"{where} is not a readable .npz archive ({excerpt(exc, 60)}); write it with "
                         f"numpy.savez") from None
    with archive:
        members = {info.filename[:-4]: info for info in archive.infolist() if info.filename.endswith(".npy")}
        _require_a_and_b(members, where)
        headers = {key: _npy_header(archive, info, where, key) for key, info in members.items() if _wanted(key)}
        _check_sizes(headers, where)
        out = {key: _npy_data(archive, members[key], header, where, key) for key, header in headers.items()}
    for matrix in _MATRICES:
        parts = {p: out.pop(f"{matrix}__{p}") for p in _SPARSE_PARTS if f"{matrix}__{p}" in out}
        if parts:
            if matrix in out:
                raise InputError(f"{where}: holds both a dense {matrix} and sparse parts {matrix}__*; keep one")
            out[matrix] = _sparse_from_parts(parts, matrix, where)
    return out


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    if info.flag_bits & 0x1:
        return "is encrypted (plant files are plain numpy.savez archives, without a password)"
    if info.compress_type not in _ZIP_METHODS:
        return (f"uses zip compression method {info.compress_type}, which cannot be read (numpy.savez stores or "
                f"deflates)")
    return None


def _npy_header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, key: str):
    """(shape, dtype, fortran_order, offset of the data) from a member's .npy header, checked."""
    from numpy.lib import format as npformat

    problem = _member_problem(info)
    if problem:
        raise InputError(f"{where}: array '{key}' {problem}; write the file again with numpy.savez")
    try:
        with archive.open(info) as fh:
            version = npformat.read_magic(fh)
            reader = {(1, 0): npformat.read_array_header_1_0, (2, 0): npformat.read_array_header_2_0}.get(version)
            if reader is None:
                raise ValueError(f"unsupported .npy version {version}")
            shape, fortran, dtype = reader(fh)
            offset = fh.tell()
    except Exception as exc:  # noqa: BLE001 - numpy's header parser (ast, tokenize) raises assorted errors
        if isinstance(exc, MemoryError):
            raise
        broken = isinstance(exc, (zlib.error, zipfile.BadZipFile, EOFError, OSError, lzma.LZMAError))
        what = "is damaged (its compressed data does not inflate)" if broken else "is not a readable .npy member"
        raise InputError(f"{where}: array '{key}' {what} ({type(exc).__name__}: {excerpt(exc, 60)}); write the "
                         f"file again with numpy.savez") from None
    if any(int(s) < 0 for s in shape):
        raise InputError(f"{where}: array '{key}' declares the shape {excerpt(tuple(shape))}, with a negative length; "
                         f"the file is damaged or was not written by numpy.savez")
    if dtype.hasobject:
        raise InputError(f"{where}: array '{key}' is an object array, which needs pickle to be read; plant files "
                         f"are data, never code: store plain numeric arrays")
    if dtype.kind not in _kinds_for(key):
        what = "complex" if dtype.kind == "c" else f"of type {dtype.str}"
        need = ("strings or numbers" if key == "node_labels" else "a string" if key.endswith("__format")
                else "integers" if _kinds_for(key) == "iu" else "real numbers")
        raise InputError(f"{where}: array '{key}' is {what}; it must hold {need}")
    if dtype.kind in "US" and dtype.itemsize // (4 if dtype.kind == "U" else 1) > MAX_LABEL_CHARS:
        raise InputError(f"{where}: array '{key}' holds strings of up to {dtype.itemsize // (4 if dtype.kind == 'U' else 1):,} "
                         f"characters ({dtype.str}); labels may have at most {MAX_LABEL_CHARS}")
    return tuple(int(s) for s in shape), dtype, bool(fortran), offset


def _declared_bytes(shape: tuple, dtype: np.dtype) -> int:
    return (int(np.prod(shape, dtype=object)) if shape else 1) * dtype.itemsize


def _check_sizes(headers: dict, where: str) -> None:
    for key, (shape, dtype, _, _) in headers.items():
        entries = int(np.prod(shape, dtype=object)) if shape else 1
        sparse_part = "__" in key
        limit = MAX_SPARSE_ENTRIES if sparse_part else MAX_DENSE_ENTRIES
        if entries > limit:
            raise InputError(f"{where}: array '{key}' has shape {shape} ({entries:,} entries), more than the "
                             f"{limit:,} a plant file may hold; store A and B sparse, or use a smaller plant")
        if key in ("A", "B", "state_node") and shape and shape[0] > MAX_FILE_STATES:
            raise InputError(f"{where}: array '{key}' has {shape[0]:,} rows, more than the {MAX_FILE_STATES:,} "
                             f"states a plant may have")
        if key in ("C", "sensor_node") and shape and shape[0] > MAX_FILE_STATES:
            raise InputError(f"{where}: array '{key}' has {shape[0]:,} rows, more than the {MAX_FILE_STATES:,} "
                             f"sensors a plant may have")
    _check_total(((key, _declared_bytes(shape, dtype), f"shape {shape}, {dtype.str}")
                  for key, (shape, dtype, _, _) in headers.items()), where)


def _check_total(declared, where: str) -> None:
    """Refuse when the arrays about to be read declare more bytes than plant_bytes_limit()."""
    limit = plant_bytes_limit()
    total, biggest = 0, ("", 0, "")
    for key, nbytes, what in declared:
        total += nbytes
        biggest = max(biggest, (key, nbytes, what), key=lambda item: item[1])
    if total > limit:
        key, nbytes, what = biggest
        raise InputError(f"{where}: its arrays declare {total:,} bytes ({total / 2**30:.1f} GiB; the largest, "
                         f"'{key}', {what}: {nbytes:,} bytes), more than the {limit:,} a plant file may hold here "
                         f"(refused before reading); store A and B sparse, or use a smaller plant")


def _npy_data(archive: zipfile.ZipFile, info: zipfile.ZipInfo, header, where: str, key: str) -> np.ndarray:
    """A member's array, read into one buffer of exactly the declared size: a member that holds fewer
    or more bytes than its header declares is refused (its header lies, or the file is damaged)."""
    shape, dtype, fortran, offset = header
    nbytes = _declared_bytes(shape, dtype)
    held = info.file_size - offset
    if held != nbytes:
        raise InputError(f"{where}: array '{key}' declares shape {shape} of {dtype.str} ({nbytes:,} bytes), but its "
                         f"member holds {max(held, 0):,} bytes of data: the header does not match the data (a "
                         f"damaged file, or not written by numpy.savez)")
    buffer, got = bytearray(nbytes), 0
    try:
        with archive.open(info) as fh:
            fh.read(offset)
            while got < nbytes:   # in chunks, as numpy reads: one inflate of 2 GB would regrow its output
                chunk = fh.read(min(_CHUNK, nbytes - got))
                if not chunk:
                    break
                buffer[got:got + len(chunk)] = chunk
                got += len(chunk)
            fh.read(1)   # reach the end of the member: zipfile checks its CRC there
    except _MEMBER_ERRORS as exc:
        raise InputError(f"{where}: array '{key}' is damaged ({type(exc).__name__}: {excerpt(exc, 60)}); write "
                         f"the file again with numpy.savez") from None
    if got != nbytes:
        raise InputError(f"{where}: array '{key}' ends after {got:,} of its {nbytes:,} bytes; the file is damaged")
    arr = np.frombuffer(buffer, dtype=dtype)
    if fortran:
        return arr.reshape(shape[::-1]).transpose()
    return arr.reshape(shape)


def _sparse_from_parts(parts: dict, matrix: str, where: str) -> sp.csr_array:
    fmt = parts.get("format")
    fmt = None if fmt is None else str(np.asarray(fmt).item())
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    shape = parts.get("shape")
    if fmt is None or shape is None or "data" not in parts:
        missing = [p for p in ("format", "shape", "data") if p not in parts]
        raise InputError(f"{where}: sparse {matrix} lacks {', '.join(f'{matrix}__{p}' for p in missing)}")
    shape = np.asarray(shape).ravel()
    if shape.size != 2 or shape.dtype.kind not in "iu" or np.any(shape < 0) or np.any(shape > MAX_FILE_STATES):
        raise InputError(f"{where}: {matrix}__shape = {excerpt(shape.tolist()[:4])} is not a valid (rows, cols) pair")
    shape = tuple(int(s) for s in shape)
    try:
        if fmt in ("csr", "csc"):
            need = ("indices", "indptr")
            if any(p not in parts for p in need):
                raise ValueError(f"a {fmt} matrix needs {matrix}__indices and {matrix}__indptr")
            cls = sp.csr_array if fmt == "csr" else sp.csc_array
            mat = cls((parts["data"], parts["indices"], parts["indptr"]), shape=shape)
            mat.check_format(full_check=True)
        elif fmt == "coo":
            if "row" not in parts or "col" not in parts:
                raise ValueError(f"a coo matrix needs {matrix}__row and {matrix}__col")
            row, col = np.asarray(parts["row"]), np.asarray(parts["col"])
            if row.size and (row.min() < 0 or row.max() >= shape[0] or col.min() < 0 or col.max() >= shape[1]):
                raise ValueError("row/col indices beyond the shape")
            mat = sp.coo_array((parts["data"], (row, col)), shape=shape)
        else:
            raise ValueError(f"format {excerpt(fmt)} is not supported (use csr, csc or coo)")
    except (ValueError, TypeError, IndexError) as exc:
        raise InputError(f"{where}: sparse {matrix} is malformed: {exc}") from None
    return sp.csr_array(mat)


# MATLAB classes -> bytes per entry as loadmat returns them (char: one UCS-4 code point per entry)
_MAT_ITEMSIZE = {"double": 8, "single": 4, "logical": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
                 "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "char": 4}
_MI_COMPRESSED = 15


def _read_mat(path: Path, where: str) -> dict:
    """The known variables of a .mat file, read only after whosmat's shapes and classes (and, for
    compressed variables, the size they inflate to, counted without keeping it) are within
    plant_bytes_limit(). Unknown variables stay unread."""
    import scipy.io

    try:
        listing = scipy.io.whosmat(str(path))
    except NotImplementedError:
        raise InputError(f"{where} is a MATLAB v7.3 (HDF5) file, which scipy cannot read; save it with "
                         f"save(..., '-v7')") from None
    except Exception as exc:  # noqa: BLE001 - scipy raises assorted errors on foreign files
        raise InputError(f"{where} is not a readable .mat file ({type(exc).__name__}: {excerpt(exc, 60)})") from None
    names = [key for key, _, _ in listing]
    for key in ("A", "B"):
        if key not in names:
            raise InputError(f"{where}: no array named '{key}' (found: {_names(names)}); a plant file holds "
                             f"A (n x n) and B (n x m)")
    declared = []
    for key, shape, cls in listing:
        if key not in _KNOWN:
            continue
        if cls not in ("double", "single", "sparse", "logical") and not cls.startswith(("int", "uint")) \
                and not (key == "node_labels" and cls in ("char", "cell")):
            raise InputError(f"{where}: '{key}' is a MATLAB {excerpt(cls)}; it must be a numeric matrix")
        entries = int(np.prod(shape, dtype=object))
        if cls != "sparse" and entries > MAX_DENSE_ENTRIES:
            raise InputError(f"{where}: '{key}' has shape {shape} ({entries:,} entries), more than the "
                             f"{MAX_DENSE_ENTRIES:,} a plant file may hold; store it sparse")
        if key in ("A", "B", "C") and shape and shape[0] > MAX_FILE_STATES:
            raise InputError(f"{where}: '{key}' has {shape[0]:,} rows, more than the {MAX_FILE_STATES:,} "
                             f"{'sensors' if key == 'C' else 'states'} a plant may have")
        if key == "node_labels" and cls == "cell" and entries > MAX_FILE_STATES:
            raise InputError(f"{where}: 'node_labels' has {entries:,} cells, more than the {MAX_FILE_STATES:,} "
                             f"nodes a plant may have")
        if cls in _MAT_ITEMSIZE:
            declared.append((key, entries * _MAT_ITEMSIZE[cls], f"shape {shape}, {cls}"))
    _check_total(declared, where)
    _check_inflated(path, listing, where)
    try:
        data = scipy.io.loadmat(str(path), variable_names=[k for k in names if k in _KNOWN])
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{where} could not be read ({type(exc).__name__}: {excerpt(exc, 60)})") from None
    out = {k: v for k, v in data.items() if not k.startswith("__")}
    if "node_labels" in out:
        out["node_labels"] = _mat_labels(out["node_labels"], where)
    return out


def _mat_labels(labels: np.ndarray, where: str) -> np.ndarray:
    """node_labels as loadmat returns them (a char matrix, or a cell array of strings or numbers)."""
    if labels.dtype.kind == "O":  # a cell array: each cell one label
        out = []
        for i, cell in enumerate(labels.ravel()):
            value = np.asarray(cell).ravel()
            if value.size == 0:
                raise InputError(f"{where}: node_labels{{{i + 1}}} (cell {i}, 0-based) is empty; give every node "
                                 f"a label (a string or a number)")
            if value.dtype.kind == "U":
                text = "".join(value.tolist()) if value.size > 1 and value.dtype.itemsize == 4 else str(value[0])
                out.append(text)
            elif value.dtype.kind in "biuf" and value.size == 1:
                out.append(str(value[0].item()))
            else:
                raise InputError(f"{where}: node_labels{{{i + 1}}} (cell {i}, 0-based) holds {value.size} "
                                 f"{value.dtype.kind!s}-values; each cell must hold one string or number")
        return np.array(out)
    if labels.dtype.kind == "U" and labels.ndim == 1 and labels.size > 0:
        return np.char.strip(labels)
    return labels


def _check_inflated(path: Path, listing, where: str) -> None:
    """For a v5 .mat file, the bytes each known compressed variable inflates to, counted in a
    streaming pass that keeps nothing (whosmat's shapes do not bound a sparse matrix or a cell's
    contents): their sum must be within plant_bytes_limit(). Variables are in file order, as whosmat
    lists them; a file whose layout this walk does not follow is left to loadmat."""
    limit = plant_bytes_limit()
    try:
        fh = open(path, "rb")
    except OSError:
        return
    with fh:
        head = fh.read(128)
        if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
            return   # a v4 file: nothing is compressed, the file's own size bounds what it holds
        order = "<" if head[126:128] == b"IM" else ">"
        total = 0
        for key, _, _ in listing:
            tag = fh.read(8)
            if len(tag) < 8:
                return
            mdtype, nbytes = struct.unpack(order + "II", tag)
            start = fh.tell()
            if key in _KNOWN:
                total += _inflated_size(fh, nbytes, limit - total + 1) if mdtype == _MI_COMPRESSED else nbytes
                if total > limit:
                    raise InputError(f"{where}: its variables hold more than {limit:,} bytes once inflated ('{key}' "
                                     f"passes the limit), more than a plant file may hold here (refused before "
                                     f"reading); store A and B sparse, or use a smaller plant")
            fh.seek(start + nbytes + (-nbytes % 8 if mdtype != _MI_COMPRESSED else 0))


def _inflated_size(fh, nbytes: int, budget: int) -> int:
    """How many bytes the zlib stream of `nbytes` at the file position inflates to, counting at most
    `budget` (the output is thrown away chunk by chunk: memory stays at a few MiB)."""
    inflate = zlib.decompressobj()
    size, left, chunk = 0, nbytes, 1 << 20
    try:
        while left > 0 and size < budget:
            data = fh.read(min(chunk, left))
            if not data:
                break
            left -= len(data)
            while data and size < budget:
                out = inflate.decompress(data, chunk)
                size += len(out)
                data = inflate.unconsumed_tail
            if inflate.eof:
                break
    except zlib.error:
        return size   # damaged: loadmat says so
    return size


def save_plant_npz(path, A, B, state_node=None, actuator_node=None, edges=None, node_labels=None,
                   dt=None, C=None, sensor_node=None) -> None:
    """Write a plant as a `.npz` file in the layout `load_plant_file` reads.

    Sparse A, B and C are kept sparse (the arrays ``scipy.sparse.save_npz`` writes, each prefixed
    with the matrix name and a double underscore); dense ones are written as float arrays. Only
    the arrays given are written; nothing is checked here: reading the file checks it.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write (numpy adds ".npz" when the name lacks it).
    A : array_like or scipy.sparse array, shape (n, n)
        The discrete-time state matrix.
    B : array_like or scipy.sparse array, shape (n, m)
        The input matrix.
    state_node, actuator_node : array_like of int, optional
        The node of each state and of each actuator (0-based).
    edges : array_like of int, shape (k, 2), optional
        The topology's node pairs.
    node_labels : sequence, optional
        A label per node, kept for display.
    dt : float, optional
        The sampling time (0: A is continuous-time).
    C : array_like or scipy.sparse array, shape (p, n), optional
        The measurement matrix, for output feedback.
    sensor_node : array_like of int, optional
        The node of each sensor (with C).

    Returns
    -------
    None
        The file is written; nothing is returned.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> import mesocircuit as mc
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder) / "pair.npz"
    ...     mc.save_plant_npz(path, np.array([[0.9, 0.2], [0.2, 0.9]]), np.array([[1.0], [0.0]]))
    ...     sorted(np.load(path).files)
    ['A', 'B']
    """
    arrays = {}
    for key, mat in (("A", A), ("B", B), ("C", C)):
        if mat is None:
            continue
        if sp.issparse(mat):
            mat = sp.csr_array(mat)
            arrays.update({f"{key}__format": np.array("csr"), f"{key}__shape": np.array(mat.shape),
                           f"{key}__data": mat.data, f"{key}__indices": mat.indices, f"{key}__indptr": mat.indptr})
        else:
            arrays[key] = np.asarray(mat, dtype=float)
    for key, value in (("state_node", state_node), ("actuator_node", actuator_node), ("edges", edges),
                       ("node_labels", node_labels), ("dt", dt), ("sensor_node", sensor_node)):
        if value is not None:
            arrays[key] = np.asarray(value)
    np.savez(path, **arrays)


# graph files live in graph_files.py; re-exported here, where users of plant files look first
from mesocircuit.io.graph_files import load_edge_graph, plant_from_edge_file  # noqa: E402
