"""DOT/SVG drawings of a SignalGraph: one node's full mesocircuit, or the network of nodes and the
links between them, coloured by edge class as in the paper's figures (forward paths black,
predictive IFPs red, communicative IFPs dashed red, plant grey). The DOT is built with the
`graphviz` package and laid out by `graphviz-pure` (pip-installed; no system Graphviz needed)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import graphviz
import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError, MesocircuitError
from mesocircuit.io.atomic import atomic_write
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, Evaluation, Inputs, Part, Storage, ValueKind, kind_is, spec_of
from mesocircuit.graph.styles import EDGE_CLASS_STYLE
from mesocircuit.core.methods import Method

__all__ = ["to_dot", "render_svg", "svg_bytes", "graphviz_pure_executable", "write_dot", "EDGE_STYLE", "MAX_NETWORK_NODES",
           "MAX_LABELLED_LINKS"]

# a full network drawing beyond this many nodes is unreadable and slow for dot to lay out
MAX_NETWORK_NODES = 200
# a network view labels each link with its latency up to this many links (beyond, labels hide the drawing)
MAX_LABELLED_LINKS = 64

# the colours come from the one table the figures and the viewer read too (graph/styles.py)
EDGE_STYLE: dict[EdgeClass, dict[str, str]] = {
    cls: {"color": style.dot_color, "style": "dashed" if style.dashed else "solid"}
    for cls, style in EDGE_CLASS_STYLE.items()}
_CLASS_TEXT = {
    EdgeClass.FORWARD: "forward path",
    EdgeClass.PREDICTIVE_IFP: "predictive IFP",
    EdgeClass.COMMUNICATIVE_IFP: "communicative IFP",
    EdgeClass.PLANT: "plant (physical)",
}
# when several links join the same pair of nodes, the drawn edge takes the most internal class
_CLASS_PRIORITY = (EdgeClass.COMMUNICATIVE_IFP, EdgeClass.PREDICTIVE_IFP, EdgeClass.FORWARD, EdgeClass.PLANT)
_CONTROLLER_FILL = "#e5f5e0"  # the paper's light green box around each local controller
_DELTA_HAT, _X_HAT = "δ\u0302", "x\u0302"


# ------------------------------------------------------------------ how each built-in kind is drawn

def _summer_dot(graph, b, feeder):
    role, idx = Role(int(graph.role[b])), int(graph.index[b])
    what = {Role.DELTA: f"{_DELTA_HAT}{idx}", Role.XHAT: f"{_X_HAT}{idx}", Role.U: f"u{idx}",
            Role.BETA: f"β{idx}", Role.Y: f"y{idx}"}.get(role, "")
    return f"Σ {what}".strip()


def _gain_dot(graph, b, feeder):
    role = Role(int(graph.role[b]))
    if role == Role.A_GAIN:   # the plant model's entries: A[i, j] on x_j(t-1), B[i, p] on u_p(t-1)
        return f"A[{int(graph.index[b])},{int(graph.source[b])}] {float(graph.value[b]):.3g}"
    if role == Role.B_GAIN:
        return f"B[{int(graph.index[b])},{int(graph.k[b])}] {float(graph.value[b]):.3g}"
    return f"{GAIN_LETTER.get(role, 'G')}({int(graph.k[b])}) {float(graph.value[b]):.3g}"


def _signal_symbol(graph, feeder_block: int) -> str:
    """What a link carries, named after the block feeding it (δ̂ in SLS, w in M-Design, x in LQR)."""
    kind, role = int(graph.kind[feeder_block]), Role(int(graph.role[feeder_block]))
    idx = int(graph.index[feeder_block])
    if spec_of(kind).evaluation == Evaluation.SUM and role == Role.DELTA:
        return f"{_DELTA_HAT}{idx}"
    if spec_of(kind).evaluation == Evaluation.SUM and role == Role.U:
        return f"u{idx}"
    if spec_of(kind).evaluation == Evaluation.SUM and role in (Role.BETA, Role.Y):   # output feedback
        return f"{'β' if role == Role.BETA else 'y'}{idx}"
    symbol = spec_of(kind).symbol
    if symbol is not None:
        return f"{symbol}{idx}"
    return f"s{int(graph.source[feeder_block])}"


def _link_origin(graph, b, feeder) -> int:
    """The node a link's signal comes from."""
    src = int(graph.source[b])
    # a y link's source is a sensor, not a state: its origin is the node of the measurement summer feeding it
    by_feeder = feeder[b] >= 0 and (src < 0 or int(graph.role[b]) == Role.Y_LINK)
    return int(graph.node[int(feeder[b])]) if by_feeder else graph.source_node_of(b)


