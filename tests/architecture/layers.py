"""The package's layers, lowest first, and its import graph read from the AST (function-level imports
included). tests/architecture/test_layers.py asserts the rules; `python tests/architecture/layers.py`
prints every violation and the size figures (cycles, function-level imports, private cross-module
imports, longest functions, largest modules)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "mesocircuit"

# (layer, module prefixes). A module belongs to the layer of its longest matching prefix; it may import
# its own layer (without a cycle) and the layers below it, never a layer above.
LAYERS = (
    ("core", ("mesocircuit.core",)),
    ("linalg", ("mesocircuit.linalg",)),
    ("synthesis", ("mesocircuit.synthesis",)),
    ("io", ("mesocircuit.io", "mesocircuit.examples")),
    ("graph", ("mesocircuit.graph",)),
    ("realizations", ("mesocircuit.realizations",)),
    ("analysis", ("mesocircuit.analysis",)),
    ("spec", ("mesocircuit.spec",)),
    ("consumers", ("mesocircuit.ccode", "mesocircuit.viewer", "mesocircuit.figures")),
    ("experiments", ("mesocircuit.experiments",)),
    ("partition", ("mesocircuit.partition",)),
    ("application", ("mesocircuit", "mesocircuit.pipeline", "mesocircuit.cli", "mesocircuit.interop",
                     "mesocircuit.__main__", "mesocircuit.spec.__main__",
                     "mesocircuit.examples.paper_ring")),   # example scripts run the whole tool
)

# Imports that run up the stack on purpose, each with its reason. Only lazy imports for a cheap start
# belong here.
UPWARD_EXCEPTIONS: dict[tuple[str, str], str] = {}

MAX_FUNCTION_LINES = 100
MAX_MODULE_LINES = 450


def modules(root: Path = PACKAGE):
    """{dotted name: (path, is_package)} for every module of the package."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def _base(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    parts = mod.split(".") if is_pkg else mod.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def imports(root: Path = PACKAGE):
    """(edges, private, function_level): edges[(importer, imported)] = first line; private lists
    (importer, module, name) for private names imported across modules; function_level counts the
    package imports that stand inside a function."""
    mods = modules(root)
    edges: dict[tuple[str, str], int] = {}
    private = []
    function_level = total = 0
    for mod, (path, is_pkg) in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        inside = set()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                inside.update(id(n) for n in ast.walk(fn) if n is not fn)
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _base(mod, is_pkg, node)
                for a in node.names:
                    full = f"{base}.{a.name}"
                    if full in mods:
                        targets.append(full)
                    else:
                        targets.append(base)
                        if a.name.startswith("_") and not a.name.startswith("__") and base in mods and base != mod:
                            private.append((mod, base, a.name))
            for t in targets:
                if not (t == "mesocircuit" or t.startswith("mesocircuit.")):
                    continue
                while t and t not in mods:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if not t or t == mod:
                    continue
                total += 1
                function_level += id(node) in inside
                edges.setdefault((mod, t), node.lineno)
    return edges, private, (function_level, total)


def layer_of(mod: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (mod == p or mod.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    if rank is None:
        raise KeyError(f"{mod} is in no layer: add its prefix to LAYERS in tests/architecture/layers.py")
    return rank


def upward(edges) -> list[tuple[str, str, int]]:
    return sorted((a, b, line) for (a, b), line in edges.items()
                  if layer_of(b) > layer_of(a) and (a, b) not in UPWARD_EXCEPTIONS)


def cycles(edges) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]; counter[0] += 1
        stack.append(root); on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1
                    stack.append(w); on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop(); on.discard(w); comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return sorted(out, key=len, reverse=True)


def long_functions(root: Path = PACKAGE, limit: int = MAX_FUNCTION_LINES):
    out = []
    for mod, (path, _) in modules(root).items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append((n, f"{mod}.{node.name}"))
    return sorted(out, reverse=True)


def long_modules(root: Path = PACKAGE, limit: int = MAX_MODULE_LINES):
    return sorted(((len(p.read_text().splitlines()), m) for m, (p, _) in modules(root).items()
                   if len(p.read_text().splitlines()) > limit), reverse=True)


if __name__ == "__main__":
    e, priv, (fl, tot) = imports()
    cyc = cycles(e)
    print(f"modules {len(modules())}; cycles {[len(c) for c in cyc]}; function-level imports {fl}/{tot}; "
          f"private cross-module imports {len(priv)}")
    for c in cyc:
        print("  cycle:", " ".join(c))
    for a, b, line in upward(e):
        print(f"  upward: {a}:{line} -> {b} ({LAYERS[layer_of(a)][0]} -> {LAYERS[layer_of(b)][0]})")
    for p in priv:
        print("  private:", *p)
    for n, f in long_functions():
        print(f"  function {n} lines: {f}")
    for n, m in long_modules():
        print(f"  module {n} lines: {m}")
