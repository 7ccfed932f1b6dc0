"""Plant files: reading a plant from a `.npz` or `.mat` file and writing one (matrices from Python:
plant_matrices.py; topologies from graph files: graph_files.py). Files are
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

from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.display import display_path, excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.io.plant_mat import read_mat_arrays
from mesocircuit.io.plant_matrices import build_plant, measurement_from_matrices
from mesocircuit.io.plant_npz import read_npz_arrays
from mesocircuit.io.plant_rules import check_input_matrix_shape, refuse_continuous_looking
from mesocircuit.synthesis.plant import Plant

__all__ = ["load_plant_file", "load_output_plant_file", "discretized_plant", "save_plant_npz"]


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


def _load(path, name: str | None, sampling: float | None = None):
    """(Plant, the arrays read, the escaped path) of a plant file; `sampling` discretizes a file with dt = 0."""
    path = Path(path)
    where = display_path(path)
    if not path.is_file():
        raise InputError(f"plant file {where} does not exist (or is not a file)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = read_npz_arrays(path, where)
    elif suffix == ".mat":
        arrays = read_mat_arrays(path, where)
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
    plant = build_plant(arrays["A"], arrays["B"], arrays.get("state_node"), arrays.get("actuator_node"),
                        arrays.get("edges"), arrays.get("node_labels"), name=name or path.stem, where=where)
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
