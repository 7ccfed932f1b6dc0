"""Per-node controller equations read off the graph, and a symbolic check (sympy, polynomials in
q = z^-1) that graph + plant realize the transfer sum_k R(k) z^-k."""


import pytest
import scipy.sparse as sp

from mesocircuit.analysis import controller_equations, symbolic_transfer_check
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError, SizeError
from mesocircuit.graph import BlockKind
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

from _tolerance import maps_tol


@pytest.fixture(scope="module")
def small_fir():
    problem = SynthesisProblem(method="sls", locality=1, comm_speed=1, horizon=4, fir=True, input_weight=1.0)
    maps = synthesize(ring(4, actuated="all"), problem)
    assert maps.feasibility_residual.max() <= maps_tol(maps)     # the FIR problem is feasible
    return maps, compile_maps(maps).graph


def test_actuated_node_equations_read_m_gains_at_their_lags(paper_maps, paper_graph):
    eq = controller_equations(paper_graph, 2)              # node 2 holds actuator 1
    lines = eq.text.splitlines()
    assert "0-based" in lines[0]
    assert lines[1] == "dhat_2(t) = x_2(t) - xhat_2(t)"
    assert lines[2].startswith("xhat_2(t) = ")
    u = next(line for line in lines if line.startswith("u_1(t) = "))
    m1 = sp.csr_array(paper_maps.M[1]).toarray()
    # M(1) reads delta-hat at lag 0; coefficients shown to 4 significant digits
    for j in (1, 2, 3):
        assert f"{abs(m1[1, j]):.4g}*dhat_{j}(t)" in u
    m2 = sp.csr_array(paper_maps.M[2]).toarray()
    assert f"{abs(m2[1, 0]):.4g}*dhat_0(t-1)" in u
    assert r"\hat{\delta}_{2}(t) = x_{2}(t) - \hat{x}_{2}(t)" in eq.latex
    assert len(eq.equations) == 3


def test_unactuated_node_has_only_its_estimator(paper_graph):
    lines = controller_equations(paper_graph, 1).text.splitlines()[1:]
    assert [line.split("(t) =")[0] for line in lines] == ["dhat_1", "xhat_1"]


def test_lqr_equations_are_a_static_gain_on_x(lqr_graph):
    line = controller_equations(lqr_graph, 0).text.splitlines()[1]
    assert line.startswith("u_0(t) = ") and "x_0(t)" in line and "(t-" not in line


def test_symbolic_closed_loop_equals_the_designed_fir_response(small_fir):
    maps, graph = small_fir
    tol = maps_tol(maps)
    ok, err = symbolic_transfer_check(graph, maps, tol=tol)
    assert ok and err <= tol


def test_symbolic_check_catches_a_corrupted_gain(small_fir):
    maps, graph = small_fir
    gains = graph.blocks_of(BlockKind.GAIN)
    value = graph.value.copy()
    value[gains[3]] += 1e-3
    ok, err = symbolic_transfer_check(graph.rebuilt(value=value), maps)
    assert not ok and err > 1e-6


def test_symbolic_check_refuses_large_graphs_and_bad_nodes(paper_graph, paper_maps):
    with pytest.raises(SizeError, match="check_realization"):
        symbolic_transfer_check(paper_graph, paper_maps)
    with pytest.raises(InputError, match="0..7"):
        controller_equations(paper_graph, 8)
