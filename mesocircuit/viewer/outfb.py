"""The viewer's drawing of an output-feedback controller (conventions section 9; realizations/output_feedback.py),
registered as that realization's viewer hooks: its page data over the controller's signals beta and y, with the
links carrying beta (communicative IFP) apart from those carrying y (sensor sharing), and its summary and legend."""

from __future__ import annotations

import html

import numpy as np

from mesocircuit.analysis.outfb import classify_outfb, outfb_memory
from mesocircuit.core.methods import Realization
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role, SignalGraph
from mesocircuit.graph.styles import edge_class_hex
from mesocircuit.realizations.base import register_hook
from mesocircuit.realizations.output_feedback import measurement_of_graph
from mesocircuit.viewer.data import PageCircuit, group_by_node
from mesocircuit.viewer.page import causality_line, health_line, number_text

__all__ = ["OutfbPageCircuit", "OUTFB_METHOD", "outfb_summary_html", "outfb_legend"]

OUTFB_METHOD = "sls-output-feedback"   # the viewer's (and the outfb report's) name of the method


class OutfbPageCircuit(PageCircuit):
    """page_data of an output-feedback graph, in the same schema, over the controller's signals: signal s
    is beta_s for s < n_states and y_(s - n_states), measurement s - n_states, otherwise (summary
    `n_sensors`, `sensor_node`; `signal` "beta"). Links are keyed by (source node, reader, what they carry),
    so a pair of nodes sharing both beta (communicative IFP, `ifp` true) and y (sensor sharing, `sharing`
    true) shows two links; `states` lists the signals a link carries. Gains are R, M, N, L (C is the plant's
    measurement, not the controller's); the passes are classify_outfb / outfb_memory of the graph."""

    realization = Realization.OUTPUT_FEEDBACK.value
    forward_letters = ("M", "L")
    predictive_letters = ("R",)
    channels = True

    def passes(self, graph, classification, mem):
        return (classify_outfb(graph) if classification is None else classification,
                outfb_memory(graph) if mem is None else mem)

    def signals(self, graph, facts: dict) -> dict:
        _, sensor_node = measurement_of_graph(graph)
        reads_y = np.isin(graph.role, (Role.N_GAIN, Role.L_GAIN, Role.Y_LINE, Role.Y_LINK))
        # the signal a block carries: beta_j -> j, y_q -> n + q
        return dict(signal_node=np.concatenate([facts["state_node"], sensor_node]).astype(np.int64),
                    signal=graph.source.astype(np.int64) + np.where(reads_y, facts["n_states"], 0),
                    channel=reads_y.astype(np.int64), sensor_node=sensor_node)

    def gains(self, graph) -> np.ndarray:
        return np.flatnonzero((graph.kind == BlockKind.GAIN) & np.isin(graph.role, (
            Role.R_GAIN, Role.M_GAIN, Role.N_GAIN, Role.L_GAIN)) & (graph.value != 0))

    def links(self, graph, facts: dict, cls, mem) -> tuple:
        # links between nodes (a sensing element, role SENSE, is a link inside its node: memory, not a network link)
        links = np.flatnonzero((graph.kind == BlockKind.LINK) & np.isin(graph.role, (Role.LINK, Role.Y_LINK)))
        return links, facts["signal_node"][facts["signal"][links]], facts["channel"][links] == 0

    def cells(self, mem) -> list:
        return (mem.cells_beta + mem.cells_y).astype(int).tolist()

    def patch_sources(self, graph, facts: dict, mem, gains, links) -> tuple:
        # per (node, signal) the lags its delay cells hold; latency: the link's, 0 at home
        ns = max(facts["signal_node"].size, 1)
        node, signal = graph.node.astype(np.int64), facts["signal"]
        cells = np.flatnonzero((graph.kind == BlockKind.DELAY) & np.isin(graph.role, (Role.LINE, Role.Y_LINE)))
        return (ns, node[cells] * ns + signal[cells], graph.lag[cells].astype(np.int64),
                node[gains] * ns + signal[gains], node[links] * ns + signal[links], graph.value[links])

    def latency_offset(self, graph, facts: dict, keys, ns: int):
        # lags on y count from y_q itself: a measurement arrives s (the sensing delay) later than its link says
        return np.where(keys % ns >= facts["n_states"], int(graph.provenance.sense_delay or 0), 0)

    def node_extras(self, facts: dict) -> dict:
        return {"sensors": group_by_node(facts["sensor_node"], facts["n_nodes"])}

    def summary(self, graph, facts: dict, cls) -> dict:
        return {"method": OUTFB_METHOD, "signal": "beta", "n_sensors": int(facts["sensor_node"].size),
                "sensor_node": facts["sensor_node"].tolist(), "edge_classes": _outfb_edge_classes(graph, cls)}


