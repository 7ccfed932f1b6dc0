"""Plants a user brings: matrices (A, B, the state/actuator -> node maps, optionally the topology)
from Python, from `.npz` or `.mat` files (topologies from graph files: graph_files.py). Files are data, never code (DESIGN.md section 2): `.npz` is read with
`allow_pickle=False`, every array's size is checked from its header before it is read, and each
malformed file gets one InputError naming the array and what is wrong.

File layout (`.npz` and `.mat` use the same names, all indices 0-based):
  A               n x n, discrete time: x(t+1) = A x(t) + B u(t) + w(t)
  B               n x m
  state_node      length n, optional (default: state i lives at node i)
  actuator_node   length m, optional (default: the node of the state(s) B's column drives)
  edges           k x 2 node pairs, optional (default: nodes u != v joined when A couples them)
  node_labels     length N strings or numbers, optional (kept for display)
  dt              scalar, optional: the sampling time A was discretized with (> 0); dt = 0 marks a
                  continuous-time A, which is refused (discretize it first)
In `.npz`, a scipy sparse A or B is stored as the arrays `scipy.sparse.save_npz` writes, each
prefixed with the matrix name and a double underscore: A__format, A__shape, A__data, A__indices,
A__indptr (CSR/CSC) or A__row, A__col (COO). `save_plant_npz` writes this layout. In `.mat`, MATLAB
sparse matrices are read as they are.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.arrays import unique
from mesocircuit.errors import InputError
from mesocircuit.synthesis.plant import Plant

__all__ = ["plant_from_matrices", "load_plant_file", "save_plant_npz", "load_edge_graph", "plant_from_edge_file",
           "default_topology", "MAX_FILE_STATES", "MAX_DENSE_ENTRIES"]

# refused before anything is read: more states than the spec's node limit, or a dense array beyond
# 2^28 entries (2 GiB of float64); a sparse matrix may hold at most this many stored entries
MAX_FILE_STATES = 10**6
MAX_DENSE_ENTRIES = 2**28
MAX_SPARSE_ENTRIES = 2 * 10**8
_KNOWN = ("A", "B", "state_node", "actuator_node", "edges", "node_labels", "dt")
_SPARSE_PARTS = ("format", "shape", "data", "indices", "indptr", "row", "col")


# ---------------------------------------------------------------- matrices -> Plant

def default_topology(A: sp.csr_array, state_node: np.ndarray, n_nodes: int) -> nx.Graph:
    """Nodes u != v are joined when A couples a state of u with a state of v (DESIGN.md section 2)."""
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
                         f"{'state' if name == 'state_node' else 'actuator'})")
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

def load_plant_file(path, name: str | None = None) -> Plant:
    """Read a plant from `.npz` or `.mat` (layout in the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"plant file {path} does not exist (or is not a file)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = _read_npz(path)
    elif suffix == ".mat":
        arrays = _read_mat(path)
    else:
        raise InputError(f"plant file {path} has suffix '{path.suffix}'; give a .npz (NumPy) or .mat (MATLAB) "
                         f"file holding A and B")
    where = str(path)
    for key in ("A", "B"):
        if key not in arrays:
            raise InputError(f"{where}: no array named '{key}' (found: {', '.join(sorted(arrays)) or 'none'}); "
                             f"a plant file holds A (n x n) and B (n x m)")
    if "dt" in arrays:
        dt = np.asarray(arrays["dt"], dtype=float).ravel()
        if dt.size != 1 or not np.isfinite(dt[0]) or dt[0] < 0:
            raise InputError(f"{where}: dt must be one number >= 0 (the sampling time), got {dt.tolist()[:4]}")
        if dt[0] == 0:
            raise InputError(f"{where}: dt = 0 marks A as continuous-time; mesocircuit needs the discrete-time "
                             f"plant x(t+1) = A x(t) + B u(t): discretize it (control.c2d or "
                             f"scipy.signal.cont2discrete with your sampling time) and store dt > 0")
    else:
        _refuse_continuous_looking(arrays["A"], where)
    return plant_from_matrices(arrays["A"], arrays["B"], arrays.get("state_node"), arrays.get("actuator_node"),
                               arrays.get("edges"), arrays.get("node_labels"),
                               name=name or path.stem, where=where)


def _refuse_continuous_looking(A, where: str) -> None:
    """A whose diagonal is nowhere positive and somewhere negative reads like a continuous-time
    generator (damping on the diagonal); a sampled plant has diagonal entries near +1. The program
    does not guess which it is: it asks."""
    if not sp.issparse(A) and (np.ndim(A) != 2 or np.asarray(A).dtype.kind not in "biuf"):
        return  # not a real matrix: plant_from_matrices says what is wrong with it
    diag = np.asarray(A.diagonal() if sp.issparse(A) else np.diagonal(A), dtype=float)
    if diag.size and np.all(diag <= 0) and np.any(diag < 0):
        raise InputError(f"{where}: A looks continuous-time (no positive diagonal entry, {int((diag < 0).sum())} "
                         f"negative ones), and mesocircuit does not guess: discretize it (control.c2d or "
                         f"scipy.signal.cont2discrete with your sampling time dt); if A already is discrete-time, "
                         f"store dt = <sampling time> beside it")


def _read_npz(path: Path) -> dict:
    where = str(path)
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{where} is not a readable .npz archive ({exc}); write it with numpy.savez") from None
    with archive:
        members = {info.filename[:-4]: info for info in archive.infolist() if info.filename.endswith(".npy")}
        headers = {key: _npy_header(archive, info, where, key) for key, info in members.items()}
    _check_sizes(headers, where)
    out = {}
    try:
        with np.load(path, allow_pickle=False) as data:
            for key in members:
                out[key] = data[key]
    except ValueError as exc:
        raise InputError(f"{where}: an array needs pickle to be read ({exc}); plant files are data, never "
                         f"code: save plain numeric arrays (numpy.savez without object arrays)") from None
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{where} is damaged ({exc}); write it again with numpy.savez") from None
    for matrix in ("A", "B"):
        parts = {p: out.pop(f"{matrix}__{p}") for p in _SPARSE_PARTS if f"{matrix}__{p}" in out}
        if parts:
            if matrix in out:
                raise InputError(f"{where}: holds both a dense {matrix} and sparse parts {matrix}__*; keep one")
            out[matrix] = _sparse_from_parts(parts, matrix, where)
    if "A" not in out and {"format", "shape", "data"} <= set(out):
        raise InputError(f"{where} holds a single sparse matrix (scipy.sparse.save_npz); a plant file needs A and B: "
                         f"store them with mesocircuit.save_plant_npz, or as A__data, A__indices, ... (see "
                         f"'Bring your own plant' in the README)")
    return out


def _npy_header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, key: str):
    from numpy.lib import format as npformat

    try:
        with archive.open(info) as fh:
            version = npformat.read_magic(fh)
            reader = {(1, 0): npformat.read_array_header_1_0, (2, 0): npformat.read_array_header_2_0}.get(version)
            if reader is None:
                raise ValueError(f"unsupported .npy version {version}")
            shape, _, dtype = reader(fh)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{where}: array '{key}' is not a readable .npy member ({exc})") from None
    if dtype.hasobject:
        raise InputError(f"{where}: array '{key}' is an object array, which needs pickle to be read; plant files "
                         f"are data, never code: store plain numeric arrays")
    return tuple(int(s) for s in shape), dtype


