"""`mesocircuit compare --feedback output`: the state-feedback realizations and the output-feedback
circuit of the same plant side by side (DESIGN.md sections 8 and 9). The output-feedback row must
cost what section 9 says (all sensed, sigma_v = 0: the state-feedback optimum), count its sensor-
sharing links as the supports give them by hand, sum its implemented H2 as the H2 norm of the closed
loop (checked on the controller's state-space form by a Stein equation, an independent route), and
appear in the text, JSON, CSV and figure."""

import csv
import json

import numpy as np
import pytest
import scipy.linalg as la

from mesocircuit.cli import main
from mesocircuit.experiments.compare import compare
from mesocircuit.experiments.comparison import COMPARE_SCHEMA, ROW_KEYS
from mesocircuit.spec import load_spec

from tests.conftest import PAPER_SPEC

SLS = ("patch", "wires", "broadcast", "plant-model")
REL = 1e-6


def _rows(c):
    return {r["realization"]: r for r in c.rows}


@pytest.fixture(scope="module")
def all_sensed_noiseless():
    return compare(load_spec(PAPER_SPEC).with_overrides(feedback="output", measurement_noise=0.0))


@pytest.fixture(scope="module")
def even_sensed_d3():
    return compare(load_spec(PAPER_SPEC).with_overrides(feedback="output", sensed="even", locality=3))


def test_feedback_output_shows_both_circuits_and_a_state_spec_only_the_state_ones(all_sensed_noiseless):
    rows = _rows(all_sensed_noiseless)
    assert list(rows) == list(SLS) + ["output-feedback"]
    assert [r["feedback"] for r in all_sensed_noiseless.rows] == ["state"] * 4 + ["output"]
    plain = compare(load_spec(PAPER_SPEC), realizations=["patch"])
    assert [r["realization"] for r in plain.rows] == ["patch"] and plain.output_feedback is None
    # the state rows are the same whether or not the output-feedback row is asked for
    assert {k: rows["patch"][k] for k in ROW_KEYS} == {k: plain.rows[0][k] for k in ROW_KEYS}


def test_every_node_sensed_exactly_costs_what_state_feedback_costs(all_sensed_noiseless):
    """DESIGN.md section 9: with C = I and sigma_v = 0 the problem contains the state-feedback one, same
    optimum (13.807892 on the paper's ring), but the controller is a different circuit."""
    rows = _rows(all_sensed_noiseless)
    out, patch = rows["output-feedback"], rows["patch"]
    assert out["designed_h2"] == pytest.approx(patch["designed_h2"], rel=REL)
    assert out["designed_h2"] == pytest.approx(13.807892, abs=5e-7)
    assert out["stable"] is True and out["cost_ratio"] == pytest.approx(1.0, abs=1e-3)
    # a different circuit: it reads y across nodes (sensor sharing) and keeps beta and y histories
    assert out["sensor_sharing_links"] > 0 and out["memory_cells"] != patch["memory_cells"]
    # hand count (section 9's supports, d = 2, c = 1, a = 0 on ring(8), one sensor per node): a node reads
    # y through N(k) within r(k) <= 2 hops (4 other nodes), an actuated (even) node also through L(k)
    # within min(d + 1, k + 1) = 3 hops (6 other nodes): 4 * 4 + 4 * 6 = 40 ordered pairs
    assert out["sensor_sharing_links"] == 40
    assert out["ifp_over_forward"] == (out["predictive_ifp"] + out["communicative_ifp"] > out["forward"])


def test_even_nodes_sensed_at_d3_share_sensors_as_the_supports_say(even_sensed_d3):
    rows = _rows(even_sensed_d3)
    out = rows["output-feedback"]
    assert out["designed_h2"] == pytest.approx(25.206968, abs=5e-7)
    # hand count, sensors at 0, 2, 4, 6 of ring(8), d = 3: an odd node reads (N, 3 hops) the even nodes at
    # 1 and 3 hops (4); an even node reads (N, 3 hops; L, 4 hops) the even nodes at 2 and 4 hops (3)
    assert out["sensor_sharing_links"] == 4 * 4 + 4 * 3 == 28
    # the state rows see every state exactly: no sensor sharing in the psi-form realizations
    assert all(rows[name]["sensor_sharing_links"] == 0 for name in ("patch", "wires", "broadcast"))
    of = even_sensed_d3.output_feedback
    assert (of["sensed"], of["sensors"], of["sigma_v"]) == ("even", 4, 0.1)


