"""Every parameter is bounded, and data files cannot pick a network endpoint (issue 21):

- a Dask scheduler comes only from --scheduler or MESOCIRCUIT_SCHEDULER, never from a spec file;
- a and s are at most the horizon T, a huge locality is refused (not an internal error), a crawling or
  racing comm_speed neither overflows nor crashes, worker processes never outnumber cores or tasks;
- ill-scaled data (spectral radius, weights, edge weights, plant matrices) is refused as bad input naming
  the value and the safe range, instead of being called infeasible.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InputError, SpecError
from mesocircuit.spec import SCHEMA, parse_spec, spec_from_options
from mesocircuit.spec.schema import SCHEDULER_ENV as SCHEMA_SCHEDULER_ENV
from mesocircuit.spec.values import Address
from mesocircuit.synthesis import RunSettings, SynthesisProblem
from mesocircuit.synthesis import problem as problem_module
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.hops import hop_table
from mesocircuit.synthesis.problem import MAX_HOPS, SCHEDULER_ENV, comm_latency, worker_count
from mesocircuit.synthesis.scale import ENTRY_MAX, GROWTH_MAX, WEIGHT_RANGE, check_growth, max_horizon_for

HANG_GUARD_S = 60  # the old code hung on some of these; a refusal takes a couple of seconds


def _cli(*args, env=None):
    import os

    environ = dict(os.environ)
    environ.pop(SCHEDULER_ENV, None)
    environ.update(env or {})
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=HANG_GUARD_S, env=environ)


def _refused(proc, *words):
    """Exit 2 with one line naming every word, and no raw NumPy warning."""
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, err[-800:])
    assert len(err.splitlines()) == 1, err
    assert "Warning" not in err and "internal error" not in err, err
    for word in words:
        assert word in err, (word, err)
    return err


# ---------------------------------------------------------------- the scheduler: never from a file

SPEC_WITH_SCHEDULER = """\
[plant]
kind = "ring"

