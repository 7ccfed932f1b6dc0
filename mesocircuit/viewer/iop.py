"""The viewer's drawing of the IOP controller u = Z^-1 Y y (realizations/iop.py), registered as that realization's
viewer hooks: its page data over the controller's signals u and y (the delay lines of both, the Y and Z gains), with
the links carrying u (communicative IFP) apart from those carrying y (sensor sharing), and its summary and legend."""

from __future__ import annotations

import html

import numpy as np

from mesocircuit.analysis.iop import classify_iop, iop_memory
from mesocircuit.core.methods import Realization
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role, SignalGraph
from mesocircuit.realizations.base import register_hook
from mesocircuit.realizations.output_feedback import measurement_of_graph
from mesocircuit.viewer.data import group_by_node
from mesocircuit.viewer.outfb import OutfbPageCircuit, channel_legend, check_lines
from mesocircuit.viewer.page import number_text

__all__ = ["IOPPageCircuit", "IOP_METHOD", "iop_summary_html", "iop_legend"]

IOP_METHOD = "iop-output-feedback"   # the viewer's (and the IOP report's) name of the method
_Y_READERS = (Role.L_GAIN, Role.Y_LINE, Role.Y_LINK)
_U_CARRIERS = (Role.LINE, Role.LINK)


def _action_of(graph: SignalGraph) -> np.ndarray:
    """Per block the actuator p' whose action it carries (-1 for none): a u cell or u link records no source,
    so its action is that of the summer u_p' at the head of its chain (realizations/iop._action_history)."""
    feeder = np.full(graph.n_blocks, -1, dtype=np.int64)
    feeder[graph.dst.astype(np.int64)] = graph.src
    u = np.full(graph.n_blocks, -1, dtype=np.int64)
    summers = (graph.kind == BlockKind.SUMMER) & (graph.role == Role.U)
    u[summers] = graph.index[summers]
    chain = np.flatnonzero(np.isin(graph.kind, (BlockKind.DELAY, BlockKind.LINK)) & np.isin(graph.role, _U_CARRIERS))
    for _ in range(chain.size + 1):   # one step along every chain per pass (a chain is at most T + 2 long)
        got = u[feeder[chain]]
        if np.array_equal(got, u[chain]):
            break
        u[chain] = got
    return u


class IOPPageCircuit(OutfbPageCircuit):
    """page_data of an IOP graph (its links and memory patches read as output feedback's), in the same
    schema, over the controller's signals: signal s is the action u_s for s < n_inputs and the measurement
    y_(s - n_inputs) otherwise (summary `n_sensors`, `sensor_node`; `signal`
    "u"). Links are keyed by (source node, reader, what they carry): u links (communicative IFP, `ifp` true)
    apart from y links (sensor sharing, `sharing` true). Gains are Y (on y, into u) and Z (on the node's own
    and other nodes' past actions, subtracted); C is the plant's measurement, not the controller's. The passes
    are classify_iop / iop_memory of the graph."""

    realization = Realization.IOP.value
    letters = {Role.L_GAIN: "Y", Role.Z_GAIN: "Z"}
    forward_letters = ("Y",)
    predictive_letters = ("Z",)
    channels = True

    def passes(self, graph, classification, mem):
        return (classify_iop(graph) if classification is None else classification,
                iop_memory(graph) if mem is None else mem)

    def signals(self, graph, facts: dict) -> dict:
        _, sensor_node = measurement_of_graph(graph)
        m = facts["n_inputs"]
        reads_y = np.isin(graph.role, _Y_READERS)
        action = _action_of(graph)
        signal = np.where(reads_y, m + graph.source.astype(np.int64),
                          np.where(graph.role == Role.Z_GAIN, graph.source.astype(np.int64), action))
        return dict(signal_node=np.concatenate([facts["actuator_node"], sensor_node]).astype(np.int64),
                    signal=signal, channel=reads_y.astype(np.int64), sensor_node=np.asarray(sensor_node))

    def gains(self, graph) -> np.ndarray:
        return np.flatnonzero((graph.kind == BlockKind.GAIN) & np.isin(graph.role, (Role.L_GAIN, Role.Z_GAIN))
                              & (graph.value != 0))

    def cells(self, mem) -> list:
        return (mem.cells_y + mem.cells_u).astype(int).tolist()

    def latency_offset(self, graph, facts: dict, keys, ns: int):
        # a u link sends the action its origin cell holds, u_p'(t-1): at another node the line starts at lag 1
        m = facts["n_inputs"]
        if not m:
            return 0
        sig, at = keys % ns, keys // ns
        return np.where((sig < m) & (at != facts["actuator_node"][np.minimum(sig, m - 1)]), 1, 0)

    def node_extras(self, facts: dict) -> dict:
        return {"sensors": group_by_node(facts["sensor_node"], facts["n_nodes"])}

    def summary(self, graph, facts: dict, cls) -> dict:
        return {"method": IOP_METHOD, "signal": "u", "n_sensors": int(facts["sensor_node"].size),
                "sensor_node": facts["sensor_node"].tolist(), "edge_classes": _iop_edge_classes(graph, cls)}


