"""How a SignalGraph's pieces are drawn in DOT, shared by the node view (graph/dot_node.py) and the network view
(graph/dot_network.py): the edge classes' styles and legend, each block kind's label and shape, a drawing's
title and the names of nodes."""

from __future__ import annotations

import graphviz
import numpy as np

from mesocircuit.graph.ir import BlockKind, EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, Evaluation, Inputs, kind_is, spec_of
from mesocircuit.graph.styles import EDGE_CLASS_STYLE

__all__ = ["EDGE_STYLE", "CLASS_TEXT", "CLASS_PRIORITY", "CONTROLLER_FILL", "DELTA_HAT", "summer_label", "signal_symbol", "link_origin", "new_digraph", "drawing_title", "edge_attrs", "present_classes", "add_legend", "node_name", "plant_ports", "block_label", "block_shape", "feeders"]

# the colours come from the one table the figures and the viewer read too (graph/styles.py)
EDGE_STYLE: dict[EdgeClass, dict[str, str]] = {
    cls: {"color": style.dot_color, "style": "dashed" if style.dashed else "solid"}
    for cls, style in EDGE_CLASS_STYLE.items()}
CLASS_TEXT = {
    EdgeClass.FORWARD: "forward path",
    EdgeClass.PREDICTIVE_IFP: "predictive IFP",
    EdgeClass.COMMUNICATIVE_IFP: "communicative IFP",
    EdgeClass.PLANT: "plant (physical)",
}
# when several links join the same pair of nodes, the drawn edge takes the most internal class
CLASS_PRIORITY = (EdgeClass.COMMUNICATIVE_IFP, EdgeClass.PREDICTIVE_IFP, EdgeClass.FORWARD, EdgeClass.PLANT)
CONTROLLER_FILL = "#e5f5e0"  # the paper's light green box around each local controller
DELTA_HAT, _X_HAT = "δ\u0302", "x\u0302"


# ------------------------------------------------------------------ how each built-in kind is drawn

def summer_label(graph, b, feeder):
    """A summer's label: Σ and the signal it forms (δ̂i, x̂i, ui, βi, yi)."""
    role, idx = Role(int(graph.role[b])), int(graph.index[b])
    what = {Role.DELTA: f"{DELTA_HAT}{idx}", Role.XHAT: f"{_X_HAT}{idx}", Role.U: f"u{idx}",
            Role.BETA: f"β{idx}", Role.Y: f"y{idx}"}.get(role, "")
    return f"Σ {what}".strip()


def _gain_dot(graph, b, feeder):
    role = Role(int(graph.role[b]))
    if role == Role.A_GAIN:   # the plant model's entries: A[i, j] on x_j(t-1), B[i, p] on u_p(t-1)
        return f"A[{int(graph.index[b])},{int(graph.source[b])}] {float(graph.value[b]):.3g}"
    if role == Role.B_GAIN:
        return f"B[{int(graph.index[b])},{int(graph.k[b])}] {float(graph.value[b]):.3g}"
    return f"{GAIN_LETTER.get(role, 'G')}({int(graph.k[b])}) {float(graph.value[b]):.3g}"


def signal_symbol(graph, feeder_block: int) -> str:
    """What a link carries, named after the block feeding it (δ̂ in SLS, w in M-Design, x in LQR)."""
    kind, role = int(graph.kind[feeder_block]), Role(int(graph.role[feeder_block]))
    idx = int(graph.index[feeder_block])
    if spec_of(kind).evaluation == Evaluation.SUM and role == Role.DELTA:
        return f"{DELTA_HAT}{idx}"
    if spec_of(kind).evaluation == Evaluation.SUM and role == Role.U:
        return f"u{idx}"
    if spec_of(kind).evaluation == Evaluation.SUM and role in (Role.BETA, Role.Y):   # output feedback
        return f"{'β' if role == Role.BETA else 'y'}{idx}"
    symbol = spec_of(kind).symbol
    if symbol is not None:
        return f"{symbol}{idx}"
    return f"s{int(graph.source[feeder_block])}"


def link_origin(graph, b, feeder) -> int:
    """The node a link's signal comes from."""
    src = int(graph.source[b])
    # a y link's source is a sensor, not a state: its origin is the node of the measurement summer feeding it
    by_feeder = feeder[b] >= 0 and (src < 0 or int(graph.role[b]) == Role.Y_LINK)
    return int(graph.node[int(feeder[b])]) if by_feeder else graph.source_node_of(b)


def _sense_dot(graph, b, feeder):
    return f"sensing delay\\nlatency {int(graph.value[b])}"


def _link_dot(graph, b, feeder):
    src = int(graph.source[b])
    carried = signal_symbol(graph, int(feeder[b])) if feeder[b] >= 0 else f"s{src}"
    return f"{carried}: n{link_origin(graph, b, feeder)}→n{int(graph.node[b])}\\nlatency {int(graph.value[b])}"


