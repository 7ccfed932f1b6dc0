"""The output-feedback report JSON is deterministic, as the state-feedback one is: the same compile run twice
writes the same bytes (the synthesis notes carry no wall times), whichever solver ran."""

import re

import pytest

from mesocircuit.cli import main
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

_WALL_TIME = re.compile(r"\b\d+(?:\.\d+)? s\b")


def _compile_json(tmp_path, name, capsys) -> bytes:
    """`mesocircuit compile paper_ring --feedback output --json FILE`, as a user runs it (in this process)."""
    out = tmp_path / f"{name}.json"
    assert main(["compile", "paper_ring", "--feedback", "output", "--quiet", "--json", str(out)]) == 0
    capsys.readouterr()
    return out.read_bytes()


def test_compiling_twice_writes_the_same_report_json(tmp_path, capsys):
    first, second = _compile_json(tmp_path, "a", capsys), _compile_json(tmp_path, "b", capsys)
    assert first == second
    assert b"sparse KKT" in first and not _WALL_TIME.search(first.decode())


@pytest.mark.parametrize("solver", ["admm", "kkt", "sparse"])
def test_every_solvers_notes_are_free_of_wall_times(solver):
    plant = ring()
    problem = SynthesisProblem(horizon=20, locality=2, comm_speed=1, input_weight=1e-6)
    runs = [synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.1), solver=solver,
                                       reference=False) for _ in range(2)]
    notes = [run.notes for run in runs]
    assert notes[0] and all(not _WALL_TIME.search(note) for note in notes[0]), notes[0]
    assert notes[0] == notes[1]
    if solver == "admm":   # the ADMM's own account keeps its times, for a message (not for the JSON)
        report = runs[0].convergence
        assert "setup" in report.summary(timings=True) and "setup" not in report.summary()
