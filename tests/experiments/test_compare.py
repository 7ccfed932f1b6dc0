"""`mesocircuit compare` / mc.compare: every realization of one design side by side. The rows must be
what the passes report for each realization's own graph (pathways, memory, health), the implemented H2
must be the H2 norm of the closed loop (checked against a Stein equation on the controller's
state-space form, an independent route), and the files must keep their contract."""

import csv
import io
import json

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

import mesocircuit as mc
from mesocircuit.analysis.memory import memory
from mesocircuit.analysis.pathways import count_pathways
from mesocircuit.cli import main
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.experiments.compare import compare
from mesocircuit.experiments.comparison import COMPARE_SCHEMA, ROW_KEYS
from mesocircuit.spec import load_spec
from mesocircuit.synthesis.weights import weight_matrices

from tests.conftest import PAPER_SPEC

SLS = ("patch", "wires", "broadcast", "plant-model")


@pytest.fixture(scope="module")
def ring_comparison():
    return compare(load_spec(PAPER_SPEC))


@pytest.fixture(scope="module")
def stable_spec():
    # a stable ring (spectral radius 0.9): the plant model's loop keeps A's modes, so it is stable too
    return load_spec(PAPER_SPEC).with_overrides(spectral_radius=0.9, horizon=8)


def _rows(c):
    return {r["realization"]: r for r in c.rows}


def test_one_row_per_realization_of_an_sls_design_and_mc_compare_is_it(ring_comparison):
    assert [r["realization"] for r in ring_comparison.rows] == list(SLS)
    assert mc.compare is compare


def test_the_paper_rings_rows_are_what_each_realizations_graph_reports(ring_comparison, paper_maps):
    rows = _rows(ring_comparison)
    for name in SLS:
        graph = compile_maps(paper_maps, realization=name).graph
        mem, pw = memory(graph), count_pathways(graph).realized
        row = rows[name]
        assert (row["memory_cells"], row["link_elements"], row["signals_per_step"], row["max_signals_per_link"]) == \
            (mem.cells_total, mem.link_elements, mem.signals_per_step, mem.max_signals_per_link), name
        assert (row["forward"], row["predictive_ifp"], row["communicative_ifp"]) == \
            (pw["forward"], pw["predictive_ifp"], pw["communicative_ifp"]), name
        assert row["ifp_over_forward"] == (pw["predictive_ifp"] + pw["communicative_ifp"] > pw["forward"])
    # the hand counts of tests/realizations/test_counts.py that do not depend on which gains survive:
    # 4 actuated nodes forward, 8 predicting nodes; the plant model's M reads only at the actuated nodes
    assert {(r["forward"], r["predictive_ifp"]) for r in ring_comparison.rows} == {(4, 8)}
    assert rows["plant-model"]["communicative_ifp"] == 16 and rows["patch"]["communicative_ifp"] == 32
    # patch, wires and broadcast hold the same gains; the plant model has the model's A, B instead of R
    assert rows["patch"]["multiply_adds"] == rows["wires"]["multiply_adds"] == rows["broadcast"]["multiply_adds"]


def test_the_plant_model_on_the_paper_ring_is_unstable_with_the_plants_radius(ring_comparison, paper_maps):
    rows = _rows(ring_comparison)
    rho_A = max(abs(np.linalg.eigvals(paper_maps.plant.A.toarray())))
    pm = rows["plant-model"]
    assert pm["stable"] is False and pm["spectral_radius"] == pytest.approx(rho_A, rel=1e-9)
    assert pm["cost_ratio"] == np.inf
    patch = rows["patch"]
    assert patch["stable"] is True and patch["spectral_radius"] < 1
    assert patch["spectral_radius"] == pytest.approx(rho_A / 3, rel=1e-9)   # the odd nodes' uncontrollable mode
    assert rows["wires"]["spectral_radius"] == rows["broadcast"]["spectral_radius"] == patch["spectral_radius"]


def _stein_h2(compiled) -> float:
    """H2 of plant + controller from the controller's state-space form (interop), by a Stein equation."""
    from mesocircuit.interop import _controller_of

    real, gains, T, n, m, plant = _controller_of(compiled)
    Ac, Bc, Cc, Dc = real.statespace(gains, n, m, compiled.maps.horizon, plant)
    A, B = plant.A.toarray(), plant.B.toarray()
    N = Ac.shape[0]
    Acl = np.block([[A + B @ Dc, B @ Cc], [Bc, Ac]])
    Q, Ru = (x.toarray() for x in weight_matrices(compiled.maps.plant, compiled.maps.problem))
    Cu = np.hstack([Dc, Cc])
    Cx = np.hstack([np.eye(n), np.zeros((n, N))])
    P = la.solve_discrete_lyapunov(Acl.T, Cx.T @ Q @ Cx + Cu.T @ Ru @ Cu)
    return float(np.trace(P[:n, :n]))


