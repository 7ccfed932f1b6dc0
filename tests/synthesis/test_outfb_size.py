"""Issue 29 section 2: output-feedback synthesis has a size guard checked before anything of the problem's size
is built. Its count of unknowns is the supports' own count; without locality the coupling spans the network
and the exact sparse factorization's work grows like unknowns x (unknowns per column)^2, so --locality none
at 2000 nodes (run past 150 s before) is refused at once with the estimate and what to change (exit 2)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mesocircuit.core.errors import SizeError
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, supports


@pytest.mark.parametrize("n, d, c, a", [(8, 2, 1, 0), (20, None, None, 0), (16, None, 1, 0), (12, 1, 0.5, 2),
                                        (10, 50, 3, 0)])
@pytest.mark.parametrize("sensed", ["all", "even"])
def test_the_estimate_counts_the_supports_exactly(n, d, c, a, sensed):
    from mesocircuit.synthesis.outfb.size import estimate_output_feedback

    plant = ring(n)
    problem = SynthesisProblem(horizon=20, locality=d, comm_speed=c, act_delay=a)
    meas = measurement(plant, sensed)
    assert estimate_output_feedback(plant, problem, meas).unknowns == supports(plant, problem, meas).count()


def test_a_problem_beyond_the_memory_limit_is_refused_before_building():
    from mesocircuit.synthesis.outfb.size import check_output_feedback_size

    plant = ring(200)
    problem = SynthesisProblem(horizon=20, locality=2, comm_speed=1)
    with pytest.raises(SizeError, match="memory available.*lower the locality"):
        check_output_feedback_size(plant, problem, measurement(plant, "all"), limit=2**20)


def test_no_locality_at_2000_nodes_is_refused_at_once_with_the_estimate():
    proc = subprocess.run([sys.executable, "-m", "mesocircuit", "compile", "--plant", "ring", "--nodes", "2000",
                           "--feedback", "output", "--locality", "none", "--quiet"], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ, MPLBACKEND="Agg"))
    err = proc.stderr.strip()
    assert proc.returncode == 2 and len(err.splitlines()) == 1, (proc.returncode, err[-500:])
    for word in ("unknowns", "exact sparse factorization", "cap of 1e+11", "--locality 2", "fewer nodes"):
        assert word in err, (word, err)