def _sense_dot(graph, b, feeder):
    return f"sensing delay\\nlatency {int(graph.value[b])}"


def _link_dot(graph, b, feeder):
    src = int(graph.source[b])
    carried = _signal_symbol(graph, int(feeder[b])) if feeder[b] >= 0 else f"s{src}"
    return f"{carried}: n{_link_origin(graph, b, feeder)}→n{int(graph.node[b])}\\nlatency {int(graph.value[b])}"


_WHITE = dict(style="filled", fillcolor="white")
# kind -> (label(graph, b, feeder), node attributes); a registered kind draws as it declares
_DRAWING = {
    BlockKind.SENSOR: (lambda g, b, f: f"x{int(g.index[b])}", dict(shape="invhouse", **_WHITE)),
    BlockKind.DIST_SENSOR: (lambda g, b, f: f"w{int(g.index[b])}", dict(shape="invhouse", **_WHITE)),
    BlockKind.ACTUATOR: (lambda g, b, f: f"u{int(g.index[b])}", dict(shape="house", **_WHITE)),
    BlockKind.SUMMER: (_summer_dot, dict(shape="circle", **_WHITE, margin="0.02")),
    BlockKind.GAIN: (_gain_dot, dict(shape="box", style="rounded,filled", fillcolor="white")),
    BlockKind.DELAY: (lambda g, b, f: "z⁻¹", dict(shape="square", **_WHITE, margin="0.02")),
    BlockKind.LINK: (_link_dot, dict(shape="cds", **_WHITE)),
    BlockKind.SENSE: (_sense_dot, dict(shape="cds", **_WHITE)),
    BlockKind.PLANT: (lambda g, b, f: "plant", dict(shape="box3d", style="filled", fillcolor="gray92")),
}
_DRAWING = {int(k): v for k, v in _DRAWING.items()}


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
        return _network_view(graph, classes)
    return _node_view(graph, _check_node(graph, node), classes)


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


# ------------------------------------------------------------------ shared drawing pieces

def _new_digraph(name: str, title: str) -> graphviz.Digraph:
    dot = graphviz.Digraph(name=name, engine="dot")
    dot.attr("graph", rankdir="LR", fontname="Helvetica", fontsize="12", labelloc="t", label=title,
             newrank="true")
    dot.attr("node", fontname="Helvetica", fontsize="10")
    dot.attr("edge", fontname="Helvetica", fontsize="9", arrowsize="0.6")
    return dot


def _title(graph: SignalGraph, what: str, extra: list[str]) -> str:
    prov = graph.provenance
    facts = [prov.method] if prov.method is not None else []
    if prov.horizon is not None:
        facts.append(f"T = {prov.horizon}")
    facts += extra
    return f"{what} ({', '.join(facts)}); names are 0-based" if facts else f"{what}; names are 0-based"


def _edge_attrs(cls: int) -> dict[str, str]:
    return dict(EDGE_STYLE[EdgeClass(cls)])


def _present_classes(classes: np.ndarray) -> list[EdgeClass]:
    """The edge classes among `classes`, in the legend's order."""
    there = set(np.unique(np.asarray(classes, dtype=np.int64)).tolist())
    return [cls for cls in EdgeClass if int(cls) in there]