def _check_sizes(headers: dict, where: str) -> None:
    for key, (shape, _) in headers.items():
        entries = int(np.prod(shape, dtype=object)) if shape else 1
        sparse_part = "__" in key
        limit = MAX_SPARSE_ENTRIES if sparse_part else MAX_DENSE_ENTRIES
        if entries > limit:
            raise InputError(f"{where}: array '{key}' has shape {shape} ({entries:,} entries), more than the "
                             f"{limit:,} a plant file may hold; store A and B sparse, or use a smaller plant")
        if key in ("A", "B", "state_node") and shape and shape[0] > MAX_FILE_STATES:
            raise InputError(f"{where}: array '{key}' has {shape[0]:,} rows, more than the {MAX_FILE_STATES:,} "
                             f"states a plant may have")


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
        raise InputError(f"{where}: {matrix}__shape = {shape.tolist()[:4]} is not a valid (rows, cols) pair")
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
            raise ValueError(f"format '{fmt}' is not supported (use csr, csc or coo)")
    except (ValueError, TypeError, IndexError) as exc:
        raise InputError(f"{where}: sparse {matrix} is malformed: {exc}") from None
    return sp.csr_array(mat)


def _read_mat(path: Path) -> dict:
    import scipy.io

    where = str(path)
    try:
        listing = scipy.io.whosmat(str(path))
    except NotImplementedError:
        raise InputError(f"{where} is a MATLAB v7.3 (HDF5) file, which scipy cannot read; save it with "
                         f"save(..., '-v7')") from None
    except Exception as exc:  # noqa: BLE001 - scipy raises assorted errors on foreign files
        raise InputError(f"{where} is not a readable .mat file ({type(exc).__name__}: {exc})") from None
    for key, shape, cls in listing:
        if key not in _KNOWN:
            continue
        if cls not in ("double", "single", "sparse", "logical") and not cls.startswith(("int", "uint")) \
                and not (key == "node_labels" and cls in ("char", "cell")):
            raise InputError(f"{where}: '{key}' is a MATLAB {cls}; it must be a numeric matrix")
        entries = int(np.prod(shape, dtype=object))
        if cls != "sparse" and entries > MAX_DENSE_ENTRIES:
            raise InputError(f"{where}: '{key}' has shape {shape} ({entries:,} entries), more than the "
                             f"{MAX_DENSE_ENTRIES:,} a plant file may hold; store it sparse")
        if key in ("A", "B") and shape and shape[0] > MAX_FILE_STATES:
            raise InputError(f"{where}: '{key}' has {shape[0]:,} rows, more than the {MAX_FILE_STATES:,} states a "
                             f"plant may have")
    try:
        data = scipy.io.loadmat(str(path), variable_names=[k for k, _, _ in listing if k in _KNOWN])
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{where} could not be read ({type(exc).__name__}: {exc})") from None
    out = {k: v for k, v in data.items() if not k.startswith("__")}
    if "node_labels" in out:
        labels = out["node_labels"]
        if labels.dtype.kind == "O":  # a cell array of strings
            out["node_labels"] = np.array([str(np.asarray(v).ravel()[0]) for v in labels.ravel()])
        elif labels.dtype.kind == "U" and labels.ndim == 1 and labels.size > 0:
            out["node_labels"] = np.char.strip(labels)
    return out


def save_plant_npz(path, A, B, state_node=None, actuator_node=None, edges=None, node_labels=None,
                   dt=None) -> None:
    """Write a plant file in the layout `load_plant_file` reads (sparse A/B kept sparse)."""
    arrays = {}
    for key, mat in (("A", A), ("B", B)):
        if sp.issparse(mat):
            mat = sp.csr_array(mat)
            arrays.update({f"{key}__format": np.array("csr"), f"{key}__shape": np.array(mat.shape),
                           f"{key}__data": mat.data, f"{key}__indices": mat.indices, f"{key}__indptr": mat.indptr})
        else:
            arrays[key] = np.asarray(mat, dtype=float)
    for key, value in (("state_node", state_node), ("actuator_node", actuator_node), ("edges", edges),
                       ("node_labels", node_labels), ("dt", dt)):
        if value is not None:
            arrays[key] = np.asarray(value)
    np.savez(path, **arrays)


# graph files live in graph_files.py; re-exported here, where users of plant files look first
from mesocircuit.synthesis.graph_files import load_edge_graph, plant_from_edge_file  # noqa: E402
