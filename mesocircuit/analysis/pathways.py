"""Pathway counts at the paper's granularity (conventions section 5), allowed (constraint supports)
and realized (gains in the graph):

  forward            actuated nodes with a nonzero M (or K) row
  predictive_ifp     nodes with a nonzero x-hat (some R(k), k >= 2, gain)
  communicative_ifp  ordered node pairs (j -> i), j != i, where node i reads delta-hat_j

`links` counts every cross-node pair read, whatever the signal (for LQR and M-Design the links carry
the sensed x or w: forward information, not communicative IFPs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis.classify import EdgeClassification, classify_edges
from mesocircuit.analysis.structure import Chains, check_maps, trace_chains
from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import EdgeClass, SignalGraph
from mesocircuit.graph.kinds import ValueKind, kind_is
from mesocircuit.core.methods import METHODS, Method, Realization

__all__ = ["PathwayCounts", "count_pathways", "PATHWAYS", "ifp_ratio"]

PATHWAYS = ("forward", "predictive_ifp", "communicative_ifp")


@dataclass(frozen=True, eq=False)
class PathwayCounts:
    """`allowed` / `realized`: {forward, predictive_ifp, communicative_ifp} -> count; `ratio`:
    {allowed, realized} -> (predictive + communicative) / forward (inf when there is no forward
    path but some IFP, 0 when there is neither); `links`: {allowed, realized} -> cross-node pairs
    read; `method` of the graph (None when unknown). Allowed counts (and their ratio and links)
    are None when no maps were given: they come from the constraint supports, which only the maps
    hold."""

    allowed: dict | None
    realized: dict
    ratio: dict
    links: dict
    method: str | None


def ifp_ratio(forward: int, predictive: int, communicative: int) -> float:
    """Internal feedback pathways per forward path, (predictive + communicative) / forward (inf when
    there is IFP but no forward path): the "IFP / forward" row of both text reports."""
    ifp = predictive + communicative
    if forward == 0:
        return math.inf if ifp else 0.0
    return ifp / forward


def _ratio(counts: dict | None) -> float | None:
    if counts is None:
        return None
    return ifp_ratio(counts["forward"], counts["predictive_ifp"], counts["communicative_ifp"])


def count_pathways(graph: SignalGraph, maps=None, *, classification: EdgeClassification | None = None,
                   chains: Chains | None = None) -> PathwayCounts:
    """Realized counts from the graph; allowed counts from `maps` (the ClosedLoopMaps the graph was
    compiled from; None: unavailable). `classification` / `chains`: earlier passes' results, if at hand."""
    chains = trace_chains(graph) if chains is None else chains
    if classification is None:
        classification = classify_edges(graph, check=False, chains=chains)
    realized, realized_links = _realized(graph, classification, chains)
    if maps is not None:
        allowed, allowed_links = _allowed(check_maps(graph, maps, "count_pathways"), graph.provenance.realization)
    else:
        allowed, allowed_links = None, None
    method = graph.method if graph.method is not None else (None if maps is None else maps.method)
    return PathwayCounts(allowed=allowed, realized=realized,
                         ratio={"allowed": _ratio(allowed), "realized": _ratio(realized)},
                         links={"allowed": allowed_links, "realized": realized_links}, method=method)


def _unique_pairs(a: np.ndarray, b: np.ndarray, n: int) -> int:
    cross = a != b
    return int(unique(a[cross].astype(np.int64) * n + b[cross]).size)