def _add_legend(dot: graphviz.Digraph, notes: list[str], present, origin=None) -> None:
    """The legend: one sample line per edge class the drawing contains (`present`), then `notes`;
    pinned below `origin` (inches, top left) in a drawing with fixed positions."""
    def at(dx: float, dy: float) -> dict:
        return {} if origin is None else {"pos": f"{origin[0] + dx:.3f},{origin[1] - dy:.3f}!"}

    with dot.subgraph(name="cluster_legend") as leg:
        leg.attr(label="legend", style="rounded", color="gray70", fontsize="10", id="cluster_legend")
        for row, cls in enumerate(present):
            tail, head = f"legend_{int(cls)}_from", f"legend_{int(cls)}_to"
            leg.node(tail, label="", shape="point", width="0.05", **at(0.0, 0.3 * row + 0.3))
            leg.node(head, label=_CLASS_TEXT[cls], shape="plaintext", **at(1.6, 0.3 * row + 0.3))
            leg.edge(tail, head, **_edge_attrs(int(cls)))
        leg.node("legend_notes", label="\\l".join(notes) + "\\l", shape="plaintext",
                 **at(2.4, 0.3 * len(present) + 0.09 * len(notes) + 0.4))


def _node_name(graph: SignalGraph, i: int) -> str:
    """Node i as drawn: its index, and its label when the plant names its nodes (and the name is not
    the index itself)."""
    labels = getattr(graph.plant, "node_labels", None)
    if labels is None or i >= len(labels) or str(labels[i]) == str(i):
        return str(i)
    return f"{i} ({_dot_text(str(labels[i]))})"


def _dot_text(text: str) -> str:
    """A user's text inside a DOT label: backslashes are escapes there, so they are doubled."""
    return text.replace("\\", "\\\\")


def _plant_ports(graph: SignalGraph, plant: int, wires: np.ndarray, output: bool) -> str:
    ports = graph.src_port[wires] if output else graph.dst_port[wires]
    names = dict.fromkeys(graph.port_name(plant, int(p), output).removeprefix("plant.") for p in ports)
    return ",".join(names)


def _block_label(graph: SignalGraph, b: int, feeder: np.ndarray) -> str:
    drawing = _DRAWING.get(int(graph.kind[b]))
    if drawing is not None:
        return drawing[0](graph, b, feeder)
    declared = spec_of(graph.kind[b]).dot_label
    return graph.block_name(b) if declared is None else declared(graph, b, feeder)


def _block_shape(graph: SignalGraph, b: int) -> dict:
    drawing = _DRAWING.get(int(graph.kind[b]))
    return dict(drawing[1]) if drawing is not None else dict(spec_of(graph.kind[b]).dot_shape)


def _feeders(graph: SignalGraph) -> np.ndarray:
    """For each single-input block, the block feeding it (-1 if none); summers keep -1."""
    feeder = np.full(graph.n_blocks, -1, dtype=np.int64)
    single = kind_is(graph.kind[graph.dst], "inputs", Inputs.ONE)
    feeder[graph.dst[single]] = graph.src[single]
    return feeder


# ------------------------------------------------------------------ one node's mesocircuit

_BUNDLE_LIST = 3  # a bundle of at most this many unlike blocks lists each one's label; larger ones summarize


def _bundle_keys(graph: SignalGraph, blocks: np.ndarray, inside: np.ndarray) -> list:
    """Per drawn block, the box it is drawn in (blocks with equal keys share one box): a node's
    delay cells and the gains reading them, by source node (one delay line per source, as the
    paper's figures draw them; a gain that reads the arriving signal directly belongs there too),
    its links by (source node, latency), and the neighbours' blocks by (node, kind, role). Every
    other block is drawn alone."""
    kind, role = graph.kind, graph.role
    state_node = graph.plant.state_node
    is_cell = kind_is(kind, "storage", Storage.CELL)
    joins = kind_is(kind, "joins_nodes", True)
    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    is_plant = kind_is(kind, "inputs", Inputs.PLANT)
    lined = np.isin(role, [Role.R_GAIN, Role.M_GAIN, Role.K_GAIN])   # gains on a delay line (not a plant model's)

    def source_node(b: int) -> int:
        s = int(graph.source[b])
        return int(state_node[s]) if state_node is not None and 0 <= s < state_node.size else -1 - s

    keys = []
    for b in blocks.tolist():
        if is_plant[b]:
            keys.append(("alone", b))
        elif not inside[b]:
            keys.append(("outside", int(graph.node[b]), int(kind[b]), int(role[b])))
        elif is_cell[b] or (is_gain[b] and lined[b]):
            keys.append(("line", source_node(b)))
        elif joins[b]:
            keys.append(("links", source_node(b), int(graph.value[b])))
        else:
            keys.append(("alone", b))
    return keys