def test_the_implemented_h2_is_the_closed_loops_h2_norm(even_sensed_d3):
    """Independent route: the controller's state-space form (outfb_statespace) closed with the plant,
    H2 from w (sigma_w) and v (sigma_v, with the direct term L(0)) by Stein equations."""
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.realizations.output_feedback import REALIZATION, outfb_statespace
    from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback
    from mesocircuit.synthesis.weights import weight_matrices

    spec = load_spec(PAPER_SPEC).with_overrides(locality=3)
    plant = spec.plant
    meas = measurement(plant, "even", sigma_v=0.1)
    maps = synthesize_output_feedback(plant, spec.problem, meas, reference=False)
    graph = compile_maps(maps, tol=spec.compile_tol).graph
    A, B, C = plant.A.toarray(), plant.B.toarray(), meas.C.toarray()
    Ak, Bk, Ck, Dk = outfb_statespace(REALIZATION.read_gains(graph), meas.C, maps.horizon, plant.n_states,
                                      plant.n_inputs)
    n, nk = A.shape[0], Ak.shape[0]
    Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
    Q, Ru = (np.asarray(W.toarray() if hasattr(W, "toarray") else W) for W in weight_matrices(plant, spec.problem))
    Qh, Rh = la.sqrtm(Q).real, la.sqrtm(Ru).real
    Cz = np.vstack([np.hstack([Qh, np.zeros((n, nk))]), Rh @ np.hstack([Dk @ C, Ck])])
    P = la.solve_discrete_lyapunov(Acl.T, Cz.T @ Cz)
    Bw = np.vstack([np.eye(n), np.zeros((nk, n))])
    Bv = np.vstack([B @ Dk, Bk])
    Dv = np.vstack([np.zeros((n, C.shape[0])), Rh @ Dk])
    want = np.trace(Bw.T @ P @ Bw) + meas.sigma_v ** 2 * (np.trace(Bv.T @ P @ Bv) + np.trace(Dv.T @ Dv))
    out = _rows(even_sensed_d3)["output-feedback"]
    assert out["implemented_h2"] == pytest.approx(want, rel=1e-6)
    assert out["cost_ratio"] == pytest.approx(want / maps.h2_cost, rel=1e-6)


def test_no_output_feedback_design_is_listed_as_refused_with_its_checked_remedy():
    c = compare(load_spec(PAPER_SPEC).with_overrides(feedback="output", sensed="even"))
    assert [r["realization"] for r in c.rows] == list(SLS)
    assert "(checked: feasible)" in c.refused["output-feedback"]
    assert "refused: output-feedback" in c.table()


def test_cli_feedback_output_writes_the_row_to_text_json_csv_and_figure(tmp_path, capsys):
    out_json, out_csv, fig = tmp_path / "c.json", tmp_path / "c.csv", tmp_path / "c.svg"
    code = main(["compare", str(PAPER_SPEC), "--feedback", "output", "--sensed", "even", "--locality", "3",
                 "--horizon", "8", "--quiet", "--json", str(out_json), "--csv", str(out_csv), "--figure", str(fig)])
    text = capsys.readouterr().out
    assert code == 0
    data = json.loads(out_json.read_text())
    assert data["schema"] == COMPARE_SCHEMA
    assert [r["realization"] for r in data["rows"]] == list(SLS) + ["output-feedback"]
    for row in data["rows"]:
        assert set(ROW_KEYS) <= set(row)
    out = data["rows"][-1]
    assert out["feedback"] == "output" and out["sensor_sharing_links"] > 0
    assert data["output_feedback"]["sensed"] == "even"
    with open(out_csv, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [line["realization"] for line in table] == [r["realization"] for r in data["rows"]]
    assert table[-1]["feedback"] == "output" and int(table[-1]["sensor_sharing_links"]) == out["sensor_sharing_links"]
    assert any(line.strip().startswith("output-feedback") for line in text.splitlines())
    assert "with output feedback: sensed even" in text
    assert "output-feedback" in fig.read_text()


def test_output_feedback_of_an_lqr_design_is_refused_as_input(capsys):
    assert main(["compare", str(PAPER_SPEC), "--method", "lqr", "--feedback", "output"]) == 2
    err = capsys.readouterr().err
    assert "output feedback" in err and "'sls'" in err and len(err.strip().splitlines()) == 1