def test_the_implemented_h2_is_the_closed_loops_h2_norm(ring_comparison, paper_compiled, stable_spec):
    patch = _rows(ring_comparison)["patch"]
    expected = _stein_h2(paper_compiled)
    assert patch["implemented_h2"] == pytest.approx(expected, rel=1e-6)
    assert patch["cost_ratio"] == pytest.approx(expected / paper_compiled.maps.h2_cost, rel=1e-6)
    # and the frequency-domain H2 of the psi-form loop (experiments/loop.py), a third route
    from mesocircuit.experiments.loop import implemented_h2

    assert patch["implemented_h2"] == pytest.approx(implemented_h2(paper_compiled.graph, paper_compiled.maps),
                                                    rel=1e-6)
    stable = _rows(compare(stable_spec))
    maps = mc.synthesize(stable_spec.plant, stable_spec.problem, stable_spec.settings)
    pm = compile_maps(maps, realization="plant-model")
    assert stable["plant-model"]["stable"] is True
    assert stable["plant-model"]["implemented_h2"] == pytest.approx(_stein_h2(pm), rel=1e-6)
    # the plant model realizes R, M up to T and then lets A's own modes decay: never below the design
    assert stable["plant-model"]["cost_ratio"] >= 1 - 1e-9


def test_json_keeps_its_contract_and_the_csv_holds_the_same_rows(tmp_path, capsys):
    out_json, out_csv, fig = tmp_path / "c.json", tmp_path / "c.csv", tmp_path / "c.png"
    code = main(["compare", str(PAPER_SPEC), "--horizon", "8", "--quiet", "--json", str(out_json), "--csv", str(out_csv),
                 "--figure", str(fig)])
    text = capsys.readouterr().out
    assert code == 0
    data = json.loads(out_json.read_text())      # strict JSON: an unstable row's ratio is null
    assert data["schema"] == COMPARE_SCHEMA
    assert [r["realization"] for r in data["rows"]] == list(SLS)
    for row in data["rows"]:
        assert set(ROW_KEYS) <= set(row)
    pm = next(r for r in data["rows"] if r["realization"] == "plant-model")
    assert pm["stable"] is False and pm["cost_ratio"] is None
    with open(out_csv, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(data["rows"])
    for line, row in zip(table, data["rows"]):
        for k in ROW_KEYS:
            v = row[k]
            want = "" if v is None else ("true" if v is True else "false" if v is False else v)
            got = line[k]
            if isinstance(want, float):
                assert float(got) == want, k
            else:
                assert got == str(want), k
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in SLS:
        assert any(line.strip().startswith(name) for line in text.splitlines()), name
    assert "UNSTABLE" in text


def test_an_lqr_design_has_one_row_and_a_bad_figure_name_is_refused_before_any_work(tmp_path, capsys):
    c = compare(load_spec(PAPER_SPEC).with_overrides(method="lqr"))
    assert [r["realization"] for r in c.rows] == ["lqr"]
    assert main(["compare", str(PAPER_SPEC), "--figure", str(tmp_path / "f.txt")]) == 2
    assert "--figure" in capsys.readouterr().err
    assert not (tmp_path / "f.txt").exists()


def test_rows_of_the_support_filled_ring_are_the_hand_counts(paper_maps):
    # tests/realizations/test_counts.py works these out by hand from DESIGN.md's rules; compare must
    # report exactly them for the same maps (every allowed entry nonzero, so every read is kept)
    from mesocircuit.experiments.compare import compare_maps

    from tests.realizations.test_counts import RING, _support_maps

    rows = _rows(compare_maps(_support_maps(paper_maps)))
    for name, want in RING.items():
        row = rows[name]
        assert (row["memory_cells"], row["link_elements"], row["signals_per_step"], row["max_signals_per_link"],
                row["communicative_ifp"]) == (want["cells"], want["link_elements"], want["signals"],
                                              want["max_per_link"], want["communicative"]), name
        assert (row["forward"], row["predictive_ifp"]) == (4, 8)


def test_compile_reports_the_plant_models_implemented_h2_on_a_stable_ring(stable_spec):
    from mesocircuit.pipeline import run

    result = run(stable_spec.with_overrides(realization="plant-model", quiet=True))
    row = _rows(compare(stable_spec))["plant-model"]
    assert result.report["cost"]["implemented_h2"] == pytest.approx(row["implemented_h2"], rel=1e-12)
