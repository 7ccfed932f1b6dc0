"""Sensing delay s (DESIGN.md section 3) on the paper's ring: a node's own states reach its
controller s steps late, so M(k)[p, j] may be nonzero only once k - 1 >= s + lambda(hop)."""

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, comm_latency, ring, synthesize

# the paper's ring problem (DESIGN.md section 3); d varies below
PAPER = dict(method="sls", locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False, state_weight=1.0,
             input_weight=1e-6)


def assert_valid_maps(maps):
    """Feasible to 1e-8, and no R or M entry outside its support (which includes the sensing rule)."""
    assert maps.feasibility_residual.max() <= 1e-8
    for k in range(maps.problem.T + 1):
        for mat, support in ((maps.R[k], maps.support_R(k)), (maps.M[k], maps.support_M(k))):
            outside = sp.csr_array(mat) - sp.csr_array(mat).multiply(sp.csr_array(support).astype(float))
            assert np.count_nonzero(sp.csr_array(outside).data) == 0, f"entries outside the support at k = {k}"
    return maps

DIAMETER = 4  # the 8-ring's diameter: d = 4 lets every node reach every other


def _maps(s, d=DIAMETER, settings=None, **changes):
    return synthesize(ring(), SynthesisProblem(**{**PAPER, "locality": d, "sense_delay": s, **changes}), settings)


@pytest.fixture(scope="module")
def by_delay():
    return {s: assert_valid_maps(_maps(s)) for s in (0, 1, 2)}


def _hop_of_actuators(maps):
    """hop(node(p), node(j)) for every actuator p and state j, from networkx (not the library's table)."""
    plant = maps.plant
    dist = dict(nx.all_pairs_shortest_path_length(plant.topology))
    return np.array([[dist[int(a)][int(v)] for v in plant.state_node] for a in plant.actuator_node])


def test_sensing_delay_zeroes_the_early_elements_of_M(by_delay):
    for s in (1, 2):
        maps = by_delay[s]
        for k in range(1, s + 1):
            assert maps.M[k].nnz == 0 or np.abs(maps.M[k].data).max() == 0.0, f"M({k}) is not zero for s = {s}"
        assert np.abs(maps.M[s + 1].data).max() > 0  # the first element that may act does


def test_every_nonzero_M_entry_waits_for_its_delta_hat(by_delay):
    for s, maps in by_delay.items():
        hops = _hop_of_actuators(maps)
        lam = comm_latency(hops, maps.problem.comm_speed, maps.problem.act_delay)
        for k in range(maps.problem.T + 1):
            rows, cols = maps.M[k].nonzero()
            assert np.all(k - 1 >= s + lam[rows, cols]), f"M({k}) reads delta-hat before it arrives (s = {s})"


def test_cost_rises_steeply_with_the_sensing_delay(by_delay):
    cost = [by_delay[s].h2_cost for s in (0, 1, 2)]
    assert cost[0] < cost[1] < cost[2]
    assert cost[2] - cost[1] > cost[1] - cost[0]  # each step of delay costs more than the last


def test_cvxpy_agrees_with_columnwise_under_sensing_delay():
    for s in (1, 2):
        # T = 10: the agreement is the point, not the horizon (at T = 20 the monolithic solves take ~15 s)
        columnwise, mono = _maps(s, horizon=10), _maps(s, horizon=10, settings=RunSettings(solver="cvxpy"))
        assert abs(mono.h2_cost - columnwise.h2_cost) <= 1e-6 * max(1.0, columnwise.h2_cost)
        for k in range(1, s + 1):
            assert np.abs(mono.M[k].data).max(initial=0.0) == 0.0


def test_too_much_sensing_delay_is_infeasible_and_blamed():
    assert_valid_maps(_maps(0, d=2))  # the paper's problem is feasible without it
    with pytest.raises(InfeasibleError, match="sensing delay s = 1") as info:
        _maps(1, d=2)
    assert "--sense-delay 0" in info.value.remedy


def test_mdesign_sensing_delay_starts_at_s_plus_latency():
    maps = synthesize(ring(), SynthesisProblem(**{**PAPER, "method": "mdesign", "locality": DIAMETER,
                                                  "sense_delay": 1}))
    assert_valid_maps(maps)
    assert maps.M[0].nnz == 0 or np.abs(maps.M[0].data).max() == 0.0
    assert np.abs(maps.M[1].data).max() > 0  # M-Design reads w(t - k): k >= s is soon enough at the own node
    lam = comm_latency(_hop_of_actuators(maps), maps.problem.comm_speed, 0)
    for k in range(maps.problem.T + 1):
        rows, cols = maps.M[k].nonzero()
        assert np.all(k >= 1 + lam[rows, cols])


