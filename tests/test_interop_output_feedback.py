"""python-control interop for output feedback (DESIGN.md section 9): from_statespace takes the system's C as
the measurement, and to_statespace of a compiled output-feedback controller (inputs y, outputs u), closed
with the plant in python-control, reproduces R, M on impulses in w and N, L on impulses in v, up to T."""

import control
import numpy as np
import pytest

from mesocircuit import from_statespace, to_statespace
from mesocircuit.core.errors import InputError
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import synthesize_output_feedback

T = 10


@pytest.fixture(scope="module")
def design():
    paper = ring()
    A, B = paper.dense_A(), paper.dense_B()
    C = np.eye(8)[::2] + 0.5 * np.eye(8)[1::2]   # each sensor at an even node reads its state and half the next
    sys = control.ss(A, B, C, np.zeros((4, 4)), True)
    plant, meas = from_statespace(sys, feedback="output", sensor_node=[0, 2, 4, 6], sigma_v=0.1)
    problem = SynthesisProblem(horizon=T, locality=3, comm_speed=1, fir=False, input_weight=1e-6)
    maps = synthesize_output_feedback(plant, problem, meas)
    return plant, meas, maps, compile_maps(maps, tol=0.0)


def test_from_statespace_output_takes_C_as_the_measurement(design):
    plant, meas, _, _ = design
    assert meas.C.shape == (4, 8) and meas.sensor_node.tolist() == [0, 2, 4, 6]
    assert meas.C.toarray()[1, 3] == 0.5 and plant.n_states == 8


def test_from_statespace_output_refuses_feedthrough():
    paper = ring()
    sys = control.ss(paper.dense_A(), paper.dense_B(), np.eye(8)[:4], np.ones((4, 4)), True)
    with pytest.raises(InputError, match="D is not zero"):
        from_statespace(sys, feedback="output")


def test_to_statespace_closed_with_the_plant_reproduces_the_four_maps(design):
    plant, meas, maps, compiled = design
    A, B, C = plant.dense_A(), plant.dense_B(), meas.C.toarray()
    n, m, p = 8, 4, 4
    K = to_statespace(compiled)
    assert K.ninputs == p and K.noutputs == m and K.nstates == n * (T - 1) + p * T
    assert list(K.input_labels) == [f"y[{q}]" for q in range(p)]
    P = control.ss(A, np.hstack([B, np.eye(n), np.zeros((n, p))]), np.vstack([np.eye(n), C]),
                   np.hstack([np.zeros((n + p, m + n)), np.vstack([np.zeros((n, p)), np.eye(p)])]), True,
                   inputs=[f"u[{i}]" for i in range(m)] + [f"w[{i}]" for i in range(n)] + [f"v[{q}]" for q in range(p)],
                   outputs=[f"x[{i}]" for i in range(n)] + [f"y[{q}]" for q in range(p)], name="plant")
    loop = control.interconnect([P, K], inputs=[f"w[{i}]" for i in range(n)] + [f"v[{q}]" for q in range(p)],
                                outputs=[f"x[{i}]" for i in range(n)] + [f"u[{i}]" for i in range(m)])
    scale = max(max(abs(x).max() for x in getattr(maps, f)) for f in "RNML")
    for source, j, fx, fu in (("w", 3, maps.R, maps.M), ("v", 1, maps.N, maps.L)):
        col = j if source == "w" else n + j
        out = np.squeeze(control.impulse_response(loop, T=np.arange(T + 1), input=col).outputs)
        want_x = np.stack([fx[k].toarray()[:, j] for k in range(T + 1)], axis=1)
        want_u = np.stack([fu[k].toarray()[:, j] for k in range(T + 1)], axis=1)
        assert np.abs(out[:n] - want_x).max() <= 1e-9 * scale, source
        assert np.abs(out[n:] - want_u).max() <= 1e-9 * scale, source
    assert np.abs(maps.L[0].toarray()).max() > 1e-3   # L(0) feeds y(t) through: the D term was exercised
