"""The C backend on an approximately localized design (the paper's ring at d = 1, infeasible exactly): the
generated controllers, built and run in the closed-loop harness, reproduce what the designed controller does
(its realization's response with every gain, which the maps' R does not equal: they carry Delta) and keep
running at the implemented loop's rate beyond T."""

import numpy as np
import pytest

from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import make, run_impulse
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph.execute import lower, run_steps
from mesocircuit.realizations import realization_for
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.approx_local import designed_response


@pytest.fixture(scope="module")
def approx_build(cc, tmp_path_factory):
    maps = synthesize(ring(), SynthesisProblem(locality=1, comm_speed=1, horizon=20, approx_locality=100.0))
    compiled = compile_maps(maps)
    folder = tmp_path_factory.mktemp("approx") / "ring_d1"
    codegen(compiled, folder, variant="per-node")
    make(folder)
    return maps, compiled, folder


def test_the_harness_runs_the_designed_controller_not_the_maps(approx_build):
    maps, compiled, folder = approx_build
    T, n = maps.horizon, maps.n_states
    R_ref, _ = designed_response(maps, realization_for("sls"))
    scale = max(float(abs(r).max()) for r in R_ref)
    low = lower(compiled.graph)
    steps = 3 * T
    for j in (0, 3):
        x = run_impulse(folder, j, steps, n)                   # x(0) .. x(steps)
        want = np.stack([R_ref[k][:, [j]].toarray().ravel() for k in range(T + 1)])
        assert np.abs(x[:T + 1] - want).max() <= compiled.realization_error + 1e-12 * scale
        if j == 0:   # an actuated node's column, where Delta sits: the maps themselves are not what runs
            maps_R = np.stack([maps.R[k][:, [j]].toarray().ravel() for k in range(T + 1)])
            assert np.abs(x[:T + 1] - maps_R).max() > 1e-2 * scale
        w0 = np.zeros(n)
        w0[j] = 1.0
        executed = np.stack([v[:n].copy() for _, v, _ in run_steps(low, lambda t: w0 if t == 0 else 0.0, steps + 1)])
        assert np.abs(x - executed).max() <= 1e-12 * scale    # beyond T too: the same loop as the graph
