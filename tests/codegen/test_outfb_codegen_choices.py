"""--variant and --float32 for the output-feedback C (codegen/outfb.py), with state feedback's meaning: per-node
straight-line files or one table-driven loop (auto: per-node up to 256 nodes), both summing in the same order so
they print identical bytes; single precision keeps the harness on the four maps R, M (impulses in w) and N, L
(impulses in v) to 1e-5 of the problem's scale (the bound the state-feedback float32 tests use), reports the error
it measured, flushes a gain below the smallest normal float to 0 (counted) and refuses one beyond the largest,
naming it. Paper ring sensed at the even nodes, d = 3, c = 1, T = 10."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.ccode.api import PER_NODE_LIMIT, codegen
from mesocircuit.ccode.outfb import generate_outfb
from mesocircuit.ccode.outfb_emit import OUTFB_BINARY
from mesocircuit.ccode.outfb_run import run_outfb_binary
from mesocircuit.ccode.precision import FLOAT32_TINY
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import BlockKind
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

VARIANTS = ("per-node", "table")


@pytest.fixture(scope="module")
def design():
    plant = ring()
    problem = SynthesisProblem(horizon=10, locality=3, comm_speed=1, fir=False, input_weight=1e-6)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "even", sigma_v=0.1))
    return maps, compile_maps(maps, tol=1e-10)


@pytest.fixture(scope="module")
def built(design, tmp_path_factory):
    """{(variant, float32): GeneratedOutfb}, each written into its own folder."""
    _, compiled = design
    root = tmp_path_factory.mktemp("outfb_choices")
    return {(v, f): codegen(compiled, root / f"{v}-{f}", variant=v, float32=f) for v in VARIANTS
            for f in (False, True)}


def _impulses(maps, folder):
    """Every impulse in w and in v through the harness: {(source, j): (x, u, want_x, want_u)}."""
    T, n, m, p = maps.horizon, maps.plant.n_states, maps.plant.n_inputs, maps.measurement.n_sensors
    out = {}
    for source, width, fx, fu in (("w", n, maps.R, maps.M), ("v", p, maps.N, maps.L)):
        for j in range(width):
            x, u = run_outfb_binary(folder, source, j, T + 1, n, m)
            out[(source, j)] = (x, u, np.stack([fx[k].toarray()[:, j] for k in range(T + 1)]),
                                np.stack([fu[k].toarray()[:, j] for k in range(T + 1)]))
    return out


def _scale(maps):
    return max(max(abs(x).max() for x in getattr(maps, f)) for f in "RNML")


@pytest.mark.parametrize("float32", [False, True])
def test_both_variants_reproduce_the_four_maps_and_print_identical_bytes(design, built, float32):
    maps, compiled = design
    bound = (1e-5 if float32 else 1e-9) * _scale(maps)
    runs = {v: _impulses(maps, built[(v, float32)].out_dir) for v in VARIANTS}
    for key, (x, u, want_x, want_u) in runs["table"].items():
        assert np.abs(x - want_x).max() <= bound, key
        assert np.abs(u - want_u).max() <= bound, key
        px, pu, _, _ = runs["per-node"][key]
        assert np.array_equal(px, x) and np.array_equal(pu, u), key
    assert max(abs(x).max() for x in maps.L) > 1e-3   # v moves the loop: the v impulses compared something
    if float32:  # single precision is not double: the C really runs in float
        x, _, want_x, _ = runs["table"][("w", 0)]
        assert np.abs(x - want_x).max() > 1e-12 * _scale(maps)


def test_per_node_writes_one_straight_line_file_per_node_and_table_one_loop(design, built):
    _, compiled = design
    per_node, table = built[("per-node", False)], built[("table", False)]
    assert per_node.variant == "per-node" and table.variant == "table"
    nodes = sorted(name for name in per_node.files if name.startswith("outfb_node_"))
    assert nodes == sorted(f"outfb_node_{i}.c" for i in range(8))
    # every kept gain is one statement in its node's file, and none is a table
    statements = sum(text.count("OUTFB_BETA(t, ") + text.count("OUTFB_Y(t, ") for name, text in per_node.files.items()
                     if name in nodes)
    assert statements == compiled.gains_kept
    assert "g_val[" not in per_node.files["outfb_controller.c"]
    assert f"g_val[{compiled.gains_kept}]" in table.files["outfb_controller.c"]
    assert not any(name.startswith("outfb_node_") for name in table.files)


def test_auto_is_per_node_up_to_the_limit_as_for_state_feedback(design):
    _, compiled = design
    assert compiled.graph.n_nodes <= PER_NODE_LIMIT
    assert generate_outfb(compiled) == generate_outfb(compiled, variant="per-node")
    with pytest.raises(InputError, match="variant must be one of"):
        generate_outfb(compiled, variant="unrolled")


def test_float32_reports_the_error_its_harness_measures(design, built):
    maps, _ = design
    for v in VARIANTS:
        code = built[(v, True)]
        f = code.float32
        assert code.real == "float32" and "typedef float outfb_real;" in code.files["outfb_controller.h"]
        assert f["impulses"] == maps.plant.n_states + maps.measurement.n_sensors and f["steps"] == maps.horizon + 1
        assert 0 < f["relative_error"] < 1e-5          # single precision: ~1e-7 of the peak, not 1e-16
        assert json.loads((code.out_dir / "resources.json").read_text())["float32"] == f
        assert "float32 realization error" in code.summary()
        # the written folder's harness, against the double-precision one, shows the same largest deviation
        runs, double = _impulses(maps, code.out_dir), _impulses(maps, built[(v, False)].out_dir)
        err = max(max(np.abs(runs[key][0] - double[key][0]).max(), np.abs(runs[key][1] - double[key][1]).max())
                  for key in runs)
        assert err == pytest.approx(f["max_error"], rel=1e-6, abs=1e-12 * f["peak"])
    assert built[("table", False)].float32 is None
    assert "typedef double outfb_real;" in built[("table", False)].files["outfb_controller.h"]


def _with_gain(compiled, value):
    """The compiled graph with its largest gain replaced by `value` (and that gain's block)."""
    g = compiled.graph
    gains = np.flatnonzero(g.kind == BlockKind.GAIN)
    gains = gains[np.isin(g.role[gains], [int(r) for r in (4, 5, 15, 16)])]   # R, M, N, L
    b = int(gains[np.argmax(np.abs(g.value[gains]))])
    values = g.value.copy()
    values[b] = value
    return g.rebuilt(value=values), b


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_tiny_gain_is_written_as_zero_and_counted(design, tmp_path, variant):
    _, compiled = design
    tiny = 1e-46   # below the smallest subnormal: a compiler truncating it fails the -Werror build
    assert tiny < FLOAT32_TINY
    graph, b = _with_gain(compiled, tiny)
    code = codegen(graph, tmp_path / "f32", variant=variant, float32=True)   # builds and runs the harness
    assert code.float32_flushed["count"] == 1 and code.float32_flushed["largest_magnitude"] == tiny
    assert code.float32_flushed["nodes"] == [int(graph.node[b])]
    assert json.loads((code.out_dir / "resources.json").read_text())["float32_flushed"] == code.float32_flushed
    assert "written as 0" in code.summary()
    # (the measurement built exactly these files with -Werror and ran them)
    assert not any(f"{tiny!r}f" in text for text in code.files.values())


def test_a_gain_beyond_float_is_refused_naming_it(design, tmp_path):
    _, compiled = design
    graph, b = _with_gain(compiled, 1e39)
    letter = "RMNL"[[4, 5, 15, 16].index(int(graph.role[b]))]
    with pytest.raises(InputError) as err:
        codegen(graph, tmp_path / "big", variant="table", float32=True)
    message = str(err.value)
    assert "\n" not in message and "--float32" in message
    assert f"gain {letter}({int(graph.k[b])})[{int(graph.index[b])}, {int(graph.source[b])}]" in message
    assert not (tmp_path / "big").exists()                       # nothing is written
    codegen(graph, tmp_path / "double", variant="table")   # double code keeps it


def test_cli_codegen_output_feedback_takes_float32_and_variant(tmp_path):
    spec = Path(__file__).resolve().parents[2] / "mesocircuit" / "examples" / "paper_ring.toml"
    out = tmp_path / "c"
    proc = subprocess.run([sys.executable, "-m", "mesocircuit", "codegen", str(spec), "--feedback", "output",
                           "--horizon", "8", "--out", str(out), "--float32", "--variant", "table"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "(table variant, float32)" in proc.stdout and "float32 realization error" in proc.stdout
    report = json.loads((out / "resources.json").read_text())
    assert report["variant"] == "table" and report["real"] == "float32" and 0 < report["float32"]["relative_error"] < 1e-5
    assert (out / "Makefile").exists() and not (out / OUTFB_BINARY).exists()   # the scratch build stays in scratch
    bad = subprocess.run([sys.executable, "-m", "mesocircuit", "codegen", str(spec), "--feedback", "output",
                          "--out", str(tmp_path / "d"), "--variant", "unrolled"], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 2
