"""Sweeps over spec keys: rows, infeasible points, files, and the figures built on them."""

import csv
import io
import json
from pathlib import Path

import pytest

from mesocircuit.analysis import count_pathways
from mesocircuit.cli import main
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.experiments import sweep, tolerance_price
from mesocircuit.experiments.sweeps import COLUMNS, parse_vary
from mesocircuit.experiments.paper_figures import figure_data
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

PAPER_SPEC = Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml"


def test_a_density_sweep_reproduces_the_ifp_ratio_figure(paper_spec):
    n, spacings = 64, (1, 2, 4, 8)
    base = paper_spec.with_overrides(nodes=n, spectral_radius=1.0)
    rows = sweep(base, points=[{"actuated": list(range(0, n, s)), "locality": max(2, s)} for s in spacings],
                 workers=1, progress=False).rows
    figure = figure_data(paper_spec, ratio_nodes=n).ratio
    for s, row, point in zip(spacings, rows, figure):
        # today's figure computed directly: count_pathways of each density's compiled graph
        plant = ring(n, spectral_radius=1.0, actuated=list(range(0, n, s)))
        problem = SynthesisProblem(method="sls", horizon=20, locality=max(2, s), comm_speed=1, act_delay=0)
        maps = synthesize(plant, problem)
        counts = count_pathways(compile_maps(maps, tol=paper_spec.compile_tol).graph, maps)
        assert row["feasible"]
        for key in ("forward", "predictive_ifp", "communicative_ifp"):
            assert row[key] == counts.realized[key] == point.realized[key]
        assert row["allowed_communicative_ifp"] == counts.allowed["communicative_ifp"]
        assert row["ratio"] == counts.ratio["realized"] == point.ratio["realized"]


def test_an_infeasible_point_is_reported_and_every_other_row_returned(paper_spec):
    result = sweep(paper_spec, {"locality": ["1", "2"], "horizon": ["20"]}, workers=2, progress=False)
    # the varied values as the spec read them (typed), not as they were typed
    assert [r["locality"] for r in result.rows] == [1, 2] and all(r["horizon"] == 20 for r in result.rows)
    bad, good = result.rows
    assert bad["feasible"] is False and "locality" in bad["cause"] and bad["h2"] is None
    maps = synthesize(paper_spec.plant, paper_spec.problem, paper_spec.settings)
    assert good["feasible"] is True and good["cause"] == ""
    assert good["h2"] == pytest.approx(maps.h2_cost, rel=1e-12)
    assert good["communicative_ifp"] == 32 == good["allowed_communicative_ifp"]


def test_columns_come_in_the_contract_order(paper_spec):
    rows = sweep(paper_spec, {"act_delay": [0]}, workers=1, progress=False).rows
    assert list(rows[0])[:1 + len(COLUMNS)] == ["act_delay", *COLUMNS]


def test_csv_and_json_hold_the_same_rows(tmp_path, capsys):
    csv_path, json_path, fig = tmp_path / "s.csv", tmp_path / "s.json", tmp_path / "fig"
    code = main(["sweep", str(PAPER_SPEC), "--vary", "locality=1,2", "--vary", "tol=1e-10,1e-3",
                 "--csv", str(csv_path), "--json", str(json_path), "--figure", str(fig), "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    assert "4 points, 2 infeasible" in out
    table = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    rows = json.loads(json_path.read_text())
    assert len(table) == len(rows) == 4
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header[:2 + len(COLUMNS)] == ["locality", "tol", *COLUMNS] and header == list(rows[0])
    for line, row in zip(table, rows):
        for key, value in row.items():
            cell = line[key]
            if value is None:
                assert cell == ""
            elif isinstance(value, bool):
                assert cell == ("true" if value else "false")
            elif isinstance(value, float):
                assert float(cell) == value
            else:
                assert cell == str(value)
    assert (fig / "sweep_communicative_ifp_vs_locality.png").exists()


def test_a_tol_sweep_is_the_tolerance_price_curve(paper_spec):
    rows = sweep(paper_spec, {"tol": [1e-10, 1e-2]}, workers=1, progress=False).rows
    fast = tolerance_price(paper_spec, (1e-10, 1e-2))
    for a, b in zip(rows, fast):
        for key in COLUMNS[:-1] + ("realization_error", "implemented_h2", "implemented_cost_ratio"):
            if isinstance(a[key], float):
                assert a[key] == pytest.approx(b[key], rel=1e-12), key
            else:
                assert a[key] == b[key], key
    fine, coarse = rows
    # a coarse tolerance drops gains: fewer communicative IFPs, a price in realization error and cost
    assert coarse["communicative_ifp"] < fine["communicative_ifp"]
    assert coarse["realization_error"] > 1e3 * fine["realization_error"]
    assert coarse["implemented_cost_ratio"] > 1 + 1e-6 > 1 - 1e-9 < fine["implemented_cost_ratio"] < 1 + 1e-9


def test_bad_vary_values_are_refused_before_any_work(paper_spec, tmp_path):
    with pytest.raises(InputError, match="KEY=V1"):
        parse_vary(["locality"])
    assert parse_vary(["actuated=[0,4],even"]) == {"actuated": ["[0,4]", "even"]}
    with pytest.raises(InputError, match="locality"):
        sweep(paper_spec, {"locality": ["two"]}, workers=1)
    out = tmp_path / "s.csv"
    assert main(["sweep", "--plant", "ring", "--vary", "horizon=0", "--csv", str(out)]) == 2
    assert main(["sweep", "--plant", "ring", "--vary", "colour=red", "--csv", str(out)]) == 2
    assert not out.exists()


def test_an_infeasible_point_keeps_its_cause_code_and_its_reason(paper_spec, tmp_path):
    result = sweep(paper_spec, {"locality": ["1"]}, workers=1, progress=False)
    row = result.rows[0]
    assert row["feasible"] is False and row["cause"] == "locality"
    assert "too tight" in row["reason"] and row["reason"].count("\n") == 0
    out = tmp_path / "s.csv"
    assert main(["sweep", str(PAPER_SPEC), "--vary", "locality=1", "--workers", "1", "--quiet",
                 "--csv", str(out)]) == 0
    (read,) = list(csv.DictReader(io.StringIO(out.read_text())))
    assert read["cause"] == "locality" and read["reason"] == row["reason"]