def _span(values) -> str:
    lo, hi = min(values), max(values)
    return str(lo) if lo == hi else f"{lo}..{hi}"


def _bundle_label(graph: SignalGraph, key: tuple, members: list[int], feeder: np.ndarray) -> str:
    """What a box of several blocks shows: a delay line's signals, cells and lags and, per gain
    letter, how many gains read it, their spectral indices and largest |value| (each value is in
    the tooltip); a bundle of links or summers its signals; else the members' labels (a few)."""
    kind = int(graph.kind[members[0]])
    if key[0] == "line":
        cells = [b for b in members if spec_of(graph.kind[b]).storage == Storage.CELL]
        gains = [b for b in members if spec_of(graph.kind[b]).value == ValueKind.GAIN]
        states = sorted({int(graph.source[b]) for b in members})
        sym = _DELTA_HAT if graph.provenance.method in (None, Method.SLS) else ("w" if graph.provenance.method == Method.MDESIGN
                                                                             else "x")
        rows = [f"{', '.join(f'{sym}{s}' for s in states)} from node {_node_name(graph, key[1])}"]
        if cells:
            rows.append(f"delay line: {len(cells)} × z⁻¹, lags {_span([int(graph.lag[b]) for b in cells])}")
        for role in sorted({int(graph.role[b]) for b in gains}):
            these = [b for b in gains if graph.role[b] == role]
            rows.append(f"{len(these)} gains {GAIN_LETTER.get(Role(role), 'G')}(k), k = "
                        f"{_span([int(graph.k[b]) for b in these])}, max |g| "
                        f"{float(np.max(np.abs(graph.value[these]))):.3g}")
        return "\\n".join(rows)
    if all(spec_of(graph.kind[b]).joins_nodes for b in members):   # links (the node's, or a neighbour's)
        carried = ", ".join(dict.fromkeys(_signal_symbol(graph, int(feeder[b])) if feeder[b] >= 0
                                          else f"s{int(graph.source[b])}" for b in members))
        ends = dict.fromkeys((_link_origin(graph, b, feeder), int(graph.node[b])) for b in members)
        lat = _span([int(graph.value[b]) for b in members])
        return f"{carried}: {', '.join(f'n{j}→n{i}' for j, i in ends)}\\nlatency {lat}"
    if spec_of(kind).evaluation == Evaluation.SUM and all(graph.kind[b] == kind for b in members):
        return "Σ " + ", ".join(_summer_dot(graph, b, feeder).removeprefix("Σ ") for b in members)
    labels = list(dict.fromkeys(_block_label(graph, b, feeder) for b in members))
    if len(labels) > _BUNDLE_LIST:
        labels = labels[:_BUNDLE_LIST - 1] + [f"… {len(labels) - _BUNDLE_LIST + 1} more"]
    return "\\n".join(labels)


