"""Progress of long jobs inside the synthesis stage (mesocircuit/core/progress.py): columns or ADMM iterations done
with the time left, one line with the estimate once a job is projected past the threshold, nothing under
--quiet, and nothing new for a short job at the default thresholds."""

import io

import pytest

import mesocircuit.core.progress as progress
from mesocircuit.cli import main
from mesocircuit.core.progress import Progress


@pytest.fixture
def eager(monkeypatch):
    """A line at every update and an estimate line for any job (the forced small thresholds)."""
    monkeypatch.setattr(progress, "PROGRESS_INTERVAL_S", 0.0)
    monkeypatch.setattr(progress, "ESTIMATE_THRESHOLD_S", 0.0)


def test_progress_counts_with_the_time_left_and_warns_once(eager):
    out = io.StringIO()
    with Progress(10, "synthesis", "columns", stream=out) as bar:
        for done in range(1, 11):
            bar.update(done)
    lines = out.getvalue().splitlines()
    assert sum("expected to take about" in line for line in lines) == 1
    counts = [line for line in lines if "of 10 columns" in line]
    assert len(counts) == 10 and all("left" in line for line in counts[1:])
    assert counts[-1].startswith("mesocircuit: synthesis: 10 of 10 columns (100 %)")


def test_progress_without_a_known_end_uses_the_units_left(eager):
    out = io.StringIO()
    with Progress(None, "synthesis", "ADMM iterations", stream=out) as bar:
        bar.update(1, detail="primal residual 1e-2")
        bar.update(2, left=40, detail="primal residual 1e-3")
    last = out.getvalue().splitlines()[-1]
    assert "2 ADMM iterations" in last and "left" in last and "primal residual 1e-3" in last


def test_quiet_progress_prints_nothing(eager):
    out = io.StringIO()
    with Progress(10, "synthesis", "columns", quiet=True, stream=out) as bar:
        for done in range(1, 11):
            bar.update(done)
    assert out.getvalue() == ""


def test_a_short_job_adds_no_line_at_the_default_thresholds():
    out = io.StringIO()
    with Progress(10, "synthesis", "columns", stream=out) as bar:
        for done in range(1, 11):
            bar.update(done)
    assert out.getvalue() == ""


# a jittered ring: every column its own local problem, solved in several chunks
COLUMNS = ["compile", "--plant", "ring", "--nodes", "64", "--jitter", "0.1", "--locality", "3", "--horizon", "10",
           "--jobs", "1"]
# large enough for the output-feedback ADMM (synthesis/outfb/dispatch.py: ADMM_MIN_VARS)
ADMM = ["compile", "--plant", "ring", "--nodes", "100", "--feedback", "output", "--locality", "2"]


def test_column_wise_synthesis_reports_columns_and_time_left(eager, capsys):
    assert main(COLUMNS) == 0
    err = capsys.readouterr().err
    assert "synthesis: expected to take about" in err
    lines = [line for line in err.splitlines() if " of 64 columns (" in line]
    assert lines and "left" in lines[-1] and "64 of 64 columns (100 %)" in lines[-1]
    assert "synthesis done in" in err          # the stage line stays


def test_output_feedback_admm_reports_iterations_and_residual(eager, capsys):
    assert main(ADMM) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "ADMM iterations" in line and "primal residual" in line]
    assert len(lines) > 10 and any("left" in line for line in lines)


@pytest.mark.parametrize("argv", [COLUMNS, ADMM], ids=["columns", "admm"])
def test_quiet_suppresses_the_progress_lines(eager, capsys, argv):
    assert main(argv + ["--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert "pathways" in captured.out            # the report on stdout stays
