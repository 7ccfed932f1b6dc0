"""`mesocircuit ablate` as a user runs it."""

import json
from pathlib import Path

from mesocircuit.cli import main

PAPER_SPEC = Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml"


def test_ablate_writes_the_contract_json_and_the_figure(tmp_path, capsys):
    out, fig = tmp_path / "a.json", tmp_path / "fig"
    assert main(["ablate", str(PAPER_SPEC), "--groups", "classes,links", "--json", str(out),
                 "--figure", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "UNSTABLE" in text and "communicative link" in text
    data = json.loads(out.read_text())
    assert data["nodes"] == [] and len(data["links"]) == 32
    assert (fig / "ablation.png").stat().st_size > 0 and (fig / "ablation.svg").exists()


def test_ablate_refuses_bad_input_with_exit_2(tmp_path, capsys):
    out = tmp_path / "a.json"
    assert main(["ablate", "--plant", "ring", "--groups", "edges", "--json", str(out)]) == 2
    assert "group" in capsys.readouterr().err and not out.exists()
    assert main(["ablate", "--plant", "ring", "--method", "lqr", "--json", str(out)]) == 2
    assert not out.exists()


def test_sweep_json_holds_typed_values_of_the_varied_keys(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sweep", "--plant", "ring", "--nodes", "6", "--horizon", "6", "--quiet", "--workers", "1", "--vary",
                 "locality=2,none",
                 "--vary", "fir=false", "--vary", "tol=1e-8", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r["locality"] for r in rows] == [2, None]
    assert all(r["fir"] is False and r["tol"] == 1e-8 for r in rows)
    assert "wrote" in capsys.readouterr().out
