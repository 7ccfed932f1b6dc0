"""The size guard: a problem whose synthesis or compiled graph would not fit is refused up front with
SizeError (the estimate, and how to shrink it), the CLI exits 2 for it without synthesizing, and the
estimate is an upper bound on the graph actually compiled."""

from __future__ import annotations


import networkx as nx
import pytest

import mesocircuit.realizations.size as size_module
import mesocircuit.synthesis as synthesis_package  # compile_spec looks synthesize up here, at each call
from mesocircuit.cli import main
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.size import check_size, estimate_size
from mesocircuit.core.errors import SizeError
from mesocircuit.synthesis import SynthesisProblem, chain, from_graph, grid, ring, synthesize


def test_huge_ring_without_locality_is_refused_with_the_estimate_and_remedies():
    plant = ring(200000)
    with pytest.raises(SizeError) as info:
        check_size(plant, SynthesisProblem())
    text = str(info.value)
    assert "blocks" in text and "edges" in text and "GiB" in text
    assert "locality" in text and "horizon" in text


def test_a_small_limit_refuses_even_a_small_problem():
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    est = check_size(ring(8), problem)                       # fits this machine
    with pytest.raises(SizeError) as info:
        check_size(ring(8), problem, limit=est.solve_bytes // 2)
    text = str(info.value)
    assert f"{est.blocks:,}" in text and f"{est.edges:,}" in text
    assert "lower the locality (now 2)" in text and "T = 20" in text
    assert f"{est.solve_bytes / 2**30:.2f} GiB" in text      # what synthesis alone needs


def test_a_graph_bound_above_memory_does_not_refuse_synthesis_that_fits():
    # every support entry kept would not fit, but synthesis does: the graph is checked at compile time
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    est = estimate_size(ring(8), problem)
    assert est.solve_bytes < est.bytes
    check_size(ring(8), problem, limit=(est.solve_bytes + est.bytes) // 2)


def test_compile_refuses_a_graph_that_does_not_fit_before_building_it(monkeypatch):
    maps = synthesize(ring(8), SynthesisProblem(locality=2, comm_speed=1, horizon=20))
    full = compile_maps(maps)                                # the graph that fits
    elements = full.graph.n_blocks + full.graph.n_edges
    # just too little memory for this graph (the estimate is exact in blocks and edges)
    monkeypatch.setattr(size_module, "available_memory", lambda: size_module._GRAPH_ELEMENT_BYTES * elements - 1)
    with pytest.raises(SizeError) as info:
        compile_maps(maps)
    text = str(info.value)
    assert f"{full.gains_kept:,} of {full.gains_kept + full.gains_dropped:,} gains" in text
    assert f"~{full.graph.n_blocks:,} blocks" in text and f"~{full.graph.n_edges:,} edges" in text
    assert "--tol" in text and "lower the locality (now 2)" in text
    # the remedy it names works: a higher tolerance keeps fewer gains, and that graph fits
    lean = compile_maps(maps, tol=1e-3)
    assert lean.gains_kept < full.gains_kept
    assert lean.graph.n_blocks + lean.graph.n_edges < elements


@pytest.mark.parametrize("horizon", [40000, 10**9, 10**400])
def test_horizons_beyond_the_ir_are_refused_at_once(horizon):
    with pytest.raises(SizeError, match="horizon"):
        check_size(ring(8), SynthesisProblem(horizon=horizon, locality=1))


def test_the_synthesis_working_memory_counts():
    # a tiny graph, but each column's dense KKT system is (T (states + inputs))^2: ~10 GiB at T = 3000
    est = estimate_size(ring(3), SynthesisProblem(horizon=3000, locality=1))
    assert est.synthesis_bytes > 4 * 2**30
    with pytest.raises(SizeError, match="synthesis of one column"):
        check_size(ring(3), SynthesisProblem(horizon=3000, locality=1), limit=2 * 2**30)


@pytest.mark.parametrize("problem", [SynthesisProblem(act_delay=20, locality=1),  # a <= T; beyond: refused
                                     SynthesisProblem(locality=2**31 - 1),  # the largest locality allowed
                                     SynthesisProblem(comm_speed=1e308, locality=2)])
def test_absurd_delays_and_localities_do_not_break_the_estimate(problem):
    est = estimate_size(ring(8), problem)
    assert est.blocks > 0 and est.bytes > 0


# ------------------------------------------------------------------ the CLI refuses before synthesis

@pytest.fixture
def no_synthesis(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("synthesize was called for a problem the size guard should have refused")

    monkeypatch.setattr(synthesis_package, "synthesize", refuse)


@pytest.mark.parametrize("flags", [["--nodes", "200000", "--locality", "none"],
                                   ["--nodes", "8", "--locality", "1", "--horizon", str(10**9)]])
def test_cli_exits_2_before_synthesizing(flags, tmp_path, capsys, no_synthesis):
    code = main(["compile", "--quiet", "--plant", "ring", *flags, "--json", str(tmp_path / "r.json"), "--graph-json",
                 str(tmp_path / "g.json")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "too large" in err or "horizon" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_when_memory_is_short(tmp_path, capsys, monkeypatch, no_synthesis):
    monkeypatch.setattr(size_module, "available_memory", lambda: 10**5)
    code = main(["compile", "--quiet", "--plant", "ring", "--locality", "2", "--horizon", "5", "--json",
                 str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2 and "too large for the memory available" in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_guard_lets_ordinary_problems_through_to_synthesis(tmp_path, capsys, monkeypatch):
    calls = []
    real = synthesis_package.synthesize

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(synthesis_package, "synthesize", counting)
    code = main(["compile", "--quiet", "--plant", "ring", "--locality", "2", "--horizon", "5", "--json",
                 str(tmp_path / "r.json")])
    assert code == 0, capsys.readouterr().err
    assert len(calls) == 1


# ------------------------------------------------------------------ the estimate bounds the real graph

CASES = [
    (ring(8), SynthesisProblem(locality=2, comm_speed=1, horizon=20)),
    (ring(8), SynthesisProblem(locality=None, horizon=6)),
    (ring(12, actuated="all"), SynthesisProblem(locality=2, comm_speed=2, act_delay=1, horizon=8)),
    (ring(8, actuated="all"), SynthesisProblem(locality=2, comm_speed=1, horizon=10, fir=True, input_weight=1.0)),
    (chain(9, 1.2, [0, 3, 6]), SynthesisProblem(locality=3, comm_speed=2, horizon=7)),
    (grid(3, 4, 1.5, [0, 2, 5, 7, 8, 10]), SynthesisProblem(locality=2, comm_speed=1, horizon=6, input_weight=1e-2)),
    (from_graph(nx.petersen_graph(), actuated=[0, 2, 5, 7], spectral_radius=1.3, self_weight=1.0),
     SynthesisProblem(locality=2, comm_speed=1, horizon=6)),
    (ring(8), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=10)),
    (chain(6, 0.9, "all"), SynthesisProblem(method="mdesign", causal=False, locality=1, horizon=5)),
    (ring(8), SynthesisProblem(method="lqr", horizon=5)),
    (chain(9, 1.5, [0, 1, 2, 3, 4, 5, 7, 8]), SynthesisProblem(method="lqr", horizon=8)),
    (grid(4, 4, 1.2, "all"), SynthesisProblem(method="lqr", horizon=4, input_weight=1.0)),
]


@pytest.mark.parametrize("plant,problem", CASES, ids=[f"{p.name}-{q.method}-d{q.locality}" for p, q in CASES])
def test_estimate_is_an_upper_bound_on_the_compiled_graph(plant, problem):
    maps = synthesize(plant, problem)
    est = estimate_size(plant, problem)
    compiled = compile_maps(maps, tol=0.0)           # keep every gain: the largest graph these maps give
    graph = compiled.graph
    assert est.support_entries >= compiled.gains_kept + compiled.gains_dropped
    assert est.blocks >= graph.n_blocks, (est.blocks, graph.n_blocks)
    assert est.edges >= graph.n_edges, (est.edges, graph.n_edges)
    assert est.bytes >= graph.nbytes()
