"""Reading the arrays of a `.npz` plant file without trusting it: no member is unpickled, only the
known entries (and A's, B's and C's sparse parts) are read, and each only after its .npy header and
the zip directory agree on its size and the sum is within the byte budget (plant_file_limits.py)."""

from __future__ import annotations

import lzma
import zipfile
import zlib
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.display import excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.io.plant_file_limits import (KNOWN_ENTRIES, MAX_DENSE_ENTRIES, MAX_FILE_STATES, MAX_LABEL_CHARS,
                                              MAX_SPARSE_ENTRIES, check_total_bytes, found_names)

__all__ = ["read_npz_arrays"]

_MATRICES = ("A", "B", "C")   # the members that may be stored sparse
_SPARSE_PARTS = ("format", "shape", "data", "indices", "indptr", "row", "col")


def _require_a_and_b(names, where: str) -> None:
    """Refuse a file without A and B (dense, or as sparse parts) before anything in it is read."""
    if "A" not in names and "A__data" not in names and {"format", "shape", "data"} <= set(names):
        raise InputError(f"{where} holds a single sparse matrix (scipy.sparse.save_npz); a plant file needs A and B: "
                         f"store them with mesocircuit.save_plant_npz, or as A__data, A__indices, ... (see "
                         f"'Plants and files' in the user guide, docs/guide/01-plants.md)")
    for key in ("A", "B"):
        if key not in names and f"{key}__data" not in names:
            raise InputError(f"{where}: no array named '{key}' (found: {found_names(names)}); a plant file holds "
                             f"A (n x n) and B (n x m)")


def _wanted(key: str) -> bool:
    """Is this member read? The known entries and A's / B's sparse parts; anything else stays unread."""
    if key in KNOWN_ENTRIES:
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


def read_npz_arrays(path: Path, where: str) -> dict:
    """{entry: array} of the known members of an .npz, read only after every one of their headers was checked: the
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
    check_total_bytes(((key, _declared_bytes(shape, dtype), f"shape {shape}, {dtype.str}")
                  for key, (shape, dtype, _, _) in headers.items()), where)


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
