"""Time responses (`mesocircuit simulate`, Result.simulate): run through the compiled graph and the plant,
an impulse at t = 0 reproduces the designed maps (DESIGN.md section 3's index shift: x(k) = R(k) e_j), the
CSV is what the docs say, noise is reproducible by its seed, bad input is one line and exit 2."""

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.experiments.time_response import time_response

REL = 1e-9


def _dense(mats):
    return np.stack([sp.csr_array(a).toarray() for a in mats])


def _rel_err(got, want):
    return float(np.abs(got - want).max()) / float(np.abs(want).max())


@pytest.fixture(scope="module")
def paper_result(paper_spec):
    from mesocircuit.pipeline import run

    return run(paper_spec)


@pytest.fixture(scope="module")
def outfb_result(paper_spec):
    from mesocircuit.pipeline import run

    return run(paper_spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))


@pytest.mark.parametrize("node", [0, 3])
def test_state_feedback_impulse_reproduces_R_and_M(paper_result, node):
    run = paper_result.simulate("impulse", at=node)
    R, M = paper_result.maps.dense_R(), paper_result.maps.dense_M()
    assert run.x.shape == (R.shape[0], R.shape[1])        # default: k = 0..T
    assert _rel_err(run.x, R[:, :, node]) < REL
    assert _rel_err(run.u, M[:, :, node]) < REL


def test_a_multi_state_node_is_disturbed_in_every_state():
    # the swing grid: (angle, frequency) per bus; w(0) = sum of e_i over the node's states
    import mesocircuit as mc

    spec = mc.load_spec(mc.example_path("swing_grid"))
    compiled = mc.compile_spec(spec).compiled
    run = time_response(compiled.graph, "impulse", at=2, steps=compiled.maps.horizon + 1)
    states = np.flatnonzero(spec.plant.state_node == 2)
    assert states.size == 2
    assert _rel_err(run.x, compiled.maps.dense_R()[:, :, states].sum(axis=-1)) < REL
    assert _rel_err(run.u, compiled.maps.dense_M()[:, :, states].sum(axis=-1)) < REL


def test_mdesign_impulse_reproduces_its_maps(mdesign_compiled):
    run = time_response(mdesign_compiled.graph, "impulse", at=5, steps=mdesign_compiled.maps.horizon + 1)
    assert _rel_err(run.x, mdesign_compiled.maps.dense_R()[:, :, 5]) < REL
    assert _rel_err(run.u, mdesign_compiled.maps.dense_M()[:, :, 5]) < REL


def test_output_feedback_impulses_in_w_and_v_reproduce_R_M_and_N_L(outfb_result):
    maps = outfb_result.maps
    w_run = outfb_result.simulate("impulse", at=3)
    assert _rel_err(w_run.x, _dense(maps.R)[:, :, 3]) < REL
    assert _rel_err(w_run.u, _dense(maps.M)[:, :, 3]) < REL
    v_run = outfb_result.simulate("impulse", at=3, measurement=True)
    q = int(np.flatnonzero(np.asarray(maps.measurement.sensor_node) == 3)[0])
    assert _rel_err(v_run.x, _dense(maps.N)[:, :, q]) < REL
    assert _rel_err(v_run.u, _dense(maps.L)[:, :, q]) < REL
    # y = C x + v: the impulse itself shows in y(0)
    C = sp.csr_array(maps.measurement.C).toarray()
    np.testing.assert_allclose(v_run.y, v_run.x @ C.T + v_run.v, rtol=0, atol=1e-15)
    assert v_run.y[0, q] == 1.0


