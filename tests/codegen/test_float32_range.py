"""--float32 and the range of float: a coefficient below the smallest normal float is written as 0 and
reported (a C compiler truncating 1e-46f to zero failed the -Werror build: exit 1), and one beyond the
largest float is refused with an InputError (exit 2) that names the gain and the range."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import make, run_impulse
from mesocircuit.ccode.precision import FLOAT32_MAX, FLOAT32_TINY
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.execute import simulate_batch
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize


@pytest.fixture(scope="module")
def design():
    graph = compile_maps(synthesize(ring(6), SynthesisProblem(horizon=6, locality=2))).graph
    r_gains = np.flatnonzero((graph.kind == BlockKind.GAIN) & (graph.role == Role.R_GAIN))
    return graph, int(r_gains[np.argmax(np.abs(graph.value[r_gains]))])


def with_gain(graph, block: int, value: float):
    values = graph.value.copy()
    values[block] = value
    return graph.rebuilt(value=values)


@pytest.mark.parametrize("variant", ["per-node", "table"])
@pytest.mark.parametrize("tiny", [1e-40, 1e-46])   # a float subnormal; below the smallest subnormal
def test_a_tiny_gain_is_written_as_zero_and_the_code_builds_and_runs(cc, design, tmp_path, variant, tiny):
    graph, block = design
    assert tiny < FLOAT32_TINY
    tiny_graph = with_gain(graph, block, tiny)
    out = tmp_path / "f32"
    code = codegen(tiny_graph, out, variant=variant, float32=True)   # builds and runs the harness first
    flushed = code.resources.float32_flushed
    assert flushed["count"] == 1 and flushed["largest_magnitude"] == tiny
    assert flushed["nodes"] == [int(graph.node[block])]
    assert json.loads((out / "resources.json").read_text())["float32_flushed"] == flushed
    assert "written as 0" in code.summary()
    sources = "".join(text for name, text in code.files.items() if name.endswith(".c"))
    assert f"{tiny!r}f" not in sources
    # the written code builds and its closed loop is the double-precision one to single precision
    make(out)
    n, steps = graph.n_states, 8
    w = np.zeros((1, steps, n))
    w[0, 0, 0] = 1.0
    tr = simulate_batch(tiny_graph, w)
    want = np.concatenate([tr.x, tr.x_final[:, None, :]], axis=1)[0]
    got = run_impulse(out, 0, steps, n)
    assert np.abs(got - want).max() <= 1e-5 * np.abs(want).max()


def test_no_note_when_every_coefficient_is_a_normal_float(cc, design, tmp_path):
    graph, _ = design
    code = codegen(graph, tmp_path / "ok", variant="table", float32=True)
    assert code.resources.float32_flushed is None
    assert "written as 0" not in code.summary()


def test_an_infinite_gain_never_reaches_the_code_generator(design):
    graph, block = design
    with pytest.raises(GraphError, match="non-finite value inf"):   # the graph itself refuses it
        with_gain(graph, block, float("inf"))


@pytest.mark.parametrize("huge", [1e39, 3.5e38])
def test_a_gain_beyond_float_is_refused_naming_it(design, tmp_path, huge):
    graph, block = design
    out = tmp_path / "never"
    with pytest.raises(InputError) as info:
        codegen(with_gain(graph, block, huge), out, variant="per-node", float32=True)
    message = str(info.value)
    assert "\n" not in message and "--float32" in message
    assert f"R({int(graph.k[block])})[{int(graph.index[block])}, {int(graph.source[block])}]" in message
    assert f"{FLOAT32_MAX:.3g}" in message and f"node {int(graph.node[block])}" in message
    assert not out.exists()


def test_double_code_keeps_a_gain_that_float_cannot_hold(cc, design, tmp_path):
    graph, block = design
    code = codegen(with_gain(graph, block, 1e-40), tmp_path / "f64", variant="per-node")
    assert code.resources.float32_flushed is None
    assert "1e-40 *" in "".join(code.files.values())