def _node_view(graph: SignalGraph, node: int, classes: np.ndarray) -> graphviz.Digraph:
    inside = graph.node == node
    touches = inside[graph.src] | inside[graph.dst]
    edges = np.flatnonzero(touches)
    drawn = unique(np.r_[graph.src[edges], graph.dst[edges], np.flatnonzero(inside)]).astype(np.int64)
    feeder = _feeders(graph)
    is_actuator = kind_is(graph.kind, "part", Part.ACTUATOR)
    members_in = np.flatnonzero(inside)
    actuators = sorted(int(graph.index[b]) for b in members_in if is_actuator[b])
    dot = _new_digraph(f"node_{node}", _title(graph, f"mesocircuit of node {_node_name(graph, node)}", []))

    groups: dict[tuple, list[int]] = {}
    for b, key in zip(drawn.tolist(), _bundle_keys(graph, drawn, inside)):
        groups.setdefault(key, []).append(b)
    drawn_id = np.full(graph.n_blocks, -1, dtype=np.int64)   # block -> the drawn box (its first block)
    for members in groups.values():
        drawn_id[members] = members[0]
    plant_block, summed = kind_is(graph.kind, "inputs", Inputs.PLANT), kind_is(graph.kind, "inputs", Inputs.SUMMED)

    ident_of: dict[int, str] = {}

    def declare(target, key, members):
        first = members[0]
        if len(members) == 1:
            label, tooltip, ident = _block_label(graph, first, feeder), graph.block_name(first), f"b{first}"
        else:
            label, ident = _bundle_label(graph, key, members, feeder), f"bundle{first}"
            tooltip = "; ".join(graph.block_name(b) + (f" = {float(graph.value[b]):.6g}"
                                                       if spec_of(graph.kind[b]).value == ValueKind.GAIN else "")
                                       for b in members)
        ident_of[first] = ident
        shape = _block_shape(graph, first)
        if plant_block[first]:
            target.node(ident, label=label, tooltip="plant", id=ident, **shape)
        elif not inside[first]:
            target.node(ident, label=f"{label}\\n(node {_node_name(graph, int(graph.node[first]))})", tooltip=tooltip,
                        id=ident, shape="box", style="filled,dashed", fillcolor="gray96", fontsize="8",
                        height="0.25", margin="0.04,0.02")
        else:
            if len(members) > 1 and key[0] == "line":
                shape = dict(shape="box", style="filled", fillcolor="white", margin="0.08,0.04")
            target.node(ident, label=label, tooltip=tooltip, id=ident, **shape)

    with dot.subgraph(name=f"cluster_node_{node}") as cluster:
        acted = f"actuated: {', '.join(f'u{p}' for p in actuators)}" if actuators else "unactuated"
        cluster.attr(label=f"node {_node_name(graph, node)} ({acted})", style="rounded,filled",
                     fillcolor=_CONTROLLER_FILL, color="darkgreen", id=f"cluster_node_{node}")
        for key, members in groups.items():
            if inside[members[0]]:
                declare(cluster, key, members)
    for key, members in groups.items():
        if not inside[members[0]]:
            declare(dot, key, members)

    # one drawn edge per pair of boxes; the wires inside a bundle (a delay line's chain) are not drawn
    src_box, dst_box = drawn_id[graph.src[edges]], drawn_id[graph.dst[edges]]
    keep = src_box != dst_box
    edges, src_box, dst_box = edges[keep], src_box[keep], dst_box[keep]
    order = np.lexsort((edges, dst_box, src_box))
    pair = src_box[order] * graph.n_blocks + dst_box[order]
    starts = np.r_[0, np.flatnonzero(np.diff(pair)) + 1] if pair.size else np.zeros(0, dtype=np.int64)
    ends = np.r_[starts[1:], pair.size]
    for lo, hi in zip(starts.tolist(), ends.tolist()):
        wires = edges[order[lo:hi]]
        e = int(wires[0])
        src, dst = int(graph.src[e]), int(graph.dst[e])
        s_id, d_id = ident_of[int(drawn_id[src])], ident_of[int(drawn_id[dst])]
        cls = min((EdgeClass(int(c)) for c in classes[wires]), key=_CLASS_PRIORITY.index)
        attrs = _edge_attrs(int(cls))
        if wires.size == 1:
            attrs["tooltip"] = (f"{graph.port_name(src, int(graph.src_port[e]), True)} → "
                                f"{graph.port_name(dst, int(graph.dst_port[e]), False)} ({_CLASS_TEXT[cls]})")
            attrs["id"] = f"e{e}"
        else:
            attrs["tooltip"] = f"{wires.size} wires ({_CLASS_TEXT[cls]})"
            attrs["id"] = f"e{e}x{wires.size}"
            attrs["penwidth"] = "2"
        if summed[dst]:
            signs = set(np.sign(graph.sign[wires]).tolist())
            attrs["headlabel"] = "±" if len(signs) > 1 else ("+" if signs == {1} else "−")
        if plant_block[src]:
            attrs["taillabel"] = _plant_ports(graph, src, wires, True)
        if plant_block[dst]:
            attrs["headlabel"] = _plant_ports(graph, dst, wires, False)
        dot.edge(s_id, d_id, **attrs)
    notes = ["node, state (x), actuator (u) indices are 0-based",
             "one box per source node: its delay line (z⁻¹ cells, lag by lag) and the gains",
             "  R(k) / M(k) / K reading it (each gain and value in the box's tooltip)",
             "thick arrow: several wires (one per gain or state) drawn as one",
             f"Σ: summer (+/− on its inputs); {_DELTA_HAT}: estimated disturbance",
             "dashed boxes: blocks of neighbouring nodes"]
    _add_legend(dot, notes, _present_classes(classes[np.flatnonzero(touches)]))
    return dot


