"""The package's shape (issue 30): its layers hold, lowest first (tests/architecture/layers.py has the
table), every import counted wherever it stands (inside a function too): no cycle, nothing imports a layer
above its own outside the listed exceptions, no private name crosses a module, and no function or module
outgrows the limits a reader can hold. `python tests/architecture/layers.py` prints what breaks."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import layers  # noqa: E402

EDGES, PRIVATE, _ = layers.imports()


def test_every_module_belongs_to_a_layer():
    missing = []
    for mod in layers.modules():
        try:
            layers.layer_of(mod)
        except KeyError:
            missing.append(mod)
    assert not missing, f"modules in no layer (add them to LAYERS): {missing}"


def test_no_import_cycle_counting_function_level_imports():
    cycles = layers.cycles(EDGES)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_import_runs_up_the_stack():
    bad = [f"{a}:{line} imports {b} ({layers.LAYERS[layers.layer_of(a)][0]} -> "
           f"{layers.LAYERS[layers.layer_of(b)][0]})" for a, b, line in layers.upward(EDGES)]
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_listed_exceptions_exist_and_point_down_or_are_explained():
    for (a, b), why in layers.UPWARD_EXCEPTIONS.items():
        assert (a, b) in EDGES, f"exception {a} -> {b} no longer imports: remove it from UPWARD_EXCEPTIONS"
        assert why.strip(), f"exception {a} -> {b} needs its reason"


def test_no_private_name_is_imported_across_modules():
    assert not PRIVATE, "private names imported across modules: " + ", ".join(
        f"{m} imports {base}.{name}" for m, base, name in PRIVATE)


def test_functions_and_modules_stay_readable():
    long_fn = layers.long_functions()
    long_mod = layers.long_modules()
    assert not long_fn, f"functions over {layers.MAX_FUNCTION_LINES} lines: {long_fn}"
    assert not long_mod, f"modules over {layers.MAX_MODULE_LINES} lines: {long_mod}"


def test_the_checker_sees_a_cycle_an_upward_and_a_function_level_import(tmp_path):
    """The rules above pass only because the checker reads every import: a planted package with a
    function-level upward import and a cycle is caught."""
    pkg = tmp_path / "mesocircuit"
    (pkg / "core").mkdir(parents=True)
    (pkg / "analysis").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "__init__.py").write_text("")
    (pkg / "analysis" / "__init__.py").write_text("")
    (pkg / "core" / "a.py").write_text("def f():\n    from mesocircuit.analysis.b import g\n    return g\n")
    (pkg / "analysis" / "b.py").write_text("from mesocircuit.core.a import f\ndef g():\n    return f\n")
    edges, _, (function_level, total) = layers.imports(pkg)
    assert ("mesocircuit.core.a", "mesocircuit.analysis.b") in edges
    assert [a for a, b, _ in layers.upward(edges)] == ["mesocircuit.core.a"]
    assert layers.cycles(edges) == [["mesocircuit.analysis.b", "mesocircuit.core.a"]]
    assert (function_level, total) == (1, 2)
