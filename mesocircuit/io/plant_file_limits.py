"""What a plant file may hold (the layout: plant_files.py): the entries read, the size limits they
are checked against before anything is inflated, and the byte-budget check the .npz and .mat readers
share (plant_npz.py, plant_mat.py)."""

from __future__ import annotations

from mesocircuit.core.display import excerpt
from mesocircuit.core.errors import InputError

__all__ = ["KNOWN_ENTRIES", "MAX_FILE_STATES", "MAX_DENSE_ENTRIES", "MAX_SPARSE_ENTRIES", "MAX_PLANT_BYTES",
           "MAX_LABEL_CHARS", "plant_bytes_limit", "check_total_bytes", "found_names"]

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
# the entries of a plant file that are read (anything else stays unread)
KNOWN_ENTRIES = ("A", "B", "state_node", "actuator_node", "edges", "node_labels", "dt", "C", "sensor_node")


def plant_bytes_limit() -> int:
    """The most bytes the arrays a plant file's known entries hold may add up to: MAX_PLANT_BYTES, and
    no more than a quarter of the memory available now (reading, converting to float and to CSR
    holds a few copies)."""
    from mesocircuit.core.memory import available_memory

    return min(MAX_PLANT_BYTES, available_memory() // 4)


def check_total_bytes(declared, where: str) -> None:
    """Refuse when the arrays about to be read declare more bytes than plant_bytes_limit(): `declared`
    yields (entry, bytes, what it declares) per array, `where` names the file."""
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


def found_names(names) -> str:
    """Member names found in a file, for a message: at most five, each a short escaped excerpt."""
    names = sorted(names)
    shown = ", ".join(excerpt(n, 24) for n in names[:5])
    return (shown + (f" and {len(names) - 5} more" if len(names) > 5 else "")) or "none"
