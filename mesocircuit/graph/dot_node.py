"""The DOT drawing of one node's full mesocircuit (to_dot with `node`, graph/export_dot.py): its sensors, summers,
gains, delay lines and actuators inside the node's cluster, its links and its neighbours' blocks outside; a
source node's delay line and the gains reading it are drawn as one box."""

from __future__ import annotations

import graphviz
import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.core.methods import Method
from mesocircuit.graph.dot_blocks import (CLASS_TEXT, CLASS_PRIORITY, CONTROLLER_FILL, DELTA_HAT, summer_label, signal_symbol, link_origin, new_digraph, drawing_title, edge_attrs, present_classes, add_legend, node_name, plant_ports, block_label, block_shape, feeders)
from mesocircuit.graph.ir import EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, Evaluation, Inputs, Part, Storage, ValueKind, kind_is, spec_of

__all__ = ["node_view"]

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
        sym = DELTA_HAT if graph.provenance.method in (None, Method.SLS) else ("w" if graph.provenance.method == Method.MDESIGN
                                                                             else "x")
        rows = [f"{', '.join(f'{sym}{s}' for s in states)} from node {node_name(graph, key[1])}"]
        if cells:
            rows.append(f"delay line: {len(cells)} × z⁻¹, lags {_span([int(graph.lag[b]) for b in cells])}")
        for role in sorted({int(graph.role[b]) for b in gains}):
            these = [b for b in gains if graph.role[b] == role]
            rows.append(f"{len(these)} gains {GAIN_LETTER.get(Role(role), 'G')}(k), k = "
                        f"{_span([int(graph.k[b]) for b in these])}, max |g| "
                        f"{float(np.max(np.abs(graph.value[these]))):.3g}")
        return "\\n".join(rows)
    if all(spec_of(graph.kind[b]).joins_nodes for b in members):   # links (the node's, or a neighbour's)
        carried = ", ".join(dict.fromkeys(signal_symbol(graph, int(feeder[b])) if feeder[b] >= 0
                                          else f"s{int(graph.source[b])}" for b in members))
        ends = dict.fromkeys((link_origin(graph, b, feeder), int(graph.node[b])) for b in members)
        lat = _span([int(graph.value[b]) for b in members])
        return f"{carried}: {', '.join(f'n{j}→n{i}' for j, i in ends)}\\nlatency {lat}"
    if spec_of(kind).evaluation == Evaluation.SUM and all(graph.kind[b] == kind for b in members):
        return "Σ " + ", ".join(summer_label(graph, b, feeder).removeprefix("Σ ") for b in members)
    labels = list(dict.fromkeys(block_label(graph, b, feeder) for b in members))
    if len(labels) > _BUNDLE_LIST:
        labels = labels[:_BUNDLE_LIST - 1] + [f"… {len(labels) - _BUNDLE_LIST + 1} more"]
    return "\\n".join(labels)


def node_view(graph: SignalGraph, node: int, classes: np.ndarray) -> graphviz.Digraph:
    """One node's full mesocircuit (to_dot with `node`; `classes`: one EdgeClass per edge)."""
    inside = graph.node == node
    touches = inside[graph.src] | inside[graph.dst]
    edges = np.flatnonzero(touches)
    drawn = unique(np.r_[graph.src[edges], graph.dst[edges], np.flatnonzero(inside)]).astype(np.int64)
    feeder = feeders(graph)
    is_actuator = kind_is(graph.kind, "part", Part.ACTUATOR)
    members_in = np.flatnonzero(inside)
    actuators = sorted(int(graph.index[b]) for b in members_in if is_actuator[b])
    dot = new_digraph(f"node_{node}", drawing_title(graph, f"mesocircuit of node {node_name(graph, node)}", []))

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
            label, tooltip, ident = block_label(graph, first, feeder), graph.block_name(first), f"b{first}"
        else:
            label, ident = _bundle_label(graph, key, members, feeder), f"bundle{first}"
            tooltip = "; ".join(graph.block_name(b) + (f" = {float(graph.value[b]):.6g}"
                                                       if spec_of(graph.kind[b]).value == ValueKind.GAIN else "")
                                       for b in members)
        ident_of[first] = ident
        shape = block_shape(graph, first)
        if plant_block[first]:
            target.node(ident, label=label, tooltip="plant", id=ident, **shape)
        elif not inside[first]:
            target.node(ident, label=f"{label}\\n(node {node_name(graph, int(graph.node[first]))})", tooltip=tooltip,
                        id=ident, shape="box", style="filled,dashed", fillcolor="gray96", fontsize="8",
                        height="0.25", margin="0.04,0.02")
        else:
            if len(members) > 1 and key[0] == "line":
                shape = dict(shape="box", style="filled", fillcolor="white", margin="0.08,0.04")
            target.node(ident, label=label, tooltip=tooltip, id=ident, **shape)

    with dot.subgraph(name=f"cluster_node_{node}") as cluster:
        acted = f"actuated: {', '.join(f'u{p}' for p in actuators)}" if actuators else "unactuated"
        cluster.attr(label=f"node {node_name(graph, node)} ({acted})", style="rounded,filled",
                     fillcolor=CONTROLLER_FILL, color="darkgreen", id=f"cluster_node_{node}")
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
        cls = min((EdgeClass(int(c)) for c in classes[wires]), key=CLASS_PRIORITY.index)
        attrs = edge_attrs(int(cls))
        if wires.size == 1:
            attrs["tooltip"] = (f"{graph.port_name(src, int(graph.src_port[e]), True)} → "
                                f"{graph.port_name(dst, int(graph.dst_port[e]), False)} ({CLASS_TEXT[cls]})")
            attrs["id"] = f"e{e}"
        else:
            attrs["tooltip"] = f"{wires.size} wires ({CLASS_TEXT[cls]})"
            attrs["id"] = f"e{e}x{wires.size}"
            attrs["penwidth"] = "2"
        if summed[dst]:
            signs = set(np.sign(graph.sign[wires]).tolist())
            attrs["headlabel"] = "±" if len(signs) > 1 else ("+" if signs == {1} else "−")
        if plant_block[src]:
            attrs["taillabel"] = plant_ports(graph, src, wires, True)
        if plant_block[dst]:
            attrs["headlabel"] = plant_ports(graph, dst, wires, False)
        dot.edge(s_id, d_id, **attrs)
    notes = ["node, state (x), actuator (u) indices are 0-based",
             "one box per source node: its delay line (z⁻¹ cells, lag by lag) and the gains",
             "  R(k) / M(k) / K reading it (each gain and value in the box's tooltip)",
             "thick arrow: several wires (one per gain or state) drawn as one",
             f"Σ: summer (+/− on its inputs); {DELTA_HAT}: estimated disturbance",
             "dashed boxes: blocks of neighbouring nodes"]
    add_legend(dot, notes, present_classes(classes[np.flatnonzero(touches)]))
    return dot
