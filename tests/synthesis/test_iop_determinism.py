"""The IOP's maps have the same bits whatever the BLAS thread count (its dense solves run on one thread), so
the gains the compile tolerance keeps, and every count of its circuit, are the same on every machine (they
differed between 1 and 2 threads before: 1000 against 1008 memory cells on the README's ring)."""

from __future__ import annotations

import os
import subprocess
import sys

CODE = """
import hashlib
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.outfb import measurement
from mesocircuit.synthesis.outfb.iop import synthesize_iop
from mesocircuit.synthesis.problem import SynthesisProblem
plant = ring(8, spectral_radius=0.8, actuated="even")
maps = synthesize_iop(plant, SynthesisProblem(horizon=30), measurement(plant))
h = hashlib.sha256()
for y in maps.Y:
    h.update(y.toarray().tobytes())
print(h.hexdigest())
"""


def _digest(threads: int) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads),
           "MKL_NUM_THREADS": str(threads)}
    return subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True,
                          env=env).stdout.strip()


def test_the_iop_maps_do_not_depend_on_the_blas_thread_count():
    assert _digest(1) == _digest(2)


def test_one_blas_thread_also_holds_scipys_lapack_when_it_loads_inside_the_block():
    # scipy.linalg is imported where it is used, often inside a one-thread block (the first column solve);
    # its BLAS/LAPACK must be on one thread there too, or the column solves' bits depend on the machine
    code = ("import numpy\nfrom threadpoolctl import threadpool_info\n"
            "from mesocircuit.core.threads import one_blas_thread\n"
            "with one_blas_thread():\n    import scipy.linalg\n"
            "    print(sorted({(i['filepath'], i['num_threads']) for i in threadpool_info()}))\n")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    pools = eval(out)  # noqa: S307 - our own probe's printed list
    assert pools and [n for _, n in pools] == [1] * len(pools), pools