def test_step_is_the_running_sum_of_the_impulse_response(paper_result):
    # linear, time-invariant loop from rest: a unit step is the sum of delayed impulses
    impulse = paper_result.simulate("impulse", at=[2, 5], steps=30)
    step = paper_result.simulate("step", at=[2, 5], steps=30)
    np.testing.assert_allclose(step.x, np.cumsum(impulse.x, axis=0), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(step.u, np.cumsum(impulse.u, axis=0), rtol=1e-10, atol=1e-12)


def test_noise_is_reproducible_by_its_seed(paper_result):
    a = paper_result.simulate("noise", at="all", steps=40, seed=7)
    b = paper_result.simulate("noise", at="all", steps=40, seed=7)
    c = paper_result.simulate("noise", at="all", steps=40, seed=8)
    assert a.to_csv() == b.to_csv()
    assert not np.array_equal(a.x, c.x)
    # the recorded state obeys the plant: x(t+1) = A x(t) + B u(t) + w(t)
    A, B = paper_result.spec.plant.A, paper_result.spec.plant.B
    np.testing.assert_allclose(a.x[1:], (A @ a.x[:-1].T + B @ a.u[:-1].T).T + a.w[:-1], rtol=1e-12, atol=1e-12)


def test_figure_draws_lines_and_heat_maps(paper_result):
    fig = paper_result.simulate("impulse", at=3).figure()
    axes = fig.get_axes()
    assert sum(bool(ax.get_images()) for ax in axes) == 2          # |x| and |u| heat maps
    lines = [ax for ax in axes if ax.get_lines() and not ax.get_images()]
    assert len(lines) == 2 and any("x3 (node 3)" in t.get_text() for ax in lines for t in ax.get_legend().texts)


@pytest.mark.parametrize("kwargs, words", [
    ({"at": 8}, "out of range"),
    ({"at": "1,x"}, "not understood"),
    ({"at": 0, "disturbance": "ramp"}, "impulse, step, noise"),
    ({"at": 0, "seed": 3}, "noise"),
    ({"at": 0, "measurement": True}, "--feedback output"),
    ({"at": 0, "steps": 0}, ">= 1"),
])
def test_bad_arguments_are_refused_with_what_to_do(paper_result, kwargs, words):
    with pytest.raises(InputError, match=words):
        time_response(paper_result.compiled.graph, **kwargs)


# ------------------------------------------------------------------ the command, as a user runs it

def mesocircuit(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mesocircuit", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_cli_writes_the_csv_and_figure(tmp_path, paper_result):
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    proc = mesocircuit("simulate", "paper_ring", "--disturbance", "impulse", "--at", "3", "--steps", "25",
                       "--csv", csv, "--figure", png, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = csv.read_text().splitlines()
    assert lines[0] == "t," + ",".join(f"x{i}" for i in range(8)) + "," + ",".join(f"u{p}" for p in range(4))
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape == (25, 1 + 8 + 4)
    np.testing.assert_array_equal(table[:, 0], np.arange(25))
    api = paper_result.simulate("impulse", at=3, steps=25)
    np.testing.assert_array_equal(table[:, 1:9], api.x)            # repr() round-trips every double
    np.testing.assert_array_equal(table[:, 9:], api.u)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_output_feedback_noise_in_v_has_y_columns_and_is_seeded(tmp_path, outfb_result):
    proc = mesocircuit("simulate", "paper_ring", "--feedback", "output", "--measurement", "--disturbance", "noise",
                       "--noise-seed", 5, "--at", "2", "--steps", "12", "--csv", tmp_path / "a.csv", "--quiet")
    assert proc.returncode == 0, proc.stderr
    written = (tmp_path / "a.csv").read_bytes()
    # the same seed gives the same run in another process (the API's run of the same design)
    assert written == outfb_result.simulate("noise", at=2, steps=12, seed=5, measurement=True).to_csv()
    header = written.decode().splitlines()[0].split(",")
    assert header[-8:] == [f"y{q}" for q in range(8)] and header[9:13] == ["u0", "u1", "u2", "u3"]


@pytest.mark.parametrize("args, words", [
    (["--at", "12"], "--at node 12 is out of range"),
    (["--at", "1", "--measurement"], "--feedback output"),
    (["--at", "1", "--noise-seed", "3"], "--disturbance noise"),
    (["--at", "1", "--figure", "f.gif"], ".png, .svg or .pdf"),
    (["--at", "1", "--steps", "x"], "not a whole number"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, args, words):
    from mesocircuit.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "paper_ring", *args, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err
    assert not list(tmp_path.iterdir())
