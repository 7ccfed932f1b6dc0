"""One BLAS thread for a block of numerical work, so that results have the same bits whichever
process or thread pool runs it.

threadpoolctl's `threadpool_limits(1)` rescans the process's loaded libraries on every call (about
1 ms; the property tests made ~8000 such calls, 13 s of a 60 s test). One controller per process,
made at first use, serves every later call. A controller limits only the libraries loaded when it is
made, and scipy.linalg (scipy's own BLAS and LAPACK) is imported where it is used, often inside the
block: it is loaded here first, so that its pool is limited too.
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
        import scipy.linalg  # noqa: F401 - its BLAS/LAPACK must be loaded to be limited

        controller = _CONTROLLER[pid] = ThreadpoolController()
    return controller.limit(limits=1)
