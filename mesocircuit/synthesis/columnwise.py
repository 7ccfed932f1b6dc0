"""Scheduling the column-wise solve: the columns cut into chunks (or the batches of batched.py), solved
serially, by joblib workers or on a Dask cluster, with progress; each chunk's (kind, k, row, col, value)
triplets joined in order."""

from __future__ import annotations

import math

import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.batched import solve_columns
from mesocircuit.synthesis.columns import ColumnContext, ColumnInfeasible, ColumnNumericalFailure
from mesocircuit.synthesis.problem import RunSettings

__all__ = ["column_chunks", "column_progress", "solve_chunks", "concat_triplets", "PROBE_COLUMNS"]


def _solve_chunk(ctx: ColumnContext, columns: np.ndarray):
    """Solve a batch of columns; return (kind, k, row, col, value) triplets. Runs in workers."""
    return solve_columns(ctx, columns)


def _solve_task(ctx: ColumnContext, chunks: list[np.ndarray]) -> list:
    """Several chunks in one worker call: their triplets, in order."""
    return [_solve_chunk(ctx, c) for c in chunks]


def _tasks(chunks: list[np.ndarray], count: int) -> list[list[np.ndarray]]:
    """`chunks` cut into at most `count` consecutive runs of about equal numbers of columns."""
    sizes = np.cumsum([c.size for c in chunks])
    cut = np.searchsorted(sizes, sizes[-1] * np.arange(1, count) / count, side="right")
    edges = unique(np.r_[0, cut, len(chunks)])
    return [chunks[a:b] for a, b in zip(edges[:-1], edges[1:]) if b > a]


def column_chunks(columns: np.ndarray, workers: int) -> list[np.ndarray]:
    """`columns` cut into runs of at least 16, about eight per worker."""
    size = max(16, math.ceil(columns.size / max(1, workers * 8)))
    return [columns[i:i + size] for i in range(0, columns.size, size)]


# the first serial chunk is cut to this many columns, so that the progress estimate comes early
PROBE_COLUMNS = 16


def _with_probe(chunks: list[np.ndarray]) -> list[np.ndarray]:
    """`chunks` with the first one split after PROBE_COLUMNS columns (the same columns, in the same order)."""
    if not chunks or chunks[0].size <= 2 * PROBE_COLUMNS:
        return chunks
    return [chunks[0][:PROBE_COLUMNS], chunks[0][PROBE_COLUMNS:], *chunks[1:]]


def column_progress(settings: RunSettings, total: int, label: str):
    """Columns solved, with the time left (a bar on a terminal, a line every few seconds elsewhere;
    mesocircuit/core/progress.py); nothing when quiet."""
    from mesocircuit.core.progress import Progress

    return Progress(total, label, "columns", quiet=settings.quiet)



def solve_chunks(ctx: ColumnContext, chunks: list[np.ndarray], settings: RunSettings, workers: int, bar):
    """Every chunk's triplets, in order, and how they were solved ("dask", "joblib[workers]" or "serial"):
    on the Dask scheduler of `settings`, by `workers` joblib workers, or here (the first chunk cut after
    PROBE_COLUMNS columns, for an early progress estimate); `bar` advances per chunk solved. A column's
    ColumnInfeasible or ColumnNumericalFailure propagates."""
    results = []
    if settings.scheduler is not None:
        mode = "dask"
        results = _run_dask(settings.scheduler, ctx, chunks, bar)
    elif workers > 1 and len(chunks) > 1:
        from mesocircuit.core.workers import parallel_map

        mode = f"joblib[{workers}]"
        # a few tasks per worker, each a run of batches: the context (plant, weights, ball
        # layout) is pickled once per task, not once per batch of ~2000 columns. The loky
        # workers die with this process (a killed compile leaves none running).
        tasks = _tasks(chunks, 4 * workers)
        for task, res in zip(tasks, parallel_map(_solve_task, [(ctx, task) for task in tasks],
                                                 min(workers, len(tasks)))):
            results.extend(res)
            bar.advance(sum(c.size for c in task))
    else:
        mode = "serial"
        for chunk in (_with_probe(chunks) if ctx.layout is None else chunks):
            results.append(_solve_chunk(ctx, chunk))
            bar.advance(chunk.size)
    return results, mode


def _run_dask(address: str, ctx, chunks, bar):
    """Each chunk solved on the Dask cluster at `address` (the context scattered once): their triplets, in
    order; InputError when the scheduler cannot be reached."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise InputError(f"a Dask scheduler was given but dask.distributed is unavailable: {exc}") from None
    try:
        client = Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({exc}); start one with "
                         f"'dask scheduler' or drop --scheduler to run locally") from None
    try:
        shared = client.scatter(ctx, broadcast=True)
        futures = client.map(_solve_chunk, [shared] * len(chunks), chunks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(chunks)
        for fut in as_completed(futures, loop=client.loop):  # this client is not the default one
            try:
                results[index[fut.key]] = fut.result()
            except (ColumnInfeasible, ColumnNumericalFailure):
                raise
            bar.advance(chunks[index[fut.key]].size)
        return results
    finally:
        client.close()


def concat_triplets(results):
    """The chunks' (kind, k, row, col, value) triplets joined, in order."""
    parts = list(zip(*results))
    return tuple(np.concatenate(p) for p in parts)

