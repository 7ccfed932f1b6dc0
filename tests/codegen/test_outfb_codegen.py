"""The generated C for output feedback (codegen/outfb.py): built with cc and run in closed loop with the plant,
an impulse in w reproduces R(k) e_j and M(k) e_j, an impulse in v reproduces N(k) e_q and L(k) e_q, k <= T,
to 1e-9 relative, on the paper's ring sensed at the even nodes (the sensors shared across nodes)."""

import shutil

import numpy as np
import pytest

from mesocircuit.ccode.outfb import generate_outfb, write_outfb
from mesocircuit.ccode.outfb_run import run_outfb_binary
from mesocircuit.core.errors import InputError
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    plant = ring()
    problem = SynthesisProblem(horizon=12, locality=3, comm_speed=1, fir=False, input_weight=1e-6)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "even", sigma_v=0.1))
    compiled = compile_maps(maps, tol=1e-10)
    folder = tmp_path_factory.mktemp("outfb_c")
    write_outfb(compiled, folder)
    return maps, compiled, folder


def test_c_harness_reproduces_the_four_maps(built):
    maps, _, folder = built
    T, n, m, p = maps.horizon, maps.plant.n_states, maps.plant.n_inputs, maps.measurement.n_sensors
    scale = max(max(abs(x).max() for x in getattr(maps, f)) for f in "RNML")
    for source, width, fx, fu in (("w", n, maps.R, maps.M), ("v", p, maps.N, maps.L)):
        for j in range(width):
            x, u = run_outfb_binary(folder, source, j, T + 1, n, m)
            want_x = np.stack([fx[k].toarray()[:, j] for k in range(T + 1)])
            want_u = np.stack([fu[k].toarray()[:, j] for k in range(T + 1)])
            # the compile dropped gains below 1e-10 of the largest: their effect is far below this bound
            assert np.abs(x - want_x).max() <= 1e-9 * scale, (source, j)
            assert np.abs(u - want_u).max() <= 1e-9 * scale, (source, j)
    assert max(abs(x).max() for x in maps.L) > 1e-3   # v moves the loop: the v impulses compared something


def test_tables_hold_every_kept_gain_in_two_phases(built):
    _, compiled, _ = built
    text = generate_outfb(compiled, variant="table")["outfb_controller.c"]
    assert f"g_val[{compiled.gains_kept}]" in text


def test_state_feedback_graph_is_refused():
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis import synthesize

    sf = compile_maps(synthesize(ring(), SynthesisProblem(horizon=8, locality=2, comm_speed=1)))
    with pytest.raises(InputError, match="not an output-feedback controller"):
        generate_outfb(sf.graph)


def test_cli_codegen_output_feedback_builds_a_harness_that_takes_v(tmp_path):
    from pathlib import Path

    from mesocircuit.cli import main

    spec = Path(__file__).resolve().parents[2] / "mesocircuit" / "examples" / "paper_ring.toml"
    out = tmp_path / "c"
    assert main(["codegen", str(spec), "--feedback", "output", "--sensed", "even", "--locality", "3",
                 "--out", str(out)]) == 0
    plant = ring()
    problem = SynthesisProblem(horizon=20, locality=3, comm_speed=1, fir=False, input_weight=1e-6)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "even", sigma_v=0.1))
    scale = max(max(abs(x).max() for x in getattr(maps, f)) for f in "RNML")
    x, u = run_outfb_binary(out, "v", 2, maps.horizon + 1, 8, 4)
    assert np.abs(x - np.stack([maps.N[k].toarray()[:, 2] for k in range(maps.horizon + 1)])).max() <= 1e-9 * scale
    assert np.abs(u - np.stack([maps.L[k].toarray()[:, 2] for k in range(maps.horizon + 1)])).max() <= 1e-9 * scale
