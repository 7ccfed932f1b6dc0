"""`compare --feedback output` on an open-loop stable plant: SLS output feedback and the IOP side by side. Where
both exist they implement (to the IOP's truncation) the same closed loop: the maps agree relative to their scale
and so do the implemented H2 costs; the circuits differ in their internal feedback (the IOP feeds its own actions
back through Z, SLS output feedback its internal state beta through R, N), which the rows count."""

import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.experiments.compare import compare
from mesocircuit.spec.build import spec_from_options
from mesocircuit.synthesis.outfb.iop import synthesize_iop
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

STABLE = dict(kind="chain", nodes=6, spectral_radius=0.5, horizon=20, input_weight=1.0, feedback="output", quiet=True)


@pytest.fixture(scope="module")
def stable_chain():
    return compare(spec_from_options(**STABLE))


def _rows(c):
    return {r["realization"]: r for r in c.rows}


def test_a_stable_plant_gets_both_output_feedback_circuits(stable_chain):
    rows = _rows(stable_chain)
    assert list(rows)[-2:] == ["output-feedback", "iop"] and rows["iop"]["feedback"] == "output"
    sls, iop = rows["output-feedback"], rows["iop"]
    assert sls["stable"] is True and iop["stable"] is True
    # the same closed loop: the implemented costs agree (the IOP sees 8 of the plant's taps here)
    assert iop["implemented_h2"] == pytest.approx(sls["implemented_h2"], rel=1e-3)
    # different internal feedback: the IOP feeds back actions (one Z loop per actuated node, links between the
    # three actuated nodes), SLS output feedback an internal state at every node; the IOP stores far less
    assert (iop["forward"], iop["predictive_ifp"], iop["communicative_ifp"]) == (3, 3, 6)
    assert (sls["forward"], sls["predictive_ifp"], sls["communicative_ifp"]) == (3, 6, 30)
    assert iop["memory_cells"] < sls["memory_cells"] / 3 and iop["multiply_adds"] < sls["multiply_adds"] / 3


def test_an_unstable_plant_gets_no_iop_row_unless_asked():
    spec = spec_from_options(kind="chain", nodes=4, spectral_radius=1.2, horizon=6, feedback="output", quiet=True)
    assert "iop" not in _rows(compare(spec)) and "iop" not in compare(spec).refused
    asked = compare(spec.with_overrides(parametrization="iop"))
    assert "iop" not in _rows(asked) and "spectral radius rho(A) is 1.2" in asked.refused["iop"]


@pytest.mark.parametrize("sensed", ["all", "even"])
def test_where_both_exist_the_closed_loop_maps_agree_relative_to_their_scale(sensed):
    """Long horizon, no locality: both designs approach the optimal output-feedback loop, map by map."""
    plant = mc.chain(6, spectral_radius=0.5)
    meas = measurement(plant, sensed, sigma_v=0.1)
    problem = mc.SynthesisProblem(horizon=40, input_weight=1.0)
    iop, sls = synthesize_iop(plant, problem, meas, taps=12), synthesize_output_feedback(plant, problem, meas)
    for f in "RMNL":
        a, b = (np.stack([x.toarray() for x in getattr(m, f)]) for m in (iop, sls))
        assert np.abs(a - b).max() <= 1e-3 * np.abs(b).max(), f
    assert iop.h2_cost == pytest.approx(sls.h2_cost, rel=1e-4)
