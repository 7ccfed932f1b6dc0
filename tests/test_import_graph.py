"""The package's module import graph, read from the source with `ast` (every `import` and `from ... import`
of a mesocircuit module, at the top of a file or inside a function: a lazy import is still a dependency).
Modules that import each other cannot be read, tested or changed alone; these pairs used to."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

import mesocircuit

PACKAGE = Path(mesocircuit.__file__).parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> nx.DiGraph:
    """module -> the mesocircuit modules it imports (an imported name that is not a module counts as
    its module: `from mesocircuit.synthesis import synthesize` is an edge to mesocircuit.synthesis)."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}

    def resolve(name: str) -> str | None:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph = nx.DiGraph()
    for module, path in files.items():
        graph.add_node(module)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:   # relative: from . import x, from ..graph import y
                    anchor = package
                    for _ in range(node.level - 1):
                        anchor = anchor.rpartition(".")[0]
                    base = f"{anchor}.{base}" if base else anchor
                targets = [f"{base}.{alias.name}" for alias in node.names]
            else:
                continue
            for target in targets:
                found = resolve(target) if target.split(".")[0] == "mesocircuit" else None
                if found is not None and found != module:
                    graph.add_edge(module, found)
    return graph


@pytest.fixture(scope="module")
def graph() -> nx.DiGraph:
    return import_graph()


def _cycle_through(graph: nx.DiGraph, a: str, b: str) -> list | None:
    """An import cycle containing both modules (a path a -> b and one b -> a), or None."""
    try:
        return nx.shortest_path(graph, a, b) + nx.shortest_path(graph, b, a)[1:]
    except nx.NetworkXNoPath:
        return None


@pytest.mark.parametrize("a, b", [
    ("mesocircuit.cli_parser", "mesocircuit.experiments.commands"),
    ("mesocircuit.figures.draw", "mesocircuit.experiments.plots"),
    ("mesocircuit.pipeline", "mesocircuit.experiments.compare"),
])
def test_these_modules_are_on_no_import_cycle_together(graph, a, b):
    assert a in graph and b in graph   # the names above are still the package's modules
    assert _cycle_through(graph, a, b) is None, " -> ".join(_cycle_through(graph, a, b))


def test_the_diagnosis_needs_nothing_of_synthesis(graph):
    """diagnose.py checks its remedies with its own column solves; the remedies only a whole synthesis can
    check are handed to it by solve.py (diagnose(..., solved_remedies=)), and SynthesisProblem's checks of
    the design tools' fields live in problem_checks.py, not in the modules that call synthesize again: no
    import path leads from diagnose back to solve."""
    solve, diagnose = "mesocircuit.synthesis.solve", "mesocircuit.synthesis.diagnose"
    assert _cycle_through(graph, solve, diagnose) is None, " -> ".join(_cycle_through(graph, solve, diagnose))


def test_the_graph_sees_imports_inside_functions(graph):
    # cli_parser.py imports the experiments' commands inside build_parser; the graph must see it, or the
    # test above would pass for the wrong reason
    assert graph.has_edge("mesocircuit.cli_parser", "mesocircuit.experiments.commands")
    assert graph.has_edge("mesocircuit.synthesis.solve", "mesocircuit.synthesis.diagnose")