def _outfb_edge_classes(graph: SignalGraph, cls) -> dict:
    """Edges per class derived from the wiring, with the edges into and out of y links (sensor sharing, on
    the forward path by classification) counted apart as `sensor_sharing`."""
    y_link = (graph.kind == BlockKind.LINK) & (graph.role == Role.Y_LINK)
    sharing = y_link[graph.src] | y_link[graph.dst]
    out = {c.name.lower(): int(np.count_nonzero((cls.derived == c) & ~sharing)) for c in EdgeClass}
    out["sensor_sharing"] = int(np.count_nonzero(sharing))
    return out


def outfb_summary_html(data: dict) -> str:
    """The output-feedback report's headline numbers (analysis/outfb.py's JSON report): measurement, cost
    against the centralized optimum, the four pathway counts allowed/realized (sensor sharing its own row),
    links by what they carry, edges by class, memory, causality, realization check, health; `data`: the page's
    summary (its "viewer.summary_html" hook)."""
    r, esc = data["report"], html.escape
    meas, problem, cost = r.get("measurement") or {}, r.get("problem") or {}, r.get("cost") or {}
    parts = [f"<h1>{esc(data['title'])}</h1>",
             f"<div>{data['n_nodes']} nodes, {data['n_states']} states, {len(data['actuator_node'])} actuators, "
             f"{data['n_sensors']} sensors (sensed {esc(str(meas.get('sensed', 'n/a')))}); method output feedback"
             + (f", T = {problem['horizon']}" if problem.get("horizon") is not None else "")
             + (f", &sigma;<sub>w</sub> = {number_text(meas['sigma_w'])}, &sigma;<sub>v</sub> = {number_text(meas['sigma_v'])}"
                if "sigma_v" in meas else "") + "</div>",
             f"<div>H2 {number_text(cost.get('h2'))} &middot; centralized optimum {number_text(cost.get('reference'))} &middot; "
             f"normalized <b>{number_text(cost.get('normalized'))}</b></div>"]
    pw = r.get("pathways") or {}
    allowed, realized = pw.get("allowed") or {}, pw.get("realized") or {}
    rows = "".join(f"<tr><th>{label}</th><td>{number_text(allowed.get(key))}</td><td>{number_text(realized.get(key))}</td></tr>"
                   for key, label in (("forward", "forward"), ("predictive", "predictive IFP"),
                                      ("communicative", "communicative IFP"), ("sensor_sharing", "sensor sharing")))
    parts.append(f"<table><tr><th></th><th>allowed</th><th>realized</th></tr>{rows}</table>")
    links = pw.get("links") or {}
    parts.append(f"<div>links {number_text(links.get('beta'))} carry &beta; (communicative IFP), {number_text(links.get('y'))} "
                 f"carry y (sensor sharing)</div>")
    classes = data.get("edge_classes") or {}
    parts.append("<div>edges " + ", ".join(f"{esc(k.replace('_', ' '))} {v}" for k, v in classes.items()) + "</div>")
    mem = r.get("memory") or {}
    parts.append(f"<div>memory {number_text(mem.get('cells_total'))} cells ({number_text(mem.get('cells_beta'))} &beta;, "
                 f"{number_text(mem.get('cells_y'))} y) + {number_text(mem.get('link_elements'))} in links"
                 + (f" ({number_text(mem['sense_elements'])} of them in sensing elements)" if mem.get("sense_elements") else "")
                 + "</div>")
    parts += check_lines(r)
    return "\n".join(parts)


def check_lines(r: dict) -> list:
    """The summary's causality, realization-check and health lines of an output-measuring circuit (impulses
    in w and in v), shared by output feedback's page and the IOP's (viewer/iop.py)."""
    parts = [causality_line((r.get("causality") or {}).get("ok"))]
    real = r.get("realization") or {}
    if real.get("max_error") is not None:
        parts.append(f"<div>realization check max error {number_text(real['max_error'])} (impulses in w &rarr; R, M; "
                     f"in v &rarr; N, L)</div>")
    return parts + health_line(r.get("health"))


def channel_legend(carried: str) -> str:
    """The network's legend of a circuit whose links carry `carried` (HTML; communicative IFP) or y (sensor
    sharing), as output feedback's and the IOP's pages draw them."""
    colour = edge_class_hex()   # the DOT export's and the figures' edge colours (graph/styles.py)
    ifp, plain = colour["communicative_ifp"], colour["forward"]
    return (f'links:<span style="border-top:2px dashed {ifp}"></span>{carried} (communicative IFP)\n'
            f'<span style="border-top:2px solid {plain}"></span>y (sensor sharing) &middot; nodes: green = actuated '
            '&middot; width = largest gain carried')


def outfb_legend() -> str:
    """The network's legend: links carrying beta (communicative IFP) and y (sensor sharing) (its "viewer.legend" hook)."""
    return channel_legend("&beta;")


register_hook(Realization.OUTPUT_FEEDBACK, "viewer.circuit", OutfbPageCircuit())
register_hook(Realization.OUTPUT_FEEDBACK, "viewer.summary_html", outfb_summary_html)
register_hook(Realization.OUTPUT_FEEDBACK, "viewer.legend", outfb_legend)