# ------------------------------------------------------------------ the network view

def _network_view(graph: SignalGraph, classes: np.ndarray) -> graphviz.Digraph:
    n_nodes = graph.n_nodes
    if n_nodes > MAX_NETWORK_NODES:
        raise InputError(
            f"the graph has {n_nodes} network nodes; a full network drawing is refused above "
            f"{MAX_NETWORK_NODES} (unreadable, and slow for Graphviz to lay out). Draw one node's "
            f"mesocircuit instead with --node I (to_dot(graph, node=I)), I in 0..{n_nodes - 1}")
    kind, role, block_node = graph.kind, graph.role, graph.node.astype(np.int64)
    on_node = block_node >= 0

    def per_node(mask) -> np.ndarray:
        sel = mask & on_node
        return np.bincount(block_node[sel], minlength=n_nodes)[:n_nodes]

    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    gains = {letter: per_node(is_gain & (role == r))
             for letter, r in (("R", Role.R_GAIN), ("M", Role.M_GAIN), ("K", Role.K_GAIN))}
    other_gains = per_node(is_gain & ~np.isin(role, [Role.R_GAIN, Role.M_GAIN, Role.K_GAIN]))
    cells = per_node(kind_is(kind, "storage", Storage.CELL))
    links_in = per_node(kind_is(kind, "joins_nodes", True))
    state_node = graph.plant.state_node
    multi_state = state_node is not None and unique(state_node).size < state_node.size
    acts = np.flatnonzero(kind_is(kind, "part", Part.ACTUATOR))
    actuators: dict[int, list[int]] = {}
    for b in acts[np.lexsort((graph.index[acts], block_node[acts]))]:
        actuators.setdefault(int(block_node[b]), []).append(int(graph.index[b]))
    dot = _new_digraph("network", _title(graph, "mesocircuit network", [f"{n_nodes} nodes"]))
    links = _node_links(graph, classes)
    xy = _network_positions(graph, np.array(list(links), dtype=np.int64).reshape(-1, 2))
    if xy is not None:   # fixed positions (a ring's circle, a grid's rows): neato only draws the edges
        dot.attr("graph", layout="neato", splines="true", overlap="true")
    for i in range(n_nodes):
        acted = f"actuated: {', '.join(f'u{p}' for p in actuators[i])}" if i in actuators else "unactuated"
        gain_text = ", ".join(f"{int(c[i])} {letter}" for letter, c in gains.items() if c[i])
        if other_gains[i]:
            gain_text = ", ".join(filter(None, [gain_text, f"{int(other_gains[i])} other"]))
        rows = [acted, f"gains: {gain_text or '0'}", f"delay cells: {int(cells[i])}", f"links in: {int(links_in[i])}"]
        if multi_state:  # the node's cluster names every state it holds
            rows.insert(0, "states: " + ", ".join(f"x{j}" for j in np.flatnonzero(state_node == i)))
        summary = "\\n".join(rows)
        tooltip = f"node {i}: {summary.replace(chr(92) + 'n', '; ')}"
        with dot.subgraph(name=f"cluster_node_{i}") as cluster:
            if xy is None:
                cluster.attr(label=f"node {_node_name(graph, i)}", style="rounded,filled", fillcolor=_CONTROLLER_FILL,
                             color="darkgreen", id=f"cluster_node_{i}")
                cluster.node(f"node{i}", label=summary, shape="box", style="filled", fillcolor="white",
                             id=f"node{i}", tooltip=tooltip)
            else:   # neato draws a cluster as its one node's box: the node's own box is the green one
                cluster.attr(style="invis", id=f"cluster_node_{i}")
                cluster.node(f"node{i}", label=f"node {_node_name(graph, i)}\\n{summary}", shape="box",
                             style="rounded,filled", fillcolor=_CONTROLLER_FILL, color="darkgreen", id=f"node{i}",
                             tooltip=tooltip, pos=f"{xy[i, 0]:.3f},{xy[i, 1]:.3f}!")
    labelled = len(links) <= MAX_LABELLED_LINKS
    for (j, i), (cls, latencies, count) in links.items():
        attrs = _edge_attrs(int(cls))
        lat = ",".join(str(v) for v in latencies)
        if labelled:
            attrs["label"] = f"λ={lat}" + (f" ×{count}" if count > 1 else "")
        attrs["tooltip"] = (f"node {j} → node {i}: {count} link(s) (one per state of node {j} read), "
                            f"{_CLASS_TEXT[cls]}, latency {lat}")
        attrs["id"] = f"link_{j}_{i}"
        dot.edge(f"node{j}", f"node{i}", **attrs)
    notes = ["node, state (x), actuator (u) indices are 0-based",
             "one edge per (source node, reader node) pair;",
             "  λ=L: the link's latency is L steps;" if labelled else
             f"  its latency is in its tooltip (more than {MAX_LABELLED_LINKS} links: no edge labels);",
             "  ×k: the link carries k signals (k of the source node's states)",
             "gains: R (predictive), M (forward), K (static) blocks at the node"]
    present = sorted({cls for cls, _, _ in links.values()}, key=list(EdgeClass).index)
    origin = None if xy is None else (float(xy[:, 0].min()), float(xy[:, 1].min()) - _CELL_H)
    _add_legend(dot, notes, present, origin)
    return dot