[synthesis]
horizon = 5
scheduler = "tcp://203.0.113.7:8786"
"""


def test_a_spec_file_cannot_name_a_scheduler(tmp_path):
    with pytest.raises(SpecError) as info:
        parse_spec(SPEC_WITH_SCHEDULER)
    assert info.value.key == "synthesis.scheduler" and info.value.line == 6
    assert "--scheduler" in str(info.value) and SCHEDULER_ENV in str(info.value)
    path = tmp_path / "s.toml"
    path.write_text(SPEC_WITH_SCHEDULER)
    # refused before any connection is tried, even when the command line also names one
    _refused(_cli("compile", path, "--scheduler", "tcp://127.0.0.1:1"), "synthesis.scheduler", "--scheduler",
             SCHEDULER_ENV, "unpickles")


def test_the_scheduler_comes_from_the_flag_or_the_environment(monkeypatch):
    from mesocircuit.cli_parser import build_parser
    from mesocircuit.spec.flags import spec_from_args

    def settings(*flags):
        return spec_from_args(build_parser().parse_args(["compile", "--plant", "ring", *flags]), "compile",
                              None).settings

    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    assert settings().scheduler is None
    assert settings("--scheduler", "tcp://10.0.0.1:8786").scheduler == "tcp://10.0.0.1:8786"
    monkeypatch.setenv(SCHEDULER_ENV, "tcp://10.0.0.2:8786")
    assert settings().scheduler == "tcp://10.0.0.2:8786"
    assert settings("--scheduler", "tcp://10.0.0.1:8786").scheduler == "tcp://10.0.0.1:8786"  # the flag wins
    monkeypatch.setenv(SCHEDULER_ENV, "localhost")  # a bad value is blamed on the variable
    with pytest.raises(SpecError) as info:
        settings()
    assert info.value.key == "synthesis.scheduler" and SCHEDULER_ENV in str(info.value)


def test_no_key_a_file_may_set_picks_a_network_endpoint():
    assert SCHEMA_SCHEDULER_ENV == SCHEDULER_ENV
    endpoints = [k for k in SCHEMA if isinstance(k.type, Address) or "scheduler" in k.name]
    assert endpoints and all(not k.in_files and k.env for k in endpoints)
    # Python code may still name one (code is not data), and a spec built from Python values keeps it
    spec = spec_from_options(horizon=5, scheduler="tcp://127.0.0.1:8786")
    assert spec.settings.scheduler == "tcp://127.0.0.1:8786"
    assert spec.with_values({"horizon": "6"}).settings.scheduler == "tcp://127.0.0.1:8786"


# ---------------------------------------------------------------- delays, locality, comm speed

@pytest.mark.parametrize("flag,key", [("--act-delay", "synthesis.act_delay"), ("--sense-delay", "synthesis.sense_delay")])
def test_a_delay_beyond_the_horizon_is_refused_at_once(flag, key):
    err = _refused(_cli("compile", "--plant", "ring", flag, 1_000_000_000), key, "T = 20",
                   "<= T")
    assert "1000000000" in err


def test_a_delay_is_checked_against_the_horizon_the_spec_ends_up_with():
    # a = 25 is fine with T = 30 (the default T = 20 alone would refuse it) ...
    spec = parse_spec('[plant]\nkind = "ring"\n[synthesis]\nhorizon = 30\nact_delay = 25\nsense_delay = 30\n')
    assert spec.problem.act_delay == 25 and spec.problem.sense_delay == 30
    # ... and a horizon lowered later is blamed on the delay it no longer covers, at its line
    with pytest.raises(SpecError) as info:
        spec.with_values({"horizon": "10"})
    assert info.value.key == "synthesis.act_delay" and "T = 10" in str(info.value)
    assert SynthesisProblem(horizon=4, act_delay=4, sense_delay=4).T == 4  # a = s = T is allowed
    with pytest.raises(InputError, match="sense_delay"):
        SynthesisProblem(horizon=4, sense_delay=5)


def test_a_huge_locality_is_refused_and_the_largest_one_acts_as_none():
    _refused(_cli("compile", "--plant", "ring", "--locality", 2**63 - 1), "synthesis.locality", f"{MAX_HOPS:,}",
             '"none"')
    topo = nx.cycle_graph(9)
    for radius in (MAX_HOPS, 10**30, float("inf")):  # no loop of that length, no float of a huge int
        assert (hop_table(topo, radius) != hop_table(topo, None)).nnz == 0
    plant = ring(8)
    widest = spec_from_options(horizon=6, locality=MAX_HOPS, quiet=True)
    unbounded = spec_from_options(horizon=6, locality="none", quiet=True)
    from mesocircuit.synthesis import synthesize

    R1 = synthesize(plant, widest.problem, widest.settings).R
    R0 = synthesize(plant, unbounded.problem, unbounded.settings).R
    scale = max(abs(R0[k]).max() for k in range(len(R0)))
    assert max(abs(R1[k] - R0[k]).max() for k in range(len(R0))) <= 1e-9 * scale


def test_extreme_comm_speeds_neither_overflow_nor_crash():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a raw overflow warning fails the test
        latency = comm_latency(np.array([0, 1, 5]), 1e-300, act_delay=2)
    assert latency[0] == 0 and latency[1:].min() > 32767  # beyond every horizon: never delivers in time
    assert comm_latency(np.array([1, 5]), 1e300, act_delay=0).tolist() == [0, 0]  # as fast as instantaneous
    proc = _cli("compile", "--plant", "ring", "--comm-speed", "1e300", "--horizon", "5", "--quiet")
    assert proc.returncode == 0, proc.stderr[-800:]


# ---------------------------------------------------------------- worker processes

def test_workers_never_outnumber_the_cores_or_the_tasks(monkeypatch):
    monkeypatch.setattr(problem_module, "available_cores", lambda: 3)
    assert worker_count(5000, 100) == (3, "n_jobs = 5000 lowered to 3 worker process(es): this machine has "
                                          "3 core(s)")
    workers, note = worker_count(5000, 2)
    assert workers == 2 and "only 2 task(s)" in note
    assert worker_count(-1, 100) == (3, "") and worker_count(None, 100) == (1, "") and worker_count(2, 100) == (2, "")


def _recording_map(seen: list):
    """workers.parallel_map stand-in: records the number of workers, runs the tasks in this process."""
    def run(func, tasks, workers, on_result=None):
        seen.append(workers)
        return [func(*task) for task in tasks]
    return run


def test_n_jobs_5000_starts_no_more_processes_than_cores_and_says_so(monkeypatch):
    import mesocircuit.core.workers
    from mesocircuit.synthesis import synthesize

    seen = []
    monkeypatch.setattr(problem_module, "available_cores", lambda: 3)
    monkeypatch.setattr(mesocircuit.core.workers, "parallel_map", _recording_map(seen))
    monkeypatch.setattr("mesocircuit.synthesis.batched._MAX_BATCH", 16)  # 64 columns: 4 batches to share out
    # 64 distinct columns (jittered)
    spec = spec_from_options(nodes=64, jitter=0.2, seed=1, actuated="all", horizon=4, locality=2, quiet=True,
                             lqr_reference=False)
    maps = synthesize(spec.plant, spec.problem, RunSettings(n_jobs=5000, solver="columnwise"))
    assert seen == [3]
    assert any("n_jobs = 5000 lowered to 3" in note for note in maps.notes), maps.notes


def test_sweep_workers_are_bounded_by_the_points(monkeypatch):
    import mesocircuit.core.workers
    from mesocircuit.experiments.sweeps import sweep

    seen = []

    def recording_map(func, tasks, workers, on_result=None):
        seen.append(workers)
        return [func(*task) for task in tasks]

    monkeypatch.setattr(mesocircuit.core.workers, "parallel_map", recording_map)
    result = sweep(spec_from_options(horizon=4, quiet=True, lqr_reference=False), {"locality": ["1", "2"]},
                   workers=24, progress=False)
    assert len(result.rows) == 2 and seen == [2]


# ---------------------------------------------------------------- ill-scaled data: refused, not "infeasible"

_LOW, _HIGH = WEIGHT_RANGE
ILL_SCALED = {  # the issue's four examples: flags, the key to blame, what the message must show
    "spectral radius 1e8": (["--spectral-radius", "1e8"], ["plant.spectral_radius", "1e+08", f"{ENTRY_MAX:g}"]),
    "Q = 1e300": (["--state-weight", "1e300"], ["synthesis.state_weight", "1e+300", f"[{_LOW:g}, {_HIGH:g}]"]),
    "R_u = 1e-320": (["--input-weight", "1e-320"], ["synthesis.input_weight", "1e-320", f"[{_LOW:g}, {_HIGH:g}]"]),
    "edge weight 1e200": (["--plant", "graph", "--edges", "0-1:1e200,1-2"], ["plant.edges", "1e+200",
                                                                            f"{ENTRY_MAX:g}"]),
}


@pytest.mark.parametrize("case", ILL_SCALED)
def test_the_issues_ill_scaled_examples_are_refused_with_the_safe_range(case):
    flags, words = ILL_SCALED[case]
    _refused(_cli("compile", "--plant", "ring", *flags), *words)


def test_an_ill_scaled_edge_file_is_refused_at_its_key(tmp_path):
    edges = tmp_path / "e.csv"
    edges.write_text("source,target,weight\n0,1,1e200\n1,2,1\n")
    _refused(_cli("compile", "--plant", "graph", "--edges-file", edges), "plant.edges_file", "1e+200",
             f"{ENTRY_MAX:g}")


def test_plant_matrices_outside_the_safe_range_are_refused(tmp_path):
    from mesocircuit.io.plant_matrices import plant_from_matrices

    A, B = np.eye(3) * 0.5, np.eye(3)
    plant_from_matrices(A, B)  # in range
    big = A.copy()
    big[0, 1] = 1e200
    with pytest.raises(InputError, match=r"A\[0, 1\] = 1e\+200.*1e\+06"):
        plant_from_matrices(big, B)
    weak = B.copy()
    weak[2, 2] = 1e-320
    with pytest.raises(InputError, match=r"actuator 2 .*1e-12"):
        plant_from_matrices(A, weak)
    path = tmp_path / "p.npz"
    np.savez(path, A=big, B=B)
    _refused(_cli("compile", "--plant", "matrices", "--matrices", path), "plant.file", "A[0, 1]", "1e+06")


def test_weight_matrices_outside_the_safe_range_are_refused():
    diagonal = [1.0] * 7 + [1e300]
    with pytest.raises(SpecError) as info:
        spec_from_options(state_weight=diagonal)
    assert info.value.key == "synthesis.state_weight" and "1e+300" in str(info.value)
    assert spec_from_options(state_weight=[0.0] * 7 + [1.0]).problem is not None  # a zero weight is no scale
    rounded = np.eye(8) + 1e-17 * (np.ones((8, 8)) - np.eye(8))  # round-off off the diagonal is harmless
    assert spec_from_options(state_weight=rounded.tolist()).problem is not None
    with pytest.raises(InputError, match="1e-13"):
        SynthesisProblem(input_weight=np.diag([1.0, 1e-13]))


def test_a_horizon_that_would_overflow_the_response_is_refused():
    a = 2.5
    longest = max_horizon_for(a)
    assert a ** longest <= GROWTH_MAX < a ** (longest + 1)
    spec = spec_from_options(spectral_radius=a, horizon=longest, lqr_reference=False)
    assert spec.problem.T == longest
    with pytest.raises(SpecError) as info:
        spec.with_values({"horizon": str(longest + 1)})
    assert info.value.key == "synthesis.horizon" and f"T <= {longest}" in str(info.value)
    check_growth(sp.csr_array(np.eye(4) * 0.9), 10**6)  # a stable plant: any horizon
    # the norm bound only screens: a nilpotent A with a large norm has spectral radius 0
    nilpotent = sp.csr_array(np.diag([1e5, 1e5, 1e5], k=1))
    check_growth(nilpotent, 1000)
