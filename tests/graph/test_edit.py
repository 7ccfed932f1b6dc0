"""The block-removal pass: a new frozen graph, dead lines pruned, the physical loop untouched."""

from pathlib import Path

import numpy as np
import pytest

from mesocircuit.analysis import count_pathways, memory
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.graph.edit import remove_blocks
from mesocircuit.graph.execute import simulate
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.spec import load_spec
from mesocircuit.synthesis import synthesize

SPEC = Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml"


@pytest.fixture(scope="module")
def graph():
    spec = load_spec(SPEC)
    return compile_maps(synthesize(spec.plant, spec.problem, spec.settings)).graph


def test_removing_nothing_gives_an_equal_graph(graph):
    same = remove_blocks(graph, [])
    assert same is not graph and same.n_blocks == graph.n_blocks and same.n_edges == graph.n_edges
    w = np.zeros((30, graph.n_states))
    w[0, 2] = 1.0
    np.testing.assert_array_equal(simulate(same, w).x, simulate(graph, w).x)


def test_removing_a_nodes_r_gains_prunes_its_x_hat_and_dead_cells(graph):
    r_at_3 = np.flatnonzero((graph.kind == BlockKind.GAIN) & (graph.role == Role.R_GAIN) & (graph.node == 3))
    before = graph.n_blocks
    out = remove_blocks(graph, r_at_3)
    assert graph.n_blocks == before                         # the input graph is frozen and unchanged
    xhat = out.blocks_of(BlockKind.SUMMER, Role.XHAT)
    assert 3 not in set(out.node[xhat].tolist())
    assert count_pathways(out).realized["predictive_ifp"] == count_pathways(graph).realized["predictive_ifp"] - 1
    assert memory(out).total < memory(graph).total          # the cells only those gains read are gone
    # every remaining delay or link still feeds something
    readers = np.bincount(out.src, minlength=out.n_blocks)
    cells = np.isin(out.kind, [BlockKind.DELAY, BlockKind.LINK, BlockKind.GAIN])
    assert np.all(readers[cells] > 0)


def test_the_physical_loop_cannot_be_removed(graph):
    with pytest.raises(InputError, match="sensor, actuator or the plant"):
        remove_blocks(graph, [graph.plant_block])
    with pytest.raises(InputError, match="out of range"):
        remove_blocks(graph, [graph.n_blocks])
