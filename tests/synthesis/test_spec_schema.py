"""The spec schema is the one place a key is declared: the user guide's parameter table (docs/guide/15-parameters.md) is generated from it, its
defaults are the library's, every key has a flag that reads like the spec key, every wrong value is
blamed on its key and line, and `Spec.with_values` reads text exactly as the command line does."""

import dataclasses
import inspect
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.cli_parser import build_parser
from mesocircuit.core.errors import SpecError
from mesocircuit.spec import SCHEMA, parse_spec, spec_from_options
from mesocircuit.spec.flags import spec_from_args
from mesocircuit.spec.plants import BUILDERS
from mesocircuit.spec.schema import DEFAULT_COMPILE_TOL, PLANT_KINDS, REQUIRED, default_for, parameter_table
from mesocircuit.spec.values import Boolean
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring

ROOT = Path(__file__).resolve().parents[2]
START, END = "<!-- spec-table:start -->", "<!-- spec-table:end -->"


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _flag_args(k, value) -> list[str]:
    if isinstance(k.type, Boolean):
        return [k.flag if value else f"--no-{k.flag[2:]}"]
    return [k.flag, value if isinstance(value, str) else _toml(value)]


_OUTPUT_FEEDBACK_ONLY = ("synthesis.sensed", "synthesis.measurement_noise", "synthesis.process_noise",
                         "synthesis.parametrization")


def _context(k):
    """The other keys a key needs: a plant kind it applies to, and that kind's required keys; the
    output-feedback keys (sensed, the noises) need feedback = "output"; the [refine] keys need refine.order; compile.workers and
    compile.graph_dir need compile.partitions."""
    if k.dotted in _OUTPUT_FEEDBACK_ONLY:
        return [(next(o for o in SCHEMA if o.dotted == "synthesis.feedback"), "output")]
    if k.table == "refine" and k.name != "order":
        order = next(o for o in SCHEMA if o.dotted == "refine.order")
        return [(order, order.example)]
    if k.dotted in ("compile.workers", "compile.graph_dir"):   # the partitioned compile's, with its partitions
        parts = next(o for o in SCHEMA if o.dotted == "compile.partitions")
        return [(parts, parts.example)]
    if k.table != "plant" or k.name == "kind" or k.kinds is None:
        return []
    kind = k.kinds[0]
    needed = [other for other in SCHEMA if other.table == "plant" and other.name != "kind" and other is not k
              and other.kinds and kind in other.kinds and default_for(other, kind) is REQUIRED
              and k.instead_of != other.name]  # edges_file stands in for edges
    return [("kind", kind)] + [(other, other.example) for other in needed]


def _file_and_flags(k, value):
    tables, flags = {}, []
    for item, v in _context(k) + [(k, value)]:
        if item == "kind":
            tables.setdefault("plant", []).append(f'kind = "{v}"')
            flags += ["--plant", v]
            continue
        tables.setdefault(item.table, []).append(f"{item.name} = {_toml(v)}")
        flags += _flag_args(item, v)
    if "plant" not in tables:  # the kind is required in a file and on the command line alike
        tables["plant"] = ['kind = "ring"']
        flags += ["--plant", "ring"]
    text = "".join(f"[{t}]\n" + "\n".join(lines) + "\n" for t, lines in tables.items())
    return text, flags


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def _from_flags(flags, command="compile"):
    args = build_parser().parse_args([command, *flags])
    return spec_from_args(args, command, args.spec)


# ---------------------------------------------------------------- the table and the facts it states

def test_readme_table_is_the_one_generated_from_the_schema():
    text = (ROOT / "docs" / "guide" / "15-parameters.md").read_text()  # the user guide's parameter page
    assert START in text and END in text, "docs/guide/15-parameters.md lost its spec-table markers"
    table = text.split(START, 1)[1].split(END, 1)[0].strip("\n") + "\n"
    assert table == parameter_table(), "regenerate it: python -m mesocircuit.spec"
    assert all(f"`{k.dotted}`" in table and (k.flag is None or f"`{k.flag}`" in table) for k in SCHEMA)


