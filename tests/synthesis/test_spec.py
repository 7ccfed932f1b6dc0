"""TOML specs: the shipped example is the paper's problem, flags override file values, and every
mistake in a file comes back as a SpecError naming the key and the line it is on."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.core.errors import InputError, SpecError
from mesocircuit.spec import MAX_NODES, Spec, load_spec, parse_spec, spec_from_options
from mesocircuit.synthesis import RunSettings, SynthesisProblem, grid, ring, synthesize

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml"

BASE = """\
# a small spec used by the error tests
[plant]
kind = "ring"
nodes = 8
spectral_radius = 1.8
actuated = "even"

[synthesis]
method = "sls"
horizon = 20
locality = 2
comm_speed = 1
fir = false
input_weight = 1e-6

[compile]
tol = 1e-9
"""


def line_of(text: str, start: str) -> int:
    """1-based number of the first line of `text` that starts with `start` (after indentation)."""
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip().startswith(start):
            return number
    raise AssertionError(f"{start!r} not in the text")


def spec_error(text: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)
    return info.value


# ---------------------------------------------------------------- the shipped example

def test_example_is_the_papers_ring_problem(paper_problem):
    spec = load_spec(EXAMPLE)
    assert isinstance(spec, Spec) and spec.source == str(EXAMPLE)
    paper = ring()
    assert (spec.plant.A != paper.A).nnz == 0 and (spec.plant.B != paper.B).nnz == 0
    assert spec.plant.actuator_node.tolist() == paper.actuator_node.tolist()
    assert spec.problem == paper_problem()
    assert spec.compile_tol == tomllib.loads(EXAMPLE.read_text())["compile"]["tol"]
    assert 0 < spec.compile_tol < 1e-6  # drops only round-off dust
    assert dict(spec.outputs) == {}


def test_example_reproduces_the_papers_cost():
    spec = load_spec(EXAMPLE)
    assert synthesize(spec.plant, spec.problem).normalized_cost == pytest.approx(1.037, abs=0.002)


def test_every_key_in_the_example_is_explained_by_a_comment():
    lines = EXAMPLE.read_text().splitlines()
    for number, line in enumerate(lines):
        if "=" in line and not line.lstrip().startswith("#"):
            assert lines[number - 1].lstrip().startswith("#"), f"line {number + 1} ({line!r}) has no comment above"


# ---------------------------------------------------------------- what a spec can say

def test_spellings_of_no_locality_and_instant_communication():
    spec = parse_spec(BASE.replace("locality = 2", 'locality = "none"').replace("comm_speed = 1", 'comm_speed = "inf"'))
    assert spec.problem.locality is None and spec.problem.comm_speed is None
    spec = parse_spec(BASE.replace("comm_speed = 1", "comm_speed = inf"))
    assert spec.problem.comm_speed is None


def test_grid_chain_and_weighted_graph_plants():
    g = parse_spec('[plant]\nkind = "grid"\nrows = 3\ncols = 4\nactuated = [0, 5]\n')
    assert g.plant.n_nodes == 12 and g.plant.actuator_node.tolist() == [0, 5]
    assert (g.plant.A != grid(3, 4, actuated=[0, 5]).A).nnz == 0
    c = parse_spec('[plant]\nkind = "chain"\nnodes = 5\nactuated = "odd"\n')
    assert c.plant.n_nodes == 5 and c.plant.actuator_node.tolist() == [1, 3]
    text = '[plant]\nkind = "graph"\nedges = [\n  [0, 1, 0.5],\n  [1, 2],\n]\nself_weight = 0.25\nactuated = [2]\n'
    spec = parse_spec(text)
    A = spec.plant.dense_A()
    assert A[0, 1] == A[1, 0] == 0.5 and A[1, 2] == 1.0 and np.all(A.diagonal() == 0.25)
    assert spec.plant.actuator_node.tolist() == [2]


def test_weights_as_numbers_diagonals_or_matrices():
    diag = parse_spec(BASE.replace("input_weight = 1e-6", "input_weight = [1, 2, 3, 4]"))
    assert np.array_equal(diag.problem.input_weight, np.diag([1.0, 2, 3, 4]))
    rows = "[[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 2]]"
    full = parse_spec(BASE.replace("input_weight = 1e-6", f"input_weight = {rows}"))
    assert np.array_equal(full.problem.input_weight, 2 * np.eye(4))


def test_run_settings_sit_under_synthesis_but_are_not_the_problem():
    text = BASE.replace("[compile]", 'solver = "cvxpy"\nn_jobs = 2\nquiet = false\nlqr_reference = false\n[compile]')
    spec = parse_spec(text)
    assert spec.settings == RunSettings(solver="cvxpy", n_jobs=2, quiet=False, lqr_reference=False)
    assert spec.problem == parse_spec(BASE).problem  # how to solve does not change what is solved
    assert parse_spec(BASE).settings == RunSettings()


def test_outputs_are_paths():
    spec = parse_spec(BASE + '\n[output]\njson = "out/ring.json"\nsvg = "out/ring.svg"\n')
    assert spec.outputs == {"json": Path("out/ring.json"), "svg": Path("out/ring.svg")}


# ---------------------------------------------------------------- flags override the file

def test_overrides_win_and_leave_the_rest_alone():
    spec = parse_spec(BASE)
    changed = spec.with_overrides(nodes=16, horizon=10, locality=None, tol=1e-6, json="ring.json")
    assert changed.plant.n_nodes == 16 and changed.problem.horizon == 10
    assert changed.problem.locality == 2                  # None means "flag not given"
    assert changed.problem.input_weight == spec.problem.input_weight
    assert changed.compile_tol == 1e-6 and changed.outputs["json"] == Path("ring.json")
    assert spec.plant.n_nodes == 8 and spec.problem.horizon == 20  # the original is untouched
    assert spec.with_overrides(locality="none").problem.locality is None
    assert spec.with_overrides(method="mdesign", causal=False).problem == \
        spec.problem.replace(method="mdesign", causal=False)


def test_changing_the_kind_drops_keys_the_new_kind_does_not_know():
    spec = parse_spec(BASE).with_overrides(kind="grid", rows=2, cols=3)
    assert spec.plant.n_nodes == 6 and spec.plant.actuator_node.tolist() == [0, 2, 4]


def test_bad_override_names_the_key_and_says_it_was_an_override():
    spec = parse_spec(BASE)
    with pytest.raises(SpecError) as info:
        spec.with_overrides(horizon=0)
    assert info.value.key == "synthesis.horizon" and info.value.line is None
    assert "override" in str(info.value) and "horizon T = 0 is out of range" in str(info.value)
    # a flag that clashes with a value from the file: the file's key keeps its line
    text = BASE.replace('actuated = "even"', "actuated = [0, 6]")
    with pytest.raises(SpecError) as info:
        parse_spec(text).with_overrides(nodes=4)
    assert info.value.key == "plant.actuated" and info.value.line == line_of(text, "actuated =")
    with pytest.raises(SpecError, match="unknown option 'horizn'.*did you mean 'horizon'"):
        spec.with_overrides(horizn=3)


def test_spec_from_options_alone():
    spec = spec_from_options(locality=2, comm_speed=1, horizon=20, input_weight=1e-6)
    assert (spec.plant.A != ring().A).nnz == 0
    assert spec.problem == SynthesisProblem(locality=2, comm_speed=1, horizon=20, input_weight=1e-6)
    assert spec_from_options(kind="chain", nodes=4).plant.n_nodes == 4


# ---------------------------------------------------------------- malformed files

def test_toml_syntax_error_carries_the_line_and_key():
    text = BASE.replace('method = "sls"', "method = sls")
    err = spec_error(text)
    assert err.line == line_of(text, "method =") and err.key == "synthesis.method"
    assert "TOML syntax error" in str(err) and "quotes" in str(err)


def test_unclosed_table_header_is_a_syntax_error_on_its_line():
    text = BASE.replace("[compile]", "[compile")
    err = spec_error(text)
    assert err.line == line_of(text, "[compile") and "syntax" in str(err)


def test_unknown_key_names_key_and_line_and_suggests_the_right_one():
    text = BASE.replace("horizon = 20", "horizont = 20")
    err = spec_error(text)
    assert err.key == "synthesis.horizont" and err.line == line_of(text, "horizont")
    assert "did you mean 'horizon'" in str(err)


def test_unknown_table_and_stray_top_level_key():
    text = BASE.replace("[compile]", "[compiler]")
    err = spec_error(text)
    assert err.key == "compiler" and err.line == line_of(text, "[compiler]")
    text = "horizon = 20\n" + BASE
    err = spec_error(text)
    assert err.key == "horizon" and err.line == 1 and "[synthesis]" in str(err)


@pytest.mark.parametrize("old, new, key, words", [
    ("horizon = 20", 'horizon = "abc"', "synthesis.horizon", ["horizon must be an integer, got 'abc'"]),
    ("horizon = 20", "horizon = 2.5", "synthesis.horizon", ["horizon must be an integer, got 2.5"]),
    ("locality = 2", "locality = 2.0", "synthesis.locality", ["locality must be an integer", "write 2"]),
    ("fir = false", 'fir = "no"', "synthesis.fir", ["fir must be true or false"]),
    ("comm_speed = 1", 'comm_speed = "fast"', "synthesis.comm_speed", ["comm_speed must be a number"]),
    ('method = "sls"', "method = 3", "synthesis.method", ["method must be a string"]),
    ("nodes = 8", 'nodes = "8"', "plant.nodes", ["nodes must be an integer, got '8'"]),
    ('kind = "ring"', 'kind = "torus"', "plant.kind", ["kind must be one of"]),
    ('actuated = "even"', "actuated = 3", "plant.actuated", ["actuated must be"]),
    ("tol = 1e-9", 'tol = "small"', "compile.tol", ["tol must be a number"]),
    ("nodes = 8", "rows = 8", "plant.rows", ["does not apply to kind 'ring'"]),
])
def test_wrong_types_name_key_and_line(old, new, key, words):
    text = BASE.replace(old, new)
    err = spec_error(text)
    assert err.key == key and err.line == line_of(text, new.split("=")[0].strip() + " =")
    for word in words:
        assert word in str(err)


@pytest.mark.parametrize("old, new, key, build", [
    ("horizon = 20", "horizon = 0", "synthesis.horizon", lambda: SynthesisProblem(horizon=0)),
    ("locality = 2", "locality = -1", "synthesis.locality", lambda: SynthesisProblem(locality=-1)),
    ("comm_speed = 1", "comm_speed = 0", "synthesis.comm_speed", lambda: SynthesisProblem(comm_speed=0)),
    ('method = "sls"', 'method = "hinf"', "synthesis.method", lambda: SynthesisProblem(method="hinf")),
    ("input_weight = 1e-6", "input_weight = 0.0", "synthesis.input_weight",
     lambda: SynthesisProblem(input_weight=0.0)),
    ("nodes = 8", "nodes = 2", "plant.nodes", lambda: ring(2)),
    ('actuated = "even"', "actuated = [0, 9]", "plant.actuated", lambda: ring(8, actuated=[0, 9])),
    ("spectral_radius = 1.8", "spectral_radius = nan", "plant.spectral_radius",
     lambda: ring(8, spectral_radius=float("nan"))),
])
def test_out_of_range_values_reuse_the_library_message_with_key_and_line(old, new, key, build):
    with pytest.raises(InputError) as library:
        build()
    text = BASE.replace(old, new)
    err = spec_error(text)
    assert err.key == key and err.line == line_of(text, new.split("=")[0].strip() + " =")
    assert str(library.value) in str(err)


def test_weight_of_the_wrong_size_names_its_line():
    text = BASE.replace("input_weight = 1e-6", "input_weight = [1, 2]")
    err = spec_error(text)
    assert err.key == "synthesis.input_weight" and err.line == line_of(text, "input_weight")
    assert "(4, 4) was expected" in str(err)


def test_graph_mistakes_point_at_the_edge_list():
    text = '[plant]\nkind = "graph"\nedges = [\n  [0, 1],\n  [1, -2],\n]\n'
    err = spec_error(text)
    assert err.key == "plant.edges" and err.line == line_of(text, "edges =") and "edges[1]" in str(err)
    err = spec_error('[plant]\nkind = "graph"\nedges = []\n')
    assert err.key == "plant.edges" and "empty" in str(err)
    err = spec_error('[plant]\nkind = "graph"\nedges = [[0, 1, inf]]\n')
    assert "finite" in str(err)


def test_disconnected_graph_without_locality_is_refused_at_the_locality_key():
    text = '[plant]\nkind = "graph"\nedges = [[0, 1], [2, 3]]\n[synthesis]\nlocality = "none"\n'
    err = spec_error(text)
    assert err.key == "synthesis.locality" and err.line == line_of(text, "locality")
    assert "disconnected" in str(err)
    # with a locality bound the same network is fine
    assert parse_spec(text.replace('"none"', "1")).plant.n_nodes == 4


@pytest.mark.parametrize("table", [
    "[plant]\nkind = \"ring\"\nnodes = {n}\n",
    "[plant]\nkind = \"chain\"\nnodes = {n}\n",
    "[plant]\nkind = \"grid\"\nrows = 1001\ncols = {n}\n",
    "[plant]\nkind = \"graph\"\nnodes = {n}\nedges = [[0, 1]]\n",
])
def test_huge_networks_are_refused_before_anything_is_built(table):
    err = spec_error(table.format(n=MAX_NODES + 1) if "grid" not in table else table.format(n=1000))
    assert f"{MAX_NODES:,}" in str(err) and err.line is not None


def test_missing_plant_table_and_missing_file(tmp_path):
    err = spec_error('[synthesis]\nmethod = "sls"\n')
    assert "[plant]" in str(err)
    with pytest.raises(SpecError, match="cannot read spec file"):
        load_spec(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'[plant]\nkind = "\xff"\n')
    with pytest.raises(SpecError):
        load_spec(bad)


def test_lines_inside_a_multiline_array_are_not_table_headers():
    # "[1]" on its own line inside an array must not be read as a table named 1
    text = '[plant]\nkind = "ring"\n[synthesis]\nstate_weight = [\n[1],\n]\nhorizon = "abc"\n'
    err = spec_error(text)
    assert err.key == "synthesis.horizon" and err.line == line_of(text, "horizon =")
