"""Continuous-time plants: a plant file that declares dt = 0, or a continuous python-control StateSpace, is
sampled with a zero-order hold when the user gives dt (and refused, with that hint, when not); the report
says which method and dt; to_statespace gives the controller the plant's sampling time."""

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

control = pytest.importorskip("control")

import mesocircuit as mc  # noqa: E402
from mesocircuit.core.errors import InputError  # noqa: E402
from mesocircuit.io.plant_files import load_plant_file, save_plant_npz  # noqa: E402

DT = 0.1


def mass_spring_chain(masses: int = 4, k: float = 1.0, c: float = 0.2):
    """(A, B, state_node): masses on a line joined by springs k, dampers c on each mass, a force per mass;
    states (position, velocity) per mass, so two states per node."""
    n = 2 * masses
    A, B = np.zeros((n, n)), np.zeros((n, masses))
    for i in range(masses):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i + 1] = -c
        for j in (i - 1, i + 1):
            if 0 <= j < masses:
                A[2 * i + 1, 2 * i] -= k
                A[2 * i + 1, 2 * j] += k
        B[2 * i + 1, i] = 1.0
    return A, B, np.repeat(np.arange(masses), 2)


def _zoh_by_expm(A, B, dt):
    """Van Loan: exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]] (independent of scipy's cont2discrete)."""
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A, B
    E = scipy.linalg.expm(big * dt)
    return E[:n, :n], E[:n, n:]


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def test_continuous_statespace_is_sampled_as_control_c2d():
    A, B, nodes = mass_spring_chain()
    sys_c = control.ss(A, B, np.eye(A.shape[0]), 0)
    plant = mc.from_statespace(sys_c, state_node=nodes, dt=DT)
    ref = control.c2d(sys_c, DT, "zoh")
    assert _rel(plant.A.toarray(), ref.A) < 1e-12 and _rel(plant.B.toarray(), ref.B) < 1e-12
    Ad, Bd = _zoh_by_expm(A, B, DT)
    assert _rel(plant.A.toarray(), Ad) < 1e-12 and _rel(plant.B.toarray(), Bd) < 1e-12
    assert plant.dt == DT and "zero-order hold" in plant.discretization and f"dt = {DT:g}" in plant.discretization
    # the network is the physical one (springs between neighbours), not exp(A dt)'s fill-in
    assert sorted(plant.topology.edges) == [(0, 1), (1, 2), (2, 3)]
    assert plant.actuator_node.tolist() == [0, 1, 2, 3]


def test_double_integrator_file_with_dt_zero_is_sampled(tmp_path):
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    path = tmp_path / "di.npz"
    save_plant_npz(path, A, B, state_node=[0, 0], dt=0.0)
    plant = load_plant_file(path, dt=0.5)
    ref = control.c2d(control.ss(A, B, np.eye(2), 0), 0.5, "zoh")
    assert _rel(plant.A.toarray(), ref.A) < 1e-12 and _rel(plant.B.toarray(), ref.B) < 1e-12
    assert plant.dt == 0.5


def test_without_dt_a_continuous_plant_is_still_refused_with_the_hint(tmp_path):
    A, B, nodes = mass_spring_chain()
    with pytest.raises(InputError, match=r"from_statespace\(sys, dt=\.\.\.\)"):
        mc.from_statespace(control.ss(A, B, np.eye(8), 0), state_node=nodes)
    path = tmp_path / "msd.npz"
    save_plant_npz(path, A, B, state_node=nodes, dt=0.0)
    with pytest.raises(InputError, match="--dt"):
        load_plant_file(path)
    # a dt with nothing to discretize is refused too: a discrete system, a file without dt = 0
    with pytest.raises(InputError, match="already discrete-time"):
        mc.from_statespace(control.ss(A, B, np.eye(8), 0, 0.2), state_node=nodes, dt=DT)
    save_plant_npz(tmp_path / "nodt.npz", np.eye(2) * 0.5, np.eye(2))
    with pytest.raises(InputError, match="does not declare continuous time"):
        load_plant_file(tmp_path / "nodt.npz", dt=DT)


def _compiled(plant):
    maps = mc.synthesize(plant, mc.SynthesisProblem(horizon=10), mc.RunSettings(quiet=True))
    return mc.compile_maps(maps)


def test_to_statespace_keeps_the_plants_sampling_time():
    A, B, nodes = mass_spring_chain(3)
    sampled = mc.from_statespace(control.ss(A, B, np.eye(6), 0), state_node=nodes, dt=DT)
    assert mc.to_statespace(_compiled(sampled)).dt == DT
    discrete = control.c2d(control.ss(A, B, np.eye(6), 0), 0.05, "zoh")
    plant = mc.from_statespace(discrete, state_node=nodes, actuator_node=[0, 1, 2])   # exp(A dt) B spreads
    assert plant.dt == 0.05
    compiled = _compiled(plant)
    K = mc.to_statespace(compiled)
    assert K.dt == 0.05
    # the round trip closes the loop in python-control at that sampling time (no dt mismatch)
    loop = control.feedback(discrete, K, sign=+1)
    assert loop.dt == 0.05
    assert mc.to_statespace(compiled, dt=0.5).dt == 0.5       # an explicit dt still wins
    assert mc.to_statespace(_compiled(mc.ring(6))).dt is True  # no sampling time stated: unspecified


def mesocircuit(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mesocircuit", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_cli_discretizes_with_dt_and_the_report_says_how(tmp_path):
    A, B, nodes = mass_spring_chain()
    save_plant_npz(tmp_path / "msd.npz", A, B, state_node=nodes, dt=0.0)
    proc = mesocircuit("compile", "--plant", "matrices", "--matrices", "msd.npz", "--horizon", "10", "--quiet",
                       cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--dt" in proc.stderr
    proc = mesocircuit("compile", "--plant", "matrices", "--matrices", "msd.npz", "--dt", DT, "--horizon", "10",
                       "--json", "r.json", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "discretized: zero-order hold" in proc.stdout and f"dt = {DT:g}" in proc.stdout
    record = json.loads((tmp_path / "r.json").read_text())["plant"]["discretization"]
    assert record["method"] == "zoh" and record["dt"] == DT
    # the discretized plant is the one simulated: the recorded x obeys x(t+1) = Ad x + Bd u + w
    proc = mesocircuit("simulate", "--plant", "matrices", "--matrices", "msd.npz", "--dt", DT, "--horizon", "10",
                       "--at", "1", "--disturbance", "step", "--steps", "15", "--csv", "s.csv", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "plant discretized: zero-order hold" in proc.stdout
    table = np.loadtxt(tmp_path / "s.csv", delimiter=",", skiprows=1)
    x, u = table[:, 1:9], table[:, 9:13]
    ref = control.c2d(control.ss(A, B, np.eye(8), 0), DT, "zoh")
    w = np.zeros(8)
    w[nodes == 1] = 1.0
    np.testing.assert_allclose(x[1:], x[:-1] @ ref.A.T + u[:-1] @ ref.B.T + w, rtol=1e-9, atol=1e-12)
