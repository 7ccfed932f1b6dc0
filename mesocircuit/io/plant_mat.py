"""Reading the variables of a `.mat` plant file without trusting it: only the known variables are
read, and only after whosmat's shapes and classes and a streaming count of what the compressed ones
inflate to are within the byte budget (plant_file_limits.py)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from mesocircuit.core.display import excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.io.plant_file_limits import (KNOWN_ENTRIES, MAX_DENSE_ENTRIES, MAX_FILE_STATES, check_total_bytes,
                                              found_names, plant_bytes_limit)

__all__ = ["read_mat_arrays"]


# MATLAB classes -> bytes per entry as loadmat returns them (char: one UCS-4 code point per entry)
_MAT_ITEMSIZE = {"double": 8, "single": 4, "logical": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
                 "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "char": 4}
_MI_COMPRESSED = 15


def read_mat_arrays(path: Path, where: str) -> dict:
    """{entry: array} of the known variables of a .mat file, read only after whosmat's shapes and classes (and, for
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
            raise InputError(f"{where}: no array named '{key}' (found: {found_names(names)}); a plant file holds "
                             f"A (n x n) and B (n x m)")
    declared = []
    for key, shape, cls in listing:
        if key not in KNOWN_ENTRIES:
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
    check_total_bytes(declared, where)
    _check_inflated(path, listing, where)
    try:
        data = scipy.io.loadmat(str(path), variable_names=[k for k in names if k in KNOWN_ENTRIES])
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
            if key in KNOWN_ENTRIES:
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
