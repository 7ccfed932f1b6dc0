"""Every pass, the compiler and the C generator on H-inf and L1 designs (synthesis/objectives.py) of the paper's
ring: the pipeline compiles them and runs analysis, the realization check and health; the generated per-node C,
built with cc and run in the closed-loop harness, reproduces R(k) e_j for every impulse."""

import subprocess

import numpy as np
import pytest

from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import parse_states
from mesocircuit.examples import example_path
from mesocircuit.pipeline import run
from mesocircuit.spec import load_spec

OBJECTIVES = ("hinf", "l1")


@pytest.fixture(scope="module")
def designs(cc, tmp_path_factory):
    root = tmp_path_factory.mktemp("objectives")
    out = {}
    for objective in OBJECTIVES:
        result = run(load_spec(example_path("paper_ring")).with_values({"objective": objective}))
        folder = root / objective
        codegen(result.compiled, folder, variant="per-node")
        out[objective] = (result, folder, subprocess.Popen(["make", "-C", str(folder)], stdout=subprocess.PIPE,
                                                           stderr=subprocess.PIPE, text=True))
    done = {}
    for objective, (result, folder, proc) in out.items():
        _, stderr = proc.communicate()
        assert proc.returncode == 0, stderr
        done[objective] = (result, folder)
    return done


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_every_pass_runs_on_the_design(designs, objective):
    result, _ = designs[objective]
    report = result.report
    assert report["cost"]["objective"] == objective and report["cost"]["normalized"] is None
    assert report["causality"]["ok"] and report["causality"]["n_loops"] == 0
    peak = max(abs(r).max() for r in result.maps.R)
    assert report["realization"]["max_error"] <= result.compiled.realization_error + 1e-12 * peak
    assert result.health.stable is True and result.health.spectral_radius < 1
    realized = report["pathways"]["realized"]
    assert realized["forward"] == 4 and realized["predictive_ifp"] == 8   # the ring's 4 actuators, 8 nodes


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_the_generated_c_reproduces_the_design(designs, objective):
    result, folder = designs[objective]
    maps = result.maps
    T, n = maps.horizon, maps.n_states
    R = maps.dense_R()
    scale = np.abs(R).max()
    for j in range(n):
        proc = subprocess.run([str(folder / "closed_loop"), str(j), str(T)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        x = parse_states(proc.stdout, n)
        assert np.abs(x - R[:, :, j]).max() <= result.compiled.realization_error + 1e-12 * scale, (objective, j)
