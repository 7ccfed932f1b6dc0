"""Fuzzing the TOML spec reader: random text and bytes, truncated valid files, a wrong value for
every key, unknown keys and tables, huge sizes, negative and NaN values. `parse_spec` must either
return a Spec or raise SpecError, and a key-level SpecError must name the offending key (and the
line it sits on). Never another exception type.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mesocircuit.core.errors import SpecError
from mesocircuit.spec import MAX_NODES, SCHEMA, Spec, parse_spec
from mesocircuit.spec.schema import TABLES

ROOT = Path(__file__).resolve().parents[2]
PROFILE = dict(database=None, derandomize=True, deadline=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

RING = """\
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
act_delay = 0
fir = false
state_weight = 1.0
input_weight = 1e-6
causal = true
solver = "auto"
n_jobs = 1
lqr_reference = true
quiet = true

[compile]
tol = 1e-10

[output]
json = "out/r.json"
dot = "out/r.dot"
svg = "out/r.svg"
maps = "out/r.npz"
"""

GRID = """\
[plant]
kind = "grid"
rows = 3
cols = 4
spectral_radius = 1.5
actuated = [0, 5, 11]

[synthesis]
locality = 1
"""

GRAPH = """\
[plant]
kind = "graph"
nodes = 5
edges = [[0, 1], [1, 2, 0.5], [2, 3], [3, 4], [4, 0]]
spectral_radius = 1.2
self_weight = 0.3
actuated = "all"
"""

REFERENCES = {"ring": RING, "grid": GRID, "graph": GRAPH}

# one wrong (or borderline) value of every TOML type, plus negative, NaN, infinite and huge numbers
BAD_VALUES = ['"text"', '""', "-1", "0", "1.5", "-2.5", "nan", "inf", "-inf", "true", "[]", "[1, 2]", "[[1]]",
              '["a"]', "{a = 1}", "1979-05-27", "07:32:00", "1979-05-27T07:32:00Z", "1000000000", "-1000000000",
              "9223372036854775807", "-9223372036854775808", "1e308", "-1e308", "5e-324"]

def _keys(text: str):
    """(table, key, 1-based line) of every `key = value` line."""
    table = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"\[(\w+)\]\s*$", line)
        if header:
            table = header.group(1)
            continue
        match = re.match(r"(\w+) = ", line)
        if match:
            yield table, match.group(1), number


def _substitute(text: str, line: int, key: str, value: str) -> str:
    lines = text.splitlines()
    lines[line - 1] = f"{key} = {value}"
    return "\n".join(lines) + "\n"


def parse_or_spec_error(text) -> Spec | SpecError:
    """The contract: a Spec, or a SpecError (anything else propagates and fails the test)."""
    try:
        return parse_spec(text)
    except SpecError as exc:
        assert str(exc).startswith("spec error"), str(exc)
        assert exc.line is None or isinstance(exc.line, int) and exc.line >= 1
        return exc


def _blames(exc: SpecError, table: str, key: str, line: int) -> bool:
    return exc.key == f"{table}.{key}" and exc.line == line and key in str(exc)


# ------------------------------------------------------------------ references

@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_reference_specs_are_valid(name):
    assert isinstance(parse_spec(REFERENCES[name]), Spec)


def test_example_spec_is_valid():
    assert isinstance(parse_spec((ROOT / "examples" / "paper_ring.toml").read_bytes()), Spec)


# ------------------------------------------------------------------ random input

@settings(max_examples=300, **PROFILE)
@given(st.text(max_size=400))
def test_random_text(text):
    parse_or_spec_error(text)


@settings(max_examples=150, **PROFILE)
@given(st.binary(max_size=300))
def test_random_bytes(data):
    parse_or_spec_error(data)


_LINES = st.sampled_from(RING.splitlines() + GRID.splitlines() + GRAPH.splitlines()
                         + ["[plant", "kind = ", "= 3", "[[plant]]", "x.y.z = 1", '"quoted key" = 1', "[a.b]",
                            "nodes = 1_000", "edges = [", "]", "horizon = 0x10", "# comment", ""])


@settings(max_examples=300, **PROFILE)
@given(st.lists(_LINES, max_size=25))
def test_shuffled_lines_of_valid_specs(lines):
    parse_or_spec_error("\n".join(lines) + "\n")


@pytest.mark.parametrize("name", ["paper_ring.toml"] + sorted(REFERENCES))
def test_every_truncation_of_a_valid_file(name):
    text = (ROOT / "examples" / name).read_text() if name.endswith(".toml") else REFERENCES[name]
    cuts = sorted(set(range(0, len(text), 5)) | {m.start() for m in re.finditer("\n", text)})
    for cut in cuts:
        parse_or_spec_error(text[:cut])


# ------------------------------------------------------------------ one wrong value at a time

_SWEEP = [(name, table, key, line) for name, text in REFERENCES.items() for table, key, line in _keys(text)]


@pytest.mark.parametrize("name,table,key,line", _SWEEP, ids=[f"{n}-{t}.{k}" for n, t, k, _ in _SWEEP])
def test_a_wrong_value_for_every_key_is_blamed_on_that_key(name, table, key, line):
    misblamed = []
    for value in BAD_VALUES:
        result = parse_or_spec_error(_substitute(REFERENCES[name], line, key, value))
        if isinstance(result, SpecError) and not _blames(result, table, key, line):
            # an empty edge list leaves isolated nodes: that is a legal plant, and the conflict is then
            # with the missing locality bound, which is what the error names
            if (key, value) == ("edges", "[]") and result.key == "synthesis.locality":
                continue
            misblamed.append(f"{key} = {value}: key={result.key} line={result.line}: {result}")
    assert not misblamed, "\n".join(misblamed)


def test_non_finite_self_weight_is_refused_before_any_eigenvalue():
    # regression: reached numpy's eigvals (LinAlgError) when spectral_radius was given
    for value in ("nan", "inf", "-inf"):
        result = parse_or_spec_error(GRAPH.replace("self_weight = 0.3", f"self_weight = {value}"))
        assert isinstance(result, SpecError) and result.key == "plant.self_weight"


# integers beyond TOML's 64-bit range (tomllib reads them as Python ints) for every numeric key
_HUGE = 10**400
_NUMERIC = [(n, t, k, line) for n, t, k, line in _SWEEP
            if k in ("nodes", "rows", "cols", "spectral_radius", "self_weight", "horizon", "locality", "comm_speed",
                     "act_delay", "state_weight", "input_weight", "n_jobs", "tol")]
@pytest.mark.parametrize("name,table,key,line", _NUMERIC,
                         ids=[f"{n}-{t}.{k}" for n, t, k, _ in _NUMERIC])
def test_integers_beyond_64_bits(name, table, key, line):
    result = parse_or_spec_error(_substitute(REFERENCES[name], line, key, str(_HUGE)))
    assert isinstance(result, Spec) or _blames(result, table, key, line)


def test_huge_actuated_index():
    # regression: parse_actuated converted the index to float (OverflowError)
    result = parse_or_spec_error('[plant]\nkind = "ring"\nactuated = [%d]\n' % _HUGE)
    assert isinstance(result, SpecError) and result.key == "plant.actuated"


# ------------------------------------------------------------------ unknown keys and tables

@pytest.mark.parametrize("text,key,line", [
    ('[plant]\nkind = "ring"\ncolour = "red"\n', "plant.colour", 3),
    ('[plant]\nkind = "ring"\n[synthesis]\nhorizn = 5\n', "synthesis.horizn", 4),
    ('[plant]\nkind = "ring"\n[compile]\ntolerance = 1e-3\n', "compile.tolerance", 4),
    ('[plant]\nkind = "ring"\n[output]\npdf = "x.pdf"\n', "output.pdf", 4),
    ('[plant]\nkind = "ring"\n[plants]\nx = 1\n', "plants", 3),
    ('horizon = 5\n[plant]\nkind = "ring"\n', "horizon", 1),
    ('[plant]\nkind = "ring"\n[plant.extra]\nx = 1\n', "plant.extra", 3),
    ('[plant]\nkind = "ring"\nrows = 3\n', "plant.rows", 3),
    ('[plant]\nkind = "grid"\nrows = 3\nnodes = 9\n', "plant.nodes", 4),
    ('[plant]\nkind = "ring"\nedges = [[0, 1]]\n', "plant.edges", 3),
])
def test_unknown_or_misplaced_keys_are_named(text, key, line):
    result = parse_or_spec_error(text)
    assert isinstance(result, SpecError)
    assert result.key == key and result.line == line and key.split(".")[-1] in str(result)


def test_missing_plant_table_is_named():
    result = parse_or_spec_error('[synthesis]\nhorizon = 5\n')
    assert isinstance(result, SpecError) and result.key == "plant"


# ------------------------------------------------------------------ sizes

@pytest.mark.parametrize("text,key", [
    ('[plant]\nkind = "ring"\nnodes = %d\n' % 10**9, "plant.nodes"),
    ('[plant]\nkind = "chain"\nnodes = 9223372036854775807\n', "plant.nodes"),
    ('[plant]\nkind = "grid"\nrows = 100000\n', "plant.rows"),
    ('[plant]\nkind = "graph"\nnodes = %d\nedges = [[0, 1]]\n' % 10**9, "plant.nodes"),
    ('[plant]\nkind = "ring"\nnodes = %d\n' % (MAX_NODES + 1), "plant.nodes"),
])
def test_huge_sizes_are_refused_naming_the_key(text, key):
    result = parse_or_spec_error(text)
    assert isinstance(result, SpecError) and result.key == key
    assert f"{MAX_NODES:,}" in str(result)


_MEMORY_CAPPED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
from mesocircuit.core.errors import SpecError
from mesocircuit.spec import parse_spec
try:
    parse_spec(sys.stdin.read())
    print("Spec")
except SpecError as exc:
    print("SpecError", exc.key)
except BaseException as exc:
    print(type(exc).__name__)
"""