def test_schema_defaults_are_the_librarys():
    problem, settings = SynthesisProblem(), RunSettings()
    fields = {f"SynthesisProblem.{f.name}" for f in dataclasses.fields(SynthesisProblem)}
    fields |= {f"RunSettings.{f.name}" for f in dataclasses.fields(RunSettings)}
    declared = {k.field for k in SCHEMA}
    # every field a user may set has a key (share_identical only measures the saving of sharing)
    assert fields - declared == {"RunSettings.share_identical"}
    for k in SCHEMA:
        owner, _, name = k.field.partition(".")
        if owner == "SynthesisProblem":
            assert _same(getattr(problem, name), k.default), k.dotted
        elif owner == "RunSettings":
            assert _same(getattr(settings, name), k.default), k.dotted
    from mesocircuit.realizations.compile import DEFAULT_TOL
    from mesocircuit.synthesis.lqr import LQR_REFERENCE_LIMIT

    assert DEFAULT_COMPILE_TOL == DEFAULT_TOL
    assert f"up to {LQR_REFERENCE_LIMIT} states" in next(k for k in SCHEMA if k.name == "lqr_reference").default_note
    assert tuple(BUILDERS) == PLANT_KINDS
    ring_defaults = inspect.signature(ring).parameters
    for name, param in (("nodes", "n"), ("spectral_radius", "spectral_radius"), ("actuated", "actuated")):
        key = next(k for k in SCHEMA if k.name == name)
        assert default_for(key, "ring") == ring_defaults[param].default


def test_keys_are_unique_by_short_name_and_each_has_a_flag_and_an_example():
    names = [k.dest for k in SCHEMA]
    assert len(names) == len(set(names))  # sweeps and with_values address keys by short name (or table_name)
    # a key that shares its name with another table's is reached by its dotted name, never by the short one
    shared = [k for k in SCHEMA if not k.short]
    assert shared and all(any(o.name == k.name and o.short for o in SCHEMA) for k in shared)
    flags = [k.flag for k in SCHEMA]
    assert None not in flags and len(flags) == len(set(flags))
    for k in SCHEMA:
        default = k.cli_default if k.cli_default is not None else default_for(k, (k.kinds or ("ring",))[0])
        assert k.example is not None and not _same(k.example, default), k.dotted


# ---------------------------------------------------------------- flag and spec key agree

_IN_FILES = [k for k in SCHEMA if k.in_files]


@pytest.mark.parametrize("k", _IN_FILES, ids=[k.dotted for k in _IN_FILES])
def test_a_flag_and_its_spec_key_give_the_same_spec(k):
    text, flags = _file_and_flags(k, k.example)
    from_file, from_flags = parse_spec(text), _from_flags(flags)
    assert set(from_file.values) == set(from_flags.values)
    for name, value in from_file.values.items():
        expected = from_flags.values[name] if not (name == "synthesis.quiet" and k.name != "quiet") else value
        assert _same(value, expected), (name, value, from_flags.values[name])
    assert (from_file.plant.A != from_flags.plant.A).nnz == 0
    assert from_file.plant.actuator_node.tolist() == from_flags.plant.actuator_node.tolist()
    assert from_file.settings == from_flags.settings.replace(quiet=from_file.settings.quiet) or k.name == "quiet"
    assert dict(from_file.outputs) == dict(from_flags.outputs)
    # and the example really is what the spec now says
    assert _same(from_file.values[k.dotted], k.type.read(k.name, k.example)) or k.dotted == "plant.edges"


@pytest.mark.parametrize("k", [k for k in SCHEMA if not k.in_files], ids=lambda k: k.dotted)
def test_a_command_line_only_key_is_refused_in_a_file_and_taken_from_its_flag(k):
    text, flags = _file_and_flags(k, k.example)
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    number = next(i for i, line in enumerate(text.splitlines(), start=1) if line.startswith(f"{k.name} = "))
    assert info.value.key == k.dotted and info.value.line == number
    assert k.flag in str(info.value) and k.env in str(info.value)
    from_flags = _from_flags(flags)
    assert from_flags.values[k.dotted] == k.type.read(k.name, k.example)


@pytest.mark.parametrize("k", SCHEMA, ids=[k.dotted for k in SCHEMA])
def test_a_wrong_value_is_blamed_on_its_key_and_line(k):
    text, _ = _file_and_flags(k, k.example)
    lines = text.splitlines()
    number = next(i for i, line in enumerate(lines, start=1) if line.startswith(f"{k.name} = "))
    lines[number - 1] = f"{k.name} = {{ a = 1 }}"  # an inline table: no key takes one
    with pytest.raises(SpecError) as info:
        parse_spec("\n".join(lines) + "\n")
    assert info.value.key == k.dotted and info.value.line == number and k.name in str(info.value)


# a file path takes any text ("[[[" is a name), as the [output] keys do: not checked here
@pytest.mark.parametrize("k", [k for k in SCHEMA if not isinstance(k.type, Boolean) and k.table != "output"
                               and k.name not in ("scheduler",) and type(k.type).__name__ != "FilePath"],
                         ids=lambda k: k.dotted)