def _iop_edge_classes(graph: SignalGraph, cls) -> dict:
    """Edges per class derived from the wiring, with the edges into and out of y links (sensor sharing, on the
    forward path by classification) counted apart as `sensor_sharing`."""
    y_link = (graph.kind == BlockKind.LINK) & (graph.role == Role.Y_LINK)
    sharing = y_link[graph.src] | y_link[graph.dst]
    out = {c.name.lower(): int(np.count_nonzero((cls.derived == c) & ~sharing)) for c in EdgeClass}
    out["sensor_sharing"] = int(np.count_nonzero(sharing))
    return out


def iop_summary_html(data: dict) -> str:
    """The IOP report's headline numbers (analysis/iop_report.py's JSON report): measurement, the IOP objective,
    the four pathway counts allowed/realized, links by what they carry, edges by class, memory, causality,
    realization check, health; `data`: the page's summary (its "viewer.summary_html" hook)."""
    r, esc = data["report"], html.escape
    meas, problem, cost = r.get("measurement") or {}, r.get("problem") or {}, r.get("cost") or {}
    parts = [f"<h1>{esc(data['title'])}</h1>",
             f"<div>{data['n_nodes']} nodes, {data['n_states']} states, {len(data['actuator_node'])} actuators, "
             f"{data['n_sensors']} sensors (sensed {esc(str(meas.get('sensed', 'n/a')))}); method IOP output feedback "
             f"(u = Z<sup>&minus;1</sup> Y y)"
             + (f", T = {problem['horizon']}" if problem.get("horizon") is not None else "")
             + (f", {problem['taps']} plant taps" if problem.get("taps") is not None else "")
             + (f", &sigma;<sub>w</sub> = {number_text(meas['sigma_w'])}, &sigma;<sub>v</sub> = "
                f"{number_text(meas['sigma_v'])}" if "sigma_v" in meas else "") + "</div>",
             f"<div>H2 {number_text(cost.get('h2'))} (the IOP objective on the truncated plant)</div>"]
    pw = r.get("pathways") or {}
    allowed, realized = pw.get("allowed") or {}, pw.get("realized") or {}
    rows = "".join(f"<tr><th>{label}</th><td>{number_text(allowed.get(key))}</td><td>{number_text(realized.get(key))}"
                   f"</td></tr>" for key, label in (("forward", "forward"), ("predictive", "predictive IFP"),
                                                    ("communicative", "communicative IFP"),
                                                    ("sensor_sharing", "sensor sharing")))
    parts.append(f"<table><tr><th></th><th>allowed</th><th>realized</th></tr>{rows}</table>")
    links = pw.get("links") or {}
    parts.append(f"<div>links {number_text(links.get('u'))} carry u (communicative IFP), {number_text(links.get('y'))} "
                 f"carry y (sensor sharing)</div>")
    classes = data.get("edge_classes") or {}
    parts.append("<div>edges " + ", ".join(f"{esc(k.replace('_', ' '))} {v}" for k, v in classes.items()) + "</div>")
    mem = r.get("memory") or {}
    parts.append(f"<div>memory {number_text(mem.get('cells_total'))} cells ({number_text(mem.get('cells_y'))} y, "
                 f"{number_text(mem.get('cells_u'))} u) + {number_text(mem.get('link_elements'))} in links</div>")
    parts += check_lines(r)
    return "\n".join(parts)


def iop_legend() -> str:
    """The network's legend: links carrying u (communicative IFP) and y (sensor sharing) (its "viewer.legend" hook)."""
    return channel_legend("u")


register_hook(Realization.IOP, "viewer.circuit", IOPPageCircuit())
register_hook(Realization.IOP, "viewer.summary_html", iop_summary_html)
register_hook(Realization.IOP, "viewer.legend", iop_legend)
