"""Edge classification from structure (conventions section 5), checked against the compiler's intent.

Rules, in terms of wiring only:
  PLANT             an edge touching the plant block (physical, not controller).
  COMMUNICATIVE_IFP an edge into or out of a link whose signal depends on internal feedback: the root
                    of its chain is reachable from a summer with a -1 input (a delta-hat summer).
  PREDICTIVE_IFP    a -1 summer input (x-hat -> delta-hat), or an edge whose destination reaches such
                    an input but no actuator without entering a loop summer again (a measured signal,
                    out of a block whose kind is part of sensing, is followed into the loop summer it
                    feeds: the edge into a sensing delay is classified as the sensor's edge would be).
  FORWARD           every other controller edge (sensor -> actuator paths).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.structure import (Chains, Reachability, controller_edges, loop_summers, negative_inputs,
                                            reaches, trace_chains)
from mesocircuit.core.errors import MesocircuitError
from mesocircuit.graph.ir import EdgeClass, SignalGraph
from mesocircuit.graph.kinds import Part, Storage, kind_is

__all__ = ["EdgeClassification", "ClassificationMismatch", "classify_edges"]


class ClassificationMismatch(MesocircuitError, AssertionError):
    """The structural class of some edges differs from the class the compiler recorded (a compiler bug)."""

    def __init__(self, message: str, edges: np.ndarray):
        super().__init__(message)
        self.edges = edges


@dataclass(frozen=True, eq=False)
class EdgeClassification:
    """`edge_class[e]` (EdgeClass values) from structure; `mismatched` lists edges whose recorded
    intent differs; `ifp_links` marks link blocks carrying internal feedback; `counts` maps each
    EdgeClass name to its number of edges. Per block: `feedback_signal` (the signal it carries
    starts downstream of a loop summer, i.e. depends on internal feedback) and `drives_actuator`
    (it reaches an actuator without entering a loop summer)."""

    edge_class: np.ndarray
    mismatched: np.ndarray
    ifp_links: np.ndarray
    counts: dict
    feedback_signal: np.ndarray
    drives_actuator: np.ndarray

    def of(self, cls: EdgeClass) -> np.ndarray:
        return np.flatnonzero(self.edge_class == cls)


def classify_edges(graph: SignalGraph, check: bool = True, *, chains: Chains | None = None) -> EdgeClassification:
    """Classify every edge from the wiring; with `check`, raise ClassificationMismatch where the
    compiler's `intent` disagrees. `chains`: trace_chains(graph), if already computed."""
    result = _classify(graph, trace_chains(graph) if chains is None else chains)
    if check and result.mismatched.size:
        raise ClassificationMismatch(_mismatch_message(graph, result), result.mismatched)
    return result


def _classify(graph: SignalGraph, chains: Chains) -> EdgeClassification:
    nb, kind = graph.n_blocks, graph.kind
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    ctrl = controller_edges(graph)
    neg = negative_inputs(graph)
    loops = loop_summers(graph)
    # reachability without passing *into* a loop summer: a signal that does is re-estimated there; a
    # measurement (out of a sensing block: a sensor, or the sensing delay that brings it late) is compared
    # there instead, so the sensing path takes the class of the delta-hat summer it feeds
    sensing = kind_is(kind, "part", Part.SENSOR)
    open_ = ctrl & (~loops[dst] | sensing[src])
    feeds_neg = np.zeros(nb, dtype=bool)
    feeds_neg[src[neg]] = True
    upstream = Reachability(nb, src[open_], dst[open_])
    reach_pred = upstream.of(feeds_neg)
    reach_act = upstream.of(kind_is(kind, "part", Part.ACTUATOR))
    del upstream
    # a link carries internal feedback when its signal is downstream of a loop summer
    after_loop = reaches(nb, src[ctrl], dst[ctrl], loops, reverse=False)
    links = kind_is(kind, "storage", Storage.LINK)
    root = chains.root
    feedback_signal = (root >= 0) & after_loop[np.maximum(root, 0)]
    ifp_links = links & feedback_signal

    cls = np.full(src.size, EdgeClass.FORWARD, dtype=np.int8)
    pred = neg | (reach_pred[dst] & ~reach_act[dst])
    cls[ctrl & pred] = EdgeClass.PREDICTIVE_IFP
    cls[ctrl & (ifp_links[src] | ifp_links[dst])] = EdgeClass.COMMUNICATIVE_IFP
    cls[~ctrl] = EdgeClass.PLANT
    mismatched = np.flatnonzero(cls != graph.intent)
    counts = {c.name: int(np.count_nonzero(cls == c)) for c in EdgeClass}
    for arr in (cls, mismatched, ifp_links, feedback_signal, reach_act):
        arr.setflags(write=False)
    return EdgeClassification(edge_class=cls, mismatched=mismatched, ifp_links=ifp_links, counts=counts,
                              feedback_signal=feedback_signal, drives_actuator=reach_act)


def _mismatch_message(graph: SignalGraph, result: EdgeClassification, show: int = 5) -> str:
    lines = []
    for e in result.mismatched[:show]:
        s, d = int(graph.src[e]), int(graph.dst[e])
        lines.append(f"edge {int(e)}: {graph.port_name(s, int(graph.src_port[e]), True)} -> "
                     f"{graph.port_name(d, int(graph.dst_port[e]), False)}: structure says "
                     f"{EdgeClass(int(result.edge_class[e])).name}, the compiler intended "
                     f"{EdgeClass(int(graph.intent[e])).name}")
    more = result.mismatched.size - min(show, result.mismatched.size)
    tail = f"\n  ... and {more} more" if more else ""
    return (f"edge classification disagrees with the compiler's intent on {result.mismatched.size} edge(s) "
            f"(a compiler bug: the graph's wiring does not match the pathway it was meant to be):\n  "
            + "\n  ".join(lines) + tail)