@pytest.mark.parametrize("bad, error", [(-1, InputError), (1.5, InputError), (True, TypeError), ("2", TypeError)])
def test_sense_delay_must_be_a_nonnegative_integer(bad, error):
    # a number that is negative or not whole is a wrong value; a bool or text is a wrong type
    with pytest.raises(error, match="sense_delay"):
        SynthesisProblem(sense_delay=bad)


def test_command_line_exits_3_naming_the_sensing_delay(capsys, tmp_path):
    from mesocircuit.cli import main

    out = tmp_path / "r.json"
    code = main(["compile", "--quiet", "--plant", "ring", "--locality", "2", "--comm-speed", "1", "--sense-delay", "1",
                 "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 3
    assert "the sensing delay s = 1 makes the problem infeasible" in err.splitlines()[0]
    assert not out.exists()


def test_spec_key_sense_delay_reaches_the_problem_and_the_report():
    from mesocircuit.pipeline import run
    from mesocircuit.spec import parse_spec

    spec = parse_spec('[plant]\nkind = "ring"\n\n[synthesis]\nlocality = 4\ncomm_speed = 1\nhorizon = 10\n'
                      'sense_delay = 2\n')
    assert spec.problem.sense_delay == 2
    assert run(spec).report["problem"]["sense_delay"] == 2


# ---------------------------------------------------------------- in the compiled graph

def _compiled(maps):
    from mesocircuit.analysis import analyze
    from mesocircuit.realizations.compile import compile_maps

    compiled = compile_maps(maps)
    return compiled, analyze(compiled.graph, compiled.maps)


def test_each_sensor_reaches_its_delta_hat_through_a_latency_s_element(by_delay):
    from mesocircuit.graph import BlockKind, Role

    for s in (1, 2):
        graph = _compiled(by_delay[s])[0].graph
        sense = np.flatnonzero(graph.kind == BlockKind.SENSE)   # sensing is its own kind, no link
        assert sense.size == graph.n_states and np.all(graph.value[sense] == s)
        into = {int(graph.dst[e]): int(graph.src[e]) for e in range(graph.n_edges)}
        for b in sense:  # sensor -> sensing element -> delta-hat summer, all at the state's node
            assert graph.kind[into[int(b)]] == BlockKind.SENSOR
            out = graph.dst[graph.src == b]
            assert out.size == 1 and graph.role[out[0]] == Role.DELTA and graph.node[out[0]] == graph.node[b]
        gains = np.flatnonzero((graph.kind == BlockKind.GAIN) & (graph.role == Role.M_GAIN))
        # delta-hat runs s steps behind real time: M(k) reads it at lag k - 1 - s
        assert np.array_equal(graph.lag[gains], graph.k[gains] - 1 - s)


def test_memory_grows_and_the_realization_and_causality_checks_pass(by_delay):
    totals = []
    for s in (0, 1, 2):
        _, report = _compiled(by_delay[s])
        assert report.causality.ok, report.causality
        assert report.realization.max_error <= 1e-9
        totals.append(report.memory.total)
    assert totals[0] < totals[1] < totals[2]


def test_mdesign_with_one_step_of_sensing_is_the_strictly_causal_design():
    # DESIGN.md section 3: strictly causal M-Design (M(0) = 0) is the SLS optimization; s = 1 forces M(0) = 0
    base = {**PAPER, "locality": DIAMETER}
    late = synthesize(ring(), SynthesisProblem(**{**base, "method": "mdesign", "sense_delay": 1}))
    sls = synthesize(ring(), SynthesisProblem(**base))
    assert late.h2_cost == pytest.approx(sls.h2_cost, rel=1e-9)
    _, report = _compiled(late)
    assert report.causality.ok and report.realization.max_error <= 1e-9


def test_graph_json_round_trip_keeps_the_sensing_elements(by_delay):
    from mesocircuit.analysis import analyze
    from mesocircuit.graph import BlockKind
    from mesocircuit.graph.export_json import graph_from_json, graph_to_json

    compiled, report = _compiled(by_delay[2])
    back = graph_from_json(graph_to_json(compiled.graph))
    assert np.count_nonzero(back.kind == BlockKind.SENSE) == back.n_states
    again = analyze(back)
    assert again.causality.ok and again.memory.total == report.memory.total
    # the file says which sensing delay the graph was compiled for, and reads it back
    document = graph_to_json(compiled.graph)
    assert document["meta"]["sense_delay"] == 2
    assert back.provenance.sense_delay == 2 == compiled.graph.provenance.sense_delay


def test_lqr_says_the_sensing_delay_does_not_apply_to_it():
    plain = synthesize(ring(), SynthesisProblem(method="lqr", horizon=10))
    late = synthesize(ring(), SynthesisProblem(method="lqr", horizon=10, sense_delay=2))
    assert plain.notes == ()
    assert any("sensing delay s = 2 does not apply" in note for note in late.notes)
    # the gain is the same undelayed LQR gain either way
    assert np.allclose(late.K, plain.K)
