"""The column-wise solver: the same optimum as the monolithic cvxpy/Clarabel solve, and the same bits
whether columns run serially, in joblib workers or on a Dask cluster."""

import numpy as np
import pytest

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, from_graph, grid, ring, synthesize


def _max_difference(a, b) -> float:
    return max(float(np.abs((x - y).toarray()).max(initial=0.0)) for x, y in zip(a, b))


def _assert_same_optimum(columnwise, monolithic, tol=1e-6):
    assert columnwise.solver == "columnwise" and monolithic.solver == "cvxpy-clarabel"
    assert abs(columnwise.h2_cost - monolithic.h2_cost) <= tol * monolithic.h2_cost
    assert _max_difference(columnwise.R, monolithic.R) <= tol
    assert _max_difference(columnwise.M, monolithic.M) <= tol


@pytest.mark.parametrize("plant, problem", [
    pytest.param(ring(), SynthesisProblem(locality=2, comm_speed=1, horizon=20, input_weight=1e-6), id="paper-ring"),
    pytest.param(ring(64), SynthesisProblem(locality=2, comm_speed=1, horizon=20, input_weight=1e-6), id="ring64"),
    # grid(4, 4) with every other node actuated is infeasible at d = 2 (see below); fully actuated it is not
    pytest.param(grid(4, 4, actuated="all"), SynthesisProblem(locality=2, comm_speed=1, horizon=20, input_weight=1.0),
                 id="grid4x4"),
    pytest.param(ring(), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=15), id="mdesign"),
    pytest.param(ring(actuated="all"), SynthesisProblem(locality=2, comm_speed=1, fir=True, horizon=10,
                                                        input_weight=1.0), id="fir"),
])
def test_columnwise_and_monolithic_find_the_same_optimum(plant, problem, check_maps):
    columnwise = check_maps(synthesize(plant, problem, RunSettings(solver="columnwise", n_jobs=1)))
    monolithic = check_maps(synthesize(plant, problem, RunSettings(solver="cvxpy")))
    _assert_same_optimum(columnwise, monolithic)


def test_both_solvers_agree_that_a_sparsely_actuated_grid_is_infeasible_at_d2():
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=10)
    for solver in ("columnwise", "cvxpy"):
        with pytest.raises(InfeasibleError, match="locality"):
            synthesize(grid(4, 4), problem, RunSettings(solver=solver))


# ---------------------------------------------------------------- serial, joblib and Dask: same bits

@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None)
    try:
        yield cluster
    finally:
        cluster.close()


def _assert_bitwise_equal(a, b):
    assert len(a.R) == len(b.R) and len(a.M) == len(b.M)
    for x, y in zip(a.R + a.M, b.R + b.M):
        assert np.array_equal(x.indptr, y.indptr)
        assert np.array_equal(x.indices, y.indices)
        assert np.array_equal(x.data, y.data)
    assert a.h2_cost == b.h2_cost


def test_serial_joblib_and_dask_give_bitwise_identical_maps(dask_cluster, check_maps):
    plant = ring(64)
    # every column solved on its own, so that the work really is spread over the workers
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    settings = RunSettings(lqr_reference=False, share_identical=False)
    serial = check_maps(synthesize(plant, problem, settings.replace(n_jobs=1)))
    pooled = check_maps(synthesize(plant, problem, settings.replace(n_jobs=2)))
    clustered = check_maps(synthesize(plant, problem, settings.replace(scheduler=dask_cluster.scheduler_address)))
    assert serial.backend == "serial"
    assert pooled.backend == "joblib[2]"
    assert clustered.backend == "dask"
    _assert_bitwise_equal(serial, pooled)
    _assert_bitwise_equal(serial, clustered)


def test_infeasible_columns_in_workers_still_raise_infeasible_error(dask_cluster):
    # the worker's exception must survive pickling back to the parent process
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=10)
    plant = grid(8, 8)  # every other node actuated: infeasible at d = 2
    for parallel in (dict(n_jobs=2), dict(scheduler=dask_cluster.scheduler_address)):
        with pytest.raises(InfeasibleError, match="locality"):
            synthesize(plant, problem, RunSettings(lqr_reference=False, **parallel))


def test_identical_neighbourhoods_share_one_solve_exactly(check_maps):
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    settings = RunSettings(lqr_reference=False)
    counts = {}
    for n in (16, 64, 256):
        shared = check_maps(synthesize(ring(n), problem, settings))
        counts[n] = int(shared.notes[0].split(": ")[1].split(" ")[0])
        alone = synthesize(ring(n), problem, settings.replace(share_identical=False))
        for a, b in zip(shared.R + shared.M, alone.R + alone.M):
            assert np.array_equal(a.indices, b.indices) and np.array_equal(a.indptr, b.indptr)
            assert np.abs(a.data - b.data).max(initial=0.0) <= 1e-12
        assert shared.h2_cost == pytest.approx(alone.h2_cost, rel=1e-13)
    # a homogeneous ring has a fixed number of distinct local problems, whatever its size
    assert counts[16] == counts[64] == counts[256] < 16


def test_heterogeneous_weights_solve_every_column(check_maps):
    import networkx as nx

    rng = np.random.default_rng(3)
    graph = nx.cycle_graph(24)
    for u, v in graph.edges:
        graph[u][v]["weight"] = float(rng.uniform(0.3, 0.7))
    plant = from_graph(graph, actuated="even", self_weight=0.6)
    maps = check_maps(synthesize(plant, SynthesisProblem(locality=2, comm_speed=1, horizon=10)))
    assert maps.notes[0].startswith("column-wise: 24 distinct local problem(s)")


def test_a_jittered_ring_gives_bitwise_identical_maps_serially_and_on_a_dask_cluster(dask_cluster, check_maps):
    # batched solves: the batches do not depend on the backend, so neither do the bits
    plant = ring(300, jitter=0.1, seed=1)
    settings = RunSettings(lqr_reference=False)
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    serial = check_maps(synthesize(plant, problem, settings.replace(n_jobs=1)))
    clustered = check_maps(synthesize(plant, problem, settings.replace(scheduler=dask_cluster.scheduler_address)))
    assert clustered.backend == "dask" and serial.notes[0].startswith("column-wise: 300 distinct")
    _assert_bitwise_equal(serial, clustered)
