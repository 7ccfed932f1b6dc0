"""No pass names a built-in block kind: a registered kind that declares exactly what LINK, DELAY, GAIN or
SUMMER declares (a twin under another name and code) is handled as the built-in kind is, by the
output-feedback passes (classification, memory, pathways), the comparison's multiply-adds, the
ablation's targets and horizon, and the float32 check's naming of a gain."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mesocircuit.analysis.outfb import classify_outfb, outfb_memory, outfb_pathways
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.graph.kinds import register_kind, spec_of, unregister_kind
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

TWINNED = (BlockKind.LINK, BlockKind.DELAY, BlockKind.GAIN, BlockKind.SUMMER)


def _problem():
    return SynthesisProblem(horizon=6, locality=2, comm_speed=1, act_delay=0, fir=False, input_weight=1e-6)


@pytest.fixture(scope="module")
def outfb():
    plant = ring(n=4)
    maps = synthesize_output_feedback(plant, _problem(), measurement(plant, "even", sigma_v=0.1))
    return maps, compile_maps(maps, tol=0.0).graph


@pytest.fixture(scope="module")
def state():
    return compile_maps(synthesize(ring(n=4), _problem())).graph


@pytest.fixture
def twin():
    """graph -> the same graph with every LINK, DELAY, GAIN and SUMMER block recoded to its twin kind."""
    codes = {}
    for kind in TWINNED:
        spec = spec_of(kind)
        codes[int(kind)] = register_kind(dataclasses.replace(spec, name=f"{spec.name}_TWIN", code=-1))

    def recode(graph):
        kind = graph.kind.astype(np.int64)
        new = np.array([codes.get(int(k), int(k)) for k in kind], dtype=graph.kind.dtype)
        assert not np.isin(new, [int(k) for k in TWINNED]).any()   # no built-in LINK .. SUMMER is left
        return graph.rebuilt(kind=new)

    yield recode
    for code in sorted(codes.values(), reverse=True):
        unregister_kind(code)


def test_the_output_feedback_passes_read_the_kind_table(outfb, twin):
    maps, graph = outfb
    other = twin(graph)
    a, b = classify_outfb(graph), classify_outfb(other)
    np.testing.assert_array_equal(a.derived, b.derived)
    assert (a.counts, a.sensor_sharing, a.beta_links, a.mismatch.size) == \
        (b.counts, b.sensor_sharing, b.beta_links, b.mismatch.size)
    assert a.beta_links > 0 and a.sensor_sharing > 0 and a.counts["PREDICTIVE_IFP"] > 0   # something was told apart
    ma, mb = outfb_memory(graph), outfb_memory(other)
    np.testing.assert_array_equal(ma.cells_beta, mb.cells_beta)
    np.testing.assert_array_equal(ma.cells_y, mb.cells_y)
    assert (ma.link_elements, ma.links_beta, ma.links_y) == (mb.link_elements, mb.links_beta, mb.links_y)
    assert ma.total_cells > 0
    assert outfb_pathways(graph, maps).realized == outfb_pathways(other, maps).realized


def test_compare_ablation_and_codegen_read_the_kind_table(state, twin):
    from mesocircuit.ccode.precision import _name_gain
    from mesocircuit.experiments.ablation import _horizon_of, ablation_targets
    from mesocircuit.experiments.compare_rows import multiply_adds

    other = twin(state)
    assert multiply_adds(other) == multiply_adds(state) > 0
    bare = dataclasses.replace(state.provenance, horizon=None)   # T read from the gains' spectral indices
    assert _horizon_of(other.rebuilt(provenance=bare)) == _horizon_of(state.rebuilt(provenance=bare)) == 6

    def targets(graph):
        return [(t.group, t.removed, np.asarray(t.gains).tolist()) for t in ablation_targets(graph)]

    assert targets(other) == targets(state)
    r_gains = np.flatnonzero((state.kind == BlockKind.GAIN) & (state.role == Role.R_GAIN))
    node = int(state.node[r_gains[0]])
    huge = state.value.copy()
    huge[r_gains[0]] = 1e39
    named = _name_gain(state.rebuilt(value=huge), node, 1e39)
    assert named.startswith("gain R(") and _name_gain(twin(state.rebuilt(value=huge)), node, 1e39) == named
