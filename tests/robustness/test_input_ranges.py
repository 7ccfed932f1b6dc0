"""Issue 29 section 2, "exit 1 where exit 2 belongs": noise levels, cost coefficients, measurement entries,
output names and scheduler addresses outside what the program can take are bad input (exit 2, one line
naming the value, the range and what to try), refused before any synthesis, never an OverflowError, a
singular matrix, a solver failure (exit 3) or an ENAMETOOLONG (exit 1)."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.cli import main
from mesocircuit.synthesis import ring
from mesocircuit.io.plant_files import save_plant_npz


def _refused(capsys, argv, *words):
    code = main(["compile", *argv, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, (code, err)
    assert len(err.splitlines()) == 1, err
    assert "internal error" not in err, err
    for word in words:
        assert word in err, (word, err)
    return err


@pytest.mark.parametrize("flags, words", [
    (["--measurement-noise", "1e300"], ["measurement_noise sigma_v", "[0.001, 1000]"]),
    (["--process-noise", "1e-200", "--measurement-noise", "1e200"], ["process_noise sigma_w", "rescale both"]),
    (["--measurement-noise", "1e-300"], ["measurement_noise sigma_v", "safe range"]),
    (["--process-noise", "1e6"], ["process_noise sigma_w", "safe range"]),
])
def test_noise_levels_outside_the_safe_range_are_refused(capsys, flags, words):
    _refused(capsys, ["paper_ring", "--feedback", "output", *flags], *words)


def test_no_measurement_noise_is_still_allowed():
    from mesocircuit.synthesis.outfb import measurement

    assert measurement(ring(), "all", sigma_v=0.0).sigma_v == 0.0


@pytest.mark.parametrize("flags, words", [
    (["--l1-weight", "1e300"], ["l1_weight mu", "[1e-12, 1e+09]"]),
    (["--l1-weight", "1e12"], ["l1_weight mu", "safe range"]),
    (["--approx-locality", "1e300"], ["approx_locality (rob_coeff)", "safe range"]),
])
def test_cost_coefficients_outside_the_safe_range_are_refused(capsys, flags, words):
    _refused(capsys, ["paper_ring", *flags], *words)


@pytest.mark.parametrize("value, words", [(1e300, ["C[0, 0]", "|C_ij| <= 1e+06"]),
                                          (1e-300, ["sensor 0", "below the safe 1e-12"])])
def test_measurement_entries_outside_the_safe_range_are_refused(capsys, tmp_path, value, words):
    paper = ring()
    C = np.eye(8)
    C[0, 0] = value
    save_plant_npz(tmp_path / "p.npz", paper.A, paper.B, C=C)
    _refused(capsys, ["--plant", "matrices", "--matrices", str(tmp_path / "p.npz"), "--feedback", "output",
                      "--locality", "2", "--comm-speed", "1"], "p.npz", *words)


@pytest.mark.parametrize("address", ["http://evil", "evil", "file:///etc/passwd"])
def test_a_scheduler_address_dask_cannot_connect_to_is_refused(capsys, monkeypatch, address):
    monkeypatch.delenv("MESOCIRCUIT_SCHEDULER", raising=False)
    _refused(capsys, ["paper_ring", "--scheduler", address], "tcp://127.0.0.1:8786", "drop --scheduler")


def test_an_output_name_longer_than_the_system_takes_is_refused(capsys, tmp_path):
    err = _refused(capsys, ["paper_ring", "--json", str(tmp_path / ("a" * 300 + ".json"))], "--json",
                   "give a shorter name")
    assert len(err) < 600


def test_an_output_path_longer_than_the_system_takes_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, ["paper_ring", "--json", "d/" * 2100 + "x.json"], "--json", "give a shorter path")


@pytest.mark.parametrize("argv", [["check", "d/" * 2100 + "g.json"], ["codegen", "paper_ring", "--out", "d/" * 2100],
                                  ["compile", "--plant", "matrices", "--matrices", "d/" * 2100 + "p.npz"]])
def test_any_path_longer_than_the_system_takes_is_bad_input(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code = main([*argv, *(["--quiet"] if argv[0] != "check" else [])])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "internal error" not in err, (code, err)
    assert "give a shorter path" in err and len(err) < 600, err