def test_edge_to_a_huge_node_index_is_refused():
    # regression: without `nodes`, an edge to node 10^9 built set(range(10^9 + 1)) to look for isolated
    # nodes (MemoryError, or all RAM); run under a 2 GiB address-space cap so that a relapse cannot take
    # the machine's memory
    proc = subprocess.run([sys.executable, "-c", _MEMORY_CAPPED], input='[plant]\nkind = "graph"\n'
                          'edges = [[0, 1000000000]]\n', capture_output=True, text=True, timeout=120)
    assert proc.stdout.split() == ["SpecError", "plant.edges"], proc.stdout + proc.stderr


# ------------------------------------------------------------------ structured fuzz

# every key of the schema, so that a key added there is fuzzed too
_KNOWN_KEYS = {table: [k.name for k in SCHEMA if k.table == table] for table in TABLES}

# within TOML's 64-bit integers, and small node indices: see the tests above for beyond that
_ints = st.one_of(st.integers(-3, 40), st.sampled_from([10**7, 2**63 - 1, -(2**63)]))
_floats = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, 5e-324, 0.0]))
_strings = st.one_of(st.sampled_from(["ring", "chain", "grid", "graph", "sls", "lqr", "mdesign", "auto", "cvxpy",
                                      "none", "inf", "all", "even", "odd", "0,2,4", "tcp://h:1", "out/x.json", ""]),
                     st.text(max_size=8))
