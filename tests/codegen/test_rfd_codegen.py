"""`mesocircuit codegen --rfd`: the generated C of the final, re-solved design (kept actuators only) builds and
its closed loop is the designed one."""

import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

FLAGS = ["--plant", "ring", "--actuated", "all", "--jitter", "0.2", "--seed", "1", "--horizon", "10", "--rfd", "100"]


@pytest.fixture(scope="module")
def final():
    return synthesize(ring(8, actuated="all", jitter=0.2, seed=1), SynthesisProblem(horizon=10, rfd=100.0))


def test_codegen_builds_the_final_design_and_its_loop_is_the_designed_one(cc, tmp_path, final):
    from mesocircuit.ccode.build import make, run_impulse

    out = tmp_path / "c"
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "codegen", *FLAGS, "--quiet", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    make(out)
    assert final.plant.n_inputs < 8   # the final design drives the kept actuators only
    R = [r.toarray() for r in final.R]
    for j in (0, 5):
        x = run_impulse(out, j, final.horizon, 8)
        want = np.array([R[k][:, j] for k in range(final.horizon + 1)])
        assert np.abs(x - want).max() <= 1e-9 * np.abs(want).max()