_CELL_W, _CELL_H = 2.6, 1.7   # inches between neighbouring nodes' boxes in fixed layouts


def _coupling_pairs(graph: SignalGraph, link_pairs: np.ndarray) -> np.ndarray:
    """Undirected node pairs (u < v) the plant couples (A between nodes), else the controller's links."""
    plant, n_nodes = graph.plant, graph.n_nodes
    if plant.A is not None and plant.state_node is not None:
        coo = plant.A.tocoo()
        pairs = np.stack([plant.state_node[coo.row], plant.state_node[coo.col]], axis=1).astype(np.int64)
    elif plant.A is not None and plant.n_states == n_nodes:
        coo = plant.A.tocoo()
        pairs = np.stack([coo.row, coo.col], axis=1).astype(np.int64)
    else:
        pairs = link_pairs.astype(np.int64).reshape(-1, 2)
    pairs = np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1)
    return np.unique(pairs, axis=0) if pairs.size else pairs.reshape(0, 2)


def _network_positions(graph: SignalGraph, link_pairs: np.ndarray) -> np.ndarray | None:
    """Fixed positions (inches, n_nodes x 2) for the network view: a ring (every node of one
    connected coupling graph has two neighbours) on a circle in ring order, a grid (every coupling
    joins row neighbours i, i+1 or column neighbours i, i+cols) as its rows; None otherwise (dot
    lays the network out). Linear in the number of couplings."""
    n = graph.n_nodes
    pairs = _coupling_pairs(graph, link_pairs)
    if n < 3 or pairs.shape[0] == 0:
        return None
    degree = np.bincount(pairs.ravel(), minlength=n)
    if pairs.shape[0] == n and np.all(degree == 2):
        order = _ring_order(n, pairs)
        if order is not None:
            angle = np.empty(n)
            angle[order] = np.pi / 2 - 2 * np.pi * np.arange(n) / n   # node 0 on top, clockwise
            radius = max(n * _CELL_W / (2 * np.pi), _CELL_W)
            return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    # a lattice (diagonal chords allowed): every coupling within one row and one column; of the
    # widths that fit, the one nearest a square
    fits = []
    for cols in range(2, n):
        if n % cols == 0:
            (ru, cu), (rv, cv) = np.divmod(pairs[:, 0], cols), np.divmod(pairs[:, 1], cols)
            if np.all((np.abs(ru - rv) <= 1) & (np.abs(cu - cv) <= 1)) and np.any(ru != rv) and np.any(ru == rv):
                fits.append(cols)
    if fits:
        cols = min(fits, key=lambda c: (abs(np.log(c * c / n)), c))
        r, c = np.divmod(np.arange(n), cols)
        return np.stack([c * _CELL_W, -r * _CELL_H], axis=1).astype(float)
    return None


