"""One BLAS thread for a block of numerical work, so that results have the same bits whichever
process or thread pool runs it.

threadpoolctl's `threadpool_limits(1)` rescans the process's loaded libraries on every call (about
1 ms; the property tests made ~8000 such calls, 13 s of a 60 s test). One controller per process,
made at first use (numpy and scipy are loaded by then), serves every later call.
"""

from __future__ import annotations

import os

__all__ = ["one_blas_thread"]

_CONTROLLER: dict[int, object] = {}


def one_blas_thread():
    """Context manager limiting BLAS/OpenMP pools to one thread (a cached ThreadpoolController)."""
    from threadpoolctl import ThreadpoolController

    pid = os.getpid()  # a forked worker rescans once for itself
    controller = _CONTROLLER.get(pid)
    if controller is None:
        controller = _CONTROLLER[pid] = ThreadpoolController()
    return controller.limit(limits=1)
