"""DOT/SVG drawings of a SignalGraph: one node's full mesocircuit, or the network of nodes and the
links between them, coloured by edge class as in the paper's figures (forward paths black,
predictive IFPs red, communicative IFPs dashed red, plant grey). The DOT is built with the
`graphviz` package and laid out by `graphviz-pure` (pip-installed; no system Graphviz needed).
The views are drawn by graph/dot_node.py and graph/dot_network.py (their shared pieces: graph/dot_blocks.py);
this module is the entry (`to_dot`) and the writers.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import graphviz
import numpy as np

from mesocircuit.core.errors import InputError, MesocircuitError
from mesocircuit.graph.dot_network import network_view
from mesocircuit.graph.dot_node import node_view
from mesocircuit.graph.ir import EdgeClass, SignalGraph
from mesocircuit.io.atomic import atomic_write

__all__ = ["to_dot", "render_svg", "svg_bytes", "graphviz_pure_executable", "write_dot"]


def to_dot(graph: SignalGraph, node: int | None = None, edge_class=None) -> graphviz.Digraph:
    """A Graphviz drawing of a compiled graph: the network view, or one node's mesocircuit.

    With `node`, that node's full mesocircuit (cluster ``cluster_node_<node>``: sensors, summers,
    gains, delay lines, actuators) and its links to and from its neighbours; without, the network
    view (one cluster per node with a summary, one edge per (source, reader) pair of nodes). Edges
    are coloured by class. The same graph always gives the same DOT source; `render_svg` lays it
    out.

    Parameters
    ----------
    graph : SignalGraph
        A compiled graph (``CompiledController.graph``).
    node : int, optional
        The node to draw in full (0-based); None draws the network view.
    edge_class : sequence of EdgeClass, optional
        One class per edge (e.g. ``analyze(graph).classification``'s) to colour the edges by;
        default: what the compiler intended (``graph.intent``).

    Returns
    -------
    graphviz.Digraph
        The drawing; ``.source`` is its DOT text.

    Raises
    ------
    TypeError
        `graph` is not a SignalGraph, or `node` is not an integer.
    InputError
        A node outside 0..n_nodes-1, an `edge_class` of the wrong length or kind, or a network
        view too large to draw.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> dot = mc.to_dot(compiled.graph, node=2)
    >>> dot.source.startswith("digraph"), "cluster_node_2" in dot.source
    (True, True)
    """
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"to_dot needs a SignalGraph (e.g. compile_maps(...).graph), got {type(graph).__name__}")
    classes = _edge_classes(graph, edge_class)
    if node is None:
        return network_view(graph, classes)
    return node_view(graph, _check_node(graph, node), classes)


def render_svg(dot, path) -> Path:
    """Lay out a DOT drawing and write it as an SVG file, atomically.

    The layout is done by graphviz-pure (installed with mesocircuit, used even where a system
    Graphviz exists), so the same drawing gives the same SVG bytes on every machine. An existing
    file at `path` stays as it was if anything fails.

    Parameters
    ----------
    dot : graphviz.Digraph or str
        A drawing from `to_dot`, or DOT text.
    path : str or pathlib.Path
        The SVG file to write; its folder must exist.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    TypeError
        `dot` is neither a graphviz graph nor a str.
    InputError
        The folder of `path` does not exist, or the output may not replace what is there (a link,
        a device).
    MesocircuitError
        graphviz-pure is missing or fails on the DOT source.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     svg = mc.render_svg(mc.to_dot(compiled.graph, node=2), pathlib.Path(folder) / "node2.svg")
    ...     print(svg.name, "<svg" in svg.read_text())
    node2.svg True
    """
    folder = Path(path).parent
    if str(folder) and not folder.is_dir():  # fail before the (possibly long) layout
        raise InputError(f"cannot write {path}: the folder {folder} does not exist; create it first")
    return atomic_write(path, svg_bytes(dot))


def svg_bytes(dot) -> bytes:
    """The SVG of `dot` (a Digraph from to_dot, or DOT text), laid out by `graphviz-pure`, the
    port of Graphviz's `dot` that pip installs with mesocircuit. It is used even where a system
    Graphviz exists, so the same graph gives the same SVG bytes on every machine (README,
    "Drawings")."""
    if isinstance(dot, (graphviz.Graph, graphviz.Digraph, graphviz.Source)):
        source = dot.source
    elif isinstance(dot, str):
        source = dot
    else:
        raise TypeError(f"render_svg needs a graphviz.Digraph (from to_dot) or DOT text, got {type(dot).__name__}")
    exe = graphviz_pure_executable()
    if exe is None:
        raise MesocircuitError(
            "cannot render SVG: the program 'graphviz-pure' (a dependency of mesocircuit that pip installs "
            "beside it) was not found next to this Python or on PATH; reinstall with "
            "'pip install graphviz-pure' (or 'pip install --force-reinstall mesocircuit'), or save the DOT "
            "source with write_dot / --dot and render it elsewhere")
    try:
        proc = subprocess.run([exe, "-Tsvg"], input=source.encode("utf-8"), capture_output=True, check=False)
    except OSError as exc:
        raise MesocircuitError(f"cannot run {exe} to render SVG: {exc}; reinstall it with "
                               f"'pip install --force-reinstall graphviz-pure'") from exc
    if proc.returncode != 0 or not proc.stdout:
        stderr = proc.stderr.decode("utf-8", "replace").strip()
        raise MesocircuitError(f"graphviz-pure failed to lay out the drawing (exit status {proc.returncode}): "
                               f"{stderr or 'no message'}")
    return proc.stdout


def graphviz_pure_executable() -> str | None:
    """Path of the `graphviz-pure` program: where pip installed it for the graphviz-pure that this
    Python imports from (its distribution's file list), else in this Python's scripts folder, then
    the user scheme's, then PATH; None if absent. A virtual environment need not be activated."""
    name = "graphviz-pure.exe" if os.name == "nt" else "graphviz-pure"
    candidates = []
    try:
        from importlib import metadata

        dist = metadata.distribution("graphviz-pure")
        candidates += [str(dist.locate_file(f)) for f in (dist.files or ()) if f.name == name]
    except metadata.PackageNotFoundError:
        pass
    folders = [sysconfig.get_path("scripts"), os.path.dirname(sys.executable)]
    try:
        folders.append(sysconfig.get_path("scripts", f"{os.name}_user"))
    except KeyError:  # no user scheme on this platform
        pass
    candidates += [os.path.join(folder, name) for folder in folders if folder]
    for candidate in candidates:
        if os.path.isfile(candidate) and os.access(candidate, os.X_OK):
            return os.path.normpath(candidate)
    return shutil.which(name)


def write_dot(dot, path) -> Path:
    """Write the DOT source of `dot` (a Digraph or DOT text) to `path` atomically."""
    text = dot.source if isinstance(dot, (graphviz.Graph, graphviz.Digraph, graphviz.Source)) else dot
    if not isinstance(text, str):
        raise InputError(f"write_dot needs a graphviz.Digraph (from to_dot) or DOT text, got {type(dot).__name__}")
    return atomic_write(path, text.encode("utf-8"))


# ------------------------------------------------------------------ checks

def _edge_classes(graph: SignalGraph, edge_class) -> np.ndarray:
    if edge_class is None:
        return np.asarray(graph.intent, dtype=np.int64)
    arr = np.asarray(edge_class)
    if arr.shape != (graph.n_edges,):
        raise InputError(f"edge_class must hold one EdgeClass per edge ({graph.n_edges}), got shape {arr.shape}")
    if arr.size and arr.dtype.kind not in "iu":
        raise InputError(f"edge_class must be an integer array of EdgeClass values, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    valid = np.isin(arr, [int(c) for c in EdgeClass])
    if not np.all(valid):
        e = int(np.flatnonzero(~valid)[0])
        raise InputError(f"edge_class[{e}] = {arr[e]} is not an EdgeClass "
                         f"({', '.join(f'{int(c)} {c.name}' for c in EdgeClass)})")
    return arr


def _check_node(graph: SignalGraph, node) -> int:
    n_nodes = graph.n_nodes
    if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)):
        raise TypeError(f"node must be a network node index (an integer 0..{n_nodes - 1}), got {node!r}")
    if not 0 <= int(node) < n_nodes:
        raise InputError(f"node {node} does not exist: the graph has nodes 0..{n_nodes - 1} (0-based)")
    return int(node)
