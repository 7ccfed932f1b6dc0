"""Worker processes of the package's parallel loops (sweep points; usable by any loop over picklable
tasks): the workers die with their parent (each polls its parent pid, so a kill -9 of the parent
leaves no worker running), BLAS threads are split among the workers, and the pool is shut down when
the loop ends, with its running workers killed when the loop fails or is interrupted."""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, wait
from collections.abc import Callable, Sequence

__all__ = ["parallel_map", "WATCH_INTERVAL"]

# seconds between a worker's checks that its parent is still there
WATCH_INTERVAL = 0.2
# the thread-count variables of the BLAS/OpenMP libraries, set in each worker unless the user set them
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def _watch_parent(parent_pid: int, interval: float = WATCH_INTERVAL) -> None:
    """Worker initializer: a daemon thread that ends the worker as soon as its parent is gone (the
    worker is then re-parented, so getppid changes). os._exit: nothing of a dead run is worth saving."""
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="mesocircuit-parent-watch", daemon=True).start()


def _thread_env(workers: int) -> dict:
    share = str(max(1, (os.cpu_count() or 1) // max(1, workers)))
    return {var: share for var in _THREAD_VARS if var not in os.environ}


def parallel_map(func: Callable, tasks: Sequence[tuple], workers: int,
                 on_result: Callable[[object], None] | None = None) -> list:
    """[func(*task) for task in tasks], computed by `workers` processes (at most one per task), in
    order; `on_result(result)` is called as each result arrives in order (e.g. a progress bar). An
    exception of a task, or of the caller (Ctrl-C), kills the running workers before it propagates."""
    from joblib.externals.loky import ProcessPoolExecutor

    workers = max(1, min(int(workers), len(tasks)))
    executor = ProcessPoolExecutor(max_workers=workers, initializer=_watch_parent, initargs=(os.getpid(),),
                                   env=_thread_env(workers))
    finished = False
    try:
        # at most workers + 1 tasks in flight (loky's call queue holds that many): a task that has
        # not been handed to the call queue when a failure kills the pool would leave loky's manager
        # thread looking up a work item the shutdown already dropped (a KeyError printed from it)
        window = workers + 1
        futures: dict[int, object] = {}
        results: list = [None] * len(tasks)
        queued = done = 0
        while done < len(tasks):
            while queued < len(tasks) and len(futures) < window:
                futures[queued] = executor.submit(func, *tasks[queued])
                queued += 1
            wait(list(futures.values()), return_when=FIRST_COMPLETED)
            for index in sorted(i for i, f in futures.items() if f.done()):
                results[index] = futures.pop(index).result()
            while done < queued and done not in futures:  # report in order, as each prefix completes
                if on_result is not None:
                    on_result(results[done])
                done += 1
        finished = True
        return results
    finally:
        executor.shutdown(wait=True, kill_workers=not finished)