def _realized(graph: SignalGraph, cls: EdgeClassification, chains: Chains) -> tuple[dict, int]:
    """From the graph's nonzero gains: where each gain's output goes and which signal it reads."""
    kind, node = graph.kind, graph.node
    nb = graph.n_blocks
    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    gains = np.flatnonzero(is_gain & (graph.value != 0))
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    out_of_gain = is_gain[src] & (graph.value[src] != 0)
    edge_class = cls.edge_class
    fwd_gain = np.zeros(nb, dtype=bool)
    pred_gain = np.zeros(nb, dtype=bool)
    fwd_gain[src[out_of_gain & (edge_class == EdgeClass.FORWARD) & cls.drives_actuator[dst]]] = True
    pred_gain[src[out_of_gain & (edge_class == EdgeClass.PREDICTIVE_IFP)]] = True
    n_nodes = graph.n_nodes
    forward = int(unique(node[gains[fwd_gain[gains]]]).size)
    predictive = int(unique(node[gains[pred_gain[gains]]]).size)
    root = chains.root[gains]
    ok = root >= 0
    reader, root = node[gains[ok]], root[ok]
    source_node = node[root]
    # the signal read is internal feedback when its chain starts downstream of a loop summer (delta-hat)
    on_ifp = cls.feedback_signal[gains[ok]]
    comm = _unique_pairs(source_node[on_ifp], reader[on_ifp], n_nodes)
    links = _unique_pairs(source_node, reader, n_nodes)
    return {"forward": forward, "predictive_ifp": predictive, "communicative_ifp": comm}, links


def _allowed(maps, realization=None) -> tuple[dict, int]:
    """From the constraint supports of the maps the graph was compiled from, as the realization builds
    them (None: the method's default). The plant model (conventions section 8) has no R gains: its nodes
    predict with the model A x + B u (every state with a row in A or B), its links carry delta-hat for
    M (communicative), the neighbours' states for A (sensor sharing) and the actions for B where the
    actuator lives at another node (an efference copy: communicative)."""
    if maps.method not in METHODS:
        raise InputError(f"unknown method {maps.method!r} in the maps; expected one of {', '.join(METHODS)}")
    plant = maps.plant
    T = maps.horizon
    n_nodes = plant.n_nodes
    act_node, state_node = np.asarray(plant.actuator_node), np.asarray(plant.state_node)
    m_rows, m_pairs = [], []
    r_rows, r_pairs = [], []
    if maps.method == Method.LQR:
        support_M = [sp.csr_array(maps.K != 0) if maps.K is not None else maps.support_M(1)]
        support_R = []
    else:
        support_M = [maps.support_M(k) for k in range(T + 1)]
        # R(1) = I cancels in z R - I; M-Design realizes no R at all
        support_R = [maps.support_R(k) for k in range(2, T + 1)] if maps.method == Method.SLS else []
    for mask in support_M:
        coo = sp.coo_array(mask)
        m_rows.append(act_node[coo.row])
        m_pairs.append((act_node[coo.row], state_node[coo.col]))
    for mask in support_R:
        coo = sp.coo_array(mask)
        r_rows.append(state_node[coo.row])
        r_pairs.append((state_node[coo.row], state_node[coo.col]))
    cat = (lambda parts: np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64))
    if maps.method == Method.SLS and realization == Realization.PLANT_MODEL:
        A, B = sp.coo_array(sp.csr_array(plant.A)), sp.coo_array(sp.csr_array(plant.B))
        ifp = m_pairs + [(state_node[B.row], act_node[B.col])]
        predictive = int(unique(state_node[np.concatenate([A.row, B.row]).astype(np.int64)]).size)
        every = ifp + [(state_node[A.row], state_node[A.col])]
        comm = _unique_pairs(cat([p[1] for p in ifp]), cat([p[0] for p in ifp]), n_nodes)
        links = _unique_pairs(cat([p[1] for p in every]), cat([p[0] for p in every]), n_nodes)
        return {"forward": int(unique(cat(m_rows)).size), "predictive_ifp": predictive, "communicative_ifp": comm}, links
    forward = int(unique(cat(m_rows)).size)
    predictive = int(unique(cat(r_rows)).size)
    pairs = m_pairs + r_pairs
    reader = cat([p[0] for p in pairs])
    source = cat([p[1] for p in pairs])
    links = _unique_pairs(source, reader, n_nodes)
    comm = links if maps.method == Method.SLS else 0
    return {"forward": forward, "predictive_ifp": predictive, "communicative_ifp": comm}, links
