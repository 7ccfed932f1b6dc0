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