def _ring_order(n: int, pairs: np.ndarray) -> np.ndarray | None:
    """The nodes in ring order from node 0 (toward its lower-numbered neighbour's other side), or
    None when the degree-2 graph is several cycles."""
    nbrs = np.full((n, 2), -1, dtype=np.int64)
    fill = np.zeros(n, dtype=np.int64)
    for u, v in pairs.tolist():
        nbrs[u, fill[u]], nbrs[v, fill[v]] = v, u
        fill[u] += 1
        fill[v] += 1
    order, prev, cur = [0], -1, 0
    for _ in range(n - 1):
        a, b = nbrs[cur]
        nxt = int(min(a, b)) if prev < 0 else int(b if a == prev else a)
        if nxt == 0:
            return None
        order.append(nxt)
        prev, cur = cur, nxt
    return np.array(order, dtype=np.int64) if len(set(order)) == n else None


def _node_links(graph: SignalGraph, classes: np.ndarray) -> dict:
    """{(source node, reader node): (class, sorted latencies, link count)}, sorted by the pair."""
    is_link = kind_is(graph.kind, "joins_nodes", True)   # a sensing delay stays inside its node
    links = np.flatnonzero(is_link)
    if links.size == 0:
        return {}
    feeder_edge = np.full(graph.n_blocks, -1, dtype=np.int64)
    into = np.flatnonzero(is_link[graph.dst])
    feeder_edge[graph.dst[into]] = into
    state_node = graph.plant.state_node if graph.plant.state_node is not None else np.zeros(0, dtype=np.int64)
    out: dict = {}
    for b in links:
        b = int(b)
        e = int(feeder_edge[b])
        src = int(graph.source[b])
        if 0 <= src < state_node.size:
            j = int(state_node[src])
        elif e >= 0:
            j = int(graph.node[graph.src[e]])
        else:
            continue
        i = int(graph.node[b])
        cls = EdgeClass(int(classes[e])) if e >= 0 else EdgeClass.FORWARD
        prev = out.get((j, i))
        if prev is None:
            out[(j, i)] = (cls, {int(graph.value[b])}, 1)
        else:
            best = min(prev[0], cls, key=_CLASS_PRIORITY.index)
            out[(j, i)] = (best, prev[1] | {int(graph.value[b])}, prev[2] + 1)
    return {pair: (cls, sorted(lat), count) for pair, (cls, lat, count) in sorted(out.items())}