_scalars = st.one_of(_ints, _floats, _strings, st.booleans())
_values = st.one_of(_scalars, st.lists(_scalars, max_size=4),
                    st.lists(st.lists(st.integers(0, 12), min_size=2, max_size=3), max_size=6))


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        import json

        return json.dumps(value)
    return "[" + ", ".join(_toml(v) for v in value) + "]"


@st.composite
def documents(draw):
    tables = {}
    for table, keys in _KNOWN_KEYS.items():
        if table != "plant" and not draw(st.booleans()):
            continue
        chosen = draw(st.lists(st.sampled_from(keys + ["bogus"]), unique=True, max_size=5))
        if table == "plant" and draw(st.integers(0, 9)):
            chosen = ["kind"] + [k for k in chosen if k != "kind"]
        entries = {}
        for key in chosen:
            value = draw(_values)
            if key == "kind" and draw(st.integers(0, 3)):
                value = draw(st.sampled_from(["ring", "chain", "grid", "graph"]))
            entries[key] = value
        tables[table] = entries
    return tables


@settings(max_examples=400, **PROFILE)
@given(documents())
def test_structured_random_specs(tables):
    text = "".join(f"[{t}]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in entries.items())
                   for t, entries in tables.items())
    result = parse_or_spec_error(text)
    if isinstance(result, SpecError) and result.key is not None:
        written = {f"{t}.{k}" for t, entries in tables.items() for k in entries}
        # a missing required key, or the missing locality bound of a disconnected plant, may be named too
        required = {"plant.kind", "plant.rows", "plant.edges", "synthesis.locality"}
        assert result.key in written | required, (result.key, text)