_WHITE = dict(style="filled", fillcolor="white")
# kind -> (label(graph, b, feeder), node attributes); a registered kind draws as it declares
_DRAWING = {
    BlockKind.SENSOR: (lambda g, b, f: f"x{int(g.index[b])}", dict(shape="invhouse", **_WHITE)),
    BlockKind.DIST_SENSOR: (lambda g, b, f: f"w{int(g.index[b])}", dict(shape="invhouse", **_WHITE)),
    BlockKind.ACTUATOR: (lambda g, b, f: f"u{int(g.index[b])}", dict(shape="house", **_WHITE)),
    BlockKind.SUMMER: (summer_label, dict(shape="circle", **_WHITE, margin="0.02")),
    BlockKind.GAIN: (_gain_dot, dict(shape="box", style="rounded,filled", fillcolor="white")),
    BlockKind.DELAY: (lambda g, b, f: "z⁻¹", dict(shape="square", **_WHITE, margin="0.02")),
    BlockKind.LINK: (_link_dot, dict(shape="cds", **_WHITE)),
    BlockKind.SENSE: (_sense_dot, dict(shape="cds", **_WHITE)),
    BlockKind.PLANT: (lambda g, b, f: "plant", dict(shape="box3d", style="filled", fillcolor="gray92")),
}
_DRAWING = {int(k): v for k, v in _DRAWING.items()}


def new_digraph(name: str, title: str) -> graphviz.Digraph:
    """An empty left-to-right drawing named `name` with `title` on top, in the drawings' fonts."""
    dot = graphviz.Digraph(name=name, engine="dot")
    dot.attr("graph", rankdir="LR", fontname="Helvetica", fontsize="12", labelloc="t", label=title,
             newrank="true")
    dot.attr("node", fontname="Helvetica", fontsize="10")
    dot.attr("edge", fontname="Helvetica", fontsize="9", arrowsize="0.6")
    return dot


def drawing_title(graph: SignalGraph, what: str, extra: list[str]) -> str:
    """A drawing's title: `what`, then the graph's method, horizon and `extra` facts."""
    prov = graph.provenance
    facts = [prov.method] if prov.method is not None else []
    if prov.horizon is not None:
        facts.append(f"T = {prov.horizon}")
    facts += extra
    return f"{what} ({', '.join(facts)}); names are 0-based" if facts else f"{what}; names are 0-based"


def edge_attrs(cls: int) -> dict[str, str]:
    """The DOT attributes (colour, dash) of an edge of class `cls`, a fresh dict to add to."""
    return dict(EDGE_STYLE[EdgeClass(cls)])


def present_classes(classes: np.ndarray) -> list[EdgeClass]:
    """The edge classes among `classes`, in the legend's order."""
    there = set(np.unique(np.asarray(classes, dtype=np.int64)).tolist())
    return [cls for cls in EdgeClass if int(cls) in there]


def add_legend(dot: graphviz.Digraph, notes: list[str], present, origin=None) -> None:
    """The legend: one sample line per edge class the drawing contains (`present`), then `notes`;
    pinned below `origin` (inches, top left) in a drawing with fixed positions."""
    def at(dx: float, dy: float) -> dict:
        return {} if origin is None else {"pos": f"{origin[0] + dx:.3f},{origin[1] - dy:.3f}!"}

    with dot.subgraph(name="cluster_legend") as leg:
        leg.attr(label="legend", style="rounded", color="gray70", fontsize="10", id="cluster_legend")
        for row, cls in enumerate(present):
            tail, head = f"legend_{int(cls)}_from", f"legend_{int(cls)}_to"
            leg.node(tail, label="", shape="point", width="0.05", **at(0.0, 0.3 * row + 0.3))
            leg.node(head, label=CLASS_TEXT[cls], shape="plaintext", **at(1.6, 0.3 * row + 0.3))
            leg.edge(tail, head, **edge_attrs(int(cls)))
        leg.node("legend_notes", label="\\l".join(notes) + "\\l", shape="plaintext",
                 **at(2.4, 0.3 * len(present) + 0.09 * len(notes) + 0.4))


def node_name(graph: SignalGraph, i: int) -> str:
    """Node i as drawn: its index, and its label when the plant names its nodes (and the name is not
    the index itself)."""
    labels = getattr(graph.plant, "node_labels", None)
    if labels is None or i >= len(labels) or str(labels[i]) == str(i):
        return str(i)
    return f"{i} ({_dot_text(str(labels[i]))})"


def _dot_text(text: str) -> str:
    """A user's text inside a DOT label: backslashes are escapes there, so they are doubled."""
    return text.replace("\\", "\\\\")


def plant_ports(graph: SignalGraph, plant: int, wires: np.ndarray, output: bool) -> str:
    """The plant block's port names the `wires` leave (`output`) or enter, comma-separated."""
    ports = graph.src_port[wires] if output else graph.dst_port[wires]
    names = dict.fromkeys(graph.port_name(plant, int(p), output).removeprefix("plant.") for p in ports)
    return ",".join(names)


def block_label(graph: SignalGraph, b: int, feeder: np.ndarray) -> str:
    """Block b's label as drawn (a built-in kind's drawing, else the kind's declared dot_label, else its name)."""
    drawing = _DRAWING.get(int(graph.kind[b]))
    if drawing is not None:
        return drawing[0](graph, b, feeder)
    declared = spec_of(graph.kind[b]).dot_label
    return graph.block_name(b) if declared is None else declared(graph, b, feeder)


def block_shape(graph: SignalGraph, b: int) -> dict:
    """Block b's DOT node attributes (a built-in kind's drawing, else the kind's declared dot_shape)."""
    drawing = _DRAWING.get(int(graph.kind[b]))
    return dict(drawing[1]) if drawing is not None else dict(spec_of(graph.kind[b]).dot_shape)


def feeders(graph: SignalGraph) -> np.ndarray:
    """For each single-input block, the block feeding it (-1 if none); summers keep -1."""
    feeder = np.full(graph.n_blocks, -1, dtype=np.int64)
    single = kind_is(graph.kind[graph.dst], "inputs", Inputs.ONE)
    feeder[graph.dst[single]] = graph.src[single]
    return feeder