def test_a_wrong_flag_value_names_the_key_and_the_flag(k):
    _, flags = _file_and_flags(k, k.example)
    flags[flags.index(k.flag) + 1] = "[[["
    with pytest.raises(SpecError) as info:
        _from_flags(flags)
    assert info.value.key == k.dotted and f"given by {k.flag}" in str(info.value)


# ---------------------------------------------------------------- with_values: the command line's reading

def test_with_values_reads_text_as_the_command_line_does():
    base = spec_from_options(locality=2, comm_speed=1, horizon=10)
    changed = base.with_values({"locality": "3", "comm_speed": "inf", "actuated": "0,3", "tol": "1e-8"})
    assert changed.problem.locality == 3 and changed.problem.comm_speed is None
    assert changed.plant.actuator_node.tolist() == [0, 3] and changed.compile_tol == 1e-8
    assert base.problem.locality == 2  # the original is untouched
    flags = _from_flags(["--plant", "ring", "--locality", "3", "--comm-speed", "inf", "--actuated", "0,3", "--tol",
                         "1e-8", "--horizon", "10"])
    assert changed.problem == flags.problem and changed.values == {**flags.values, "synthesis.quiet": True}
    assert base.with_values(["locality=none", "method=LQR"]).problem == base.problem.replace(locality=None,
                                                                                             method="lqr")


def test_with_values_refuses_with_the_command_lines_message():
    base = spec_from_options()
    with pytest.raises(SpecError) as from_flag:
        _from_flags(["--plant", "ring", "--locality", "1.5"])
    with pytest.raises(SpecError) as from_text:
        base.with_values({"locality": "1.5"}, given_by={"locality": "by --vary locality=1.5"})
    assert from_text.value.key == from_flag.value.key == "synthesis.locality"
    assert str(from_flag.value).replace("--locality", "--vary locality=1.5") == str(from_text.value)
    with pytest.raises(SpecError, match="override"):
        base.with_values({"horizon": "0"})
    with pytest.raises(SpecError, match="unknown option 'localty'.*did you mean 'locality'"):
        base.with_values({"localty": "3"})
    with pytest.raises(SpecError, match="KEY=VALUE"):
        base.with_values(["locality"])


def test_a_required_key_missing_after_a_kind_flag_says_which_flag_to_add():
    with pytest.raises(SpecError) as info:
        _from_flags(["--plant", "grid"])
    assert info.value.key == "plant.rows" and "--rows" in str(info.value) and "--plant" in str(info.value)
    grid = _from_flags(["--plant", "grid", "--rows", "2", "--cols", "3"])
    assert grid.plant.n_nodes == 6


def test_graph_plants_from_flags_in_the_short_edge_form():
    spec = _from_flags(["--plant", "graph", "--edges", "0-1,1-2:0.5,2-3", "--actuated", "1"])
    A = spec.plant.dense_A()
    assert spec.plant.n_nodes == 4 and A[1, 2] == 0.5 and A[0, 1] == 1.0
    assert spec.plant.actuator_node.tolist() == [1]


# ---------------------------------------------------------------- light to import

def test_the_schema_and_the_flags_import_nothing_heavy():
    code = ("import sys, mesocircuit.spec, mesocircuit.spec.flags, argparse\n"
            "p = argparse.ArgumentParser(); mesocircuit.spec.flags.add_spec_flags(p, 'compile')\n"
            "print(sorted(m for m in ('networkx', 'scipy', 'sympy', 'cvxpy', 'matplotlib', 'dask') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_output_feedback_keys_without_feedback_output_are_refused_at_their_key(tmp_path):
    """sensed and the noises mean nothing to state feedback: a spec giving them without feedback =
    "output" is refused at the key (not silently ignored)."""
    from mesocircuit.core.errors import SpecError
    from mesocircuit.spec import load_spec

    for name, value in (("sensed", '"even"'), ("measurement_noise", "0.2"), ("process_noise", "2.0")):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'[plant]\nkind = "ring"\n[synthesis]\n{name} = {value}\n')
        with pytest.raises(SpecError, match=f"synthesis.{name}.*feedback"):
            load_spec(path)
    ok = tmp_path / "ok.toml"
    ok.write_text('[plant]\nkind = "ring"\n[synthesis]\nfeedback = "output"\nsensed = "even"\nlocality = 3\n')
    spec = load_spec(ok)
    assert spec.values["synthesis.feedback"] == "output" and spec.values["synthesis.sensed"] == "even"
