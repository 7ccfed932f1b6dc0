"""What the HTML viewer embeds: a compact, deterministic JSON description of a compiled graph (network
layout, links with their latency and the gains they carry, per-node counts and memory, every gain)
from which the page draws the network, each node's circuit, memory patch and equations lazily.

Only the graph IR and the analysis passes are read (never R, M directly), so a graph read back from
JSON is shown the same way. One builder (`page_data`) writes every circuit's page; what differs between
circuits (which blocks are gains and links, the signals they carry, the passes, the memory patches) it asks
the graph's realization through its "viewer.circuit" hook (realizations/base.hook_for), state feedback's
answers (`PageCircuit`) being the default. Arrays are stored column-wise (one list per field) to keep
10^3-node files a few MB; gain values are rounded to 6 significant digits (the page is for looking, the
JSON report is for numbers).
"""

from __future__ import annotations

import numpy as np

from mesocircuit.analysis.classify import EdgeClassification, classify_edges
from mesocircuit.analysis.memory import MemoryReport, memory
from mesocircuit.core.arrays import unique
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, kind_is
from mesocircuit.graph.styles import edge_class_hex
from mesocircuit.realizations.base import hook_for
from mesocircuit.viewer.layout import first_node, grid_shape, layout_kind, node_layout

__all__ = ["page_data", "page_circuit", "PageCircuit", "STATE_FEEDBACK", "group_by_node"]

# the gain letter and the signal each method's gains read (conventions section 4)
_LETTER = {int(r): letter for r, letter in GAIN_LETTER.items()}   # R, M, K; a plant model's A, B; N, L
_SIGNAL = {"sls": "dhat", "mdesign": "w", "lqr": "x"}


def _sig_list(values: np.ndarray) -> list[float]:
    """Every entry to 6 significant digits, as floats that print the same on every machine (plain floats, no
    NumPy scalars per entry: 10^6 gains in about a second)."""
    return list(map(float, map("{:.6g}".format, np.asarray(values, dtype=float).tolist())))


def _graph_facts(graph: SignalGraph) -> dict:
    """The graph metadata the viewer needs, in one place (sizes, node maps, method, plant A)."""
    plant = graph.plant
    n_states = int(graph.n_states)
    state_node = plant.state_node if plant.state_node is not None else np.arange(n_states)
    actuator_node = plant.actuator_node if plant.actuator_node is not None else np.zeros(0, dtype=np.int64)
    labels = getattr(plant, "node_labels", None)
    return dict(n_nodes=int(graph.n_nodes), n_states=n_states, n_inputs=int(graph.n_inputs),
                state_node=np.asarray(state_node, dtype=np.int64),
                actuator_node=np.asarray(actuator_node, dtype=np.int64),
                method=str(graph.method or "sls"), A=plant.A, labels=labels)


def _topology_edges(graph: SignalGraph, facts: dict, link_pairs: np.ndarray) -> np.ndarray:
    """Undirected node pairs (u < v) to lay out: the plant's coupling (A between nodes) when the graph
    carries A, else the links the controller uses. (Adding the controller's d-hop links to a plant ring
    would hide the ring and cost a general layout.)"""
    state_node = facts["state_node"]
    A = facts["A"]
    if A is not None:
        import scipy.sparse as sp

        coo = sp.coo_array(A)
        allp = np.stack([state_node[coo.row], state_node[coo.col]], axis=1)
    else:
        allp = link_pairs.reshape(-1, 2)
    allp = allp.astype(np.int64)
    allp = allp[allp[:, 0] != allp[:, 1]]
    allp = np.sort(allp, axis=1)
    return np.unique(allp, axis=0) if allp.size else allp.reshape(0, 2)


class PageCircuit:
    """What `page_data` asks a circuit for; these are state feedback's answers (every realization of
    state-feedback maps). A realization drawn its own way registers an instance of a subclass as its
    "viewer.circuit" hook (realizations/base.register_hook), e.g. output feedback (viewer/outfb.py).

    Signal s of the page is what a gain or link reads: the state x_s's (or its disturbance's) here.
    `forward_letters` / `predictive_letters`: the gain letters that make a node forward / predictive;
    `channels`: its links come in two kinds keyed apart (the links table then has a `sharing` column)."""

    realization = None   # the realization whose hook this is (None: the default)
    letters: dict = {}   # gain letters of the circuit's own, by role (over graph/kinds.GAIN_LETTER's)
    forward_letters = ("M", "K")
    predictive_letters = ("R", "A", "B")   # R gains, or a plant model's A x + B u
    channels = False

    def passes(self, graph, classification, mem):
        """(edge classification, memory) of the graph: the given ones, else computed here."""
        cls = classification if classification is not None else classify_edges(graph, check=False)
        return cls, (mem if mem is not None else memory(graph))

    def signals(self, graph, facts: dict) -> dict:
        """The node of each signal (`signal_node`), and per block the signal it carries (`signal`, -1 for
        none) and its link channel (`channel`, 0 or 1), with any facts of the circuit's own."""
        return dict(signal_node=facts["state_node"], signal=graph.source.astype(np.int64),
                    channel=np.zeros(graph.n_blocks, dtype=np.int64))

    def gains(self, graph) -> np.ndarray:
        """The block ids of the gains the page lists (nonzero ones)."""
        return np.flatnonzero(kind_is(graph.kind, "value", "gain") & (graph.value != 0))

    def links(self, graph, facts: dict, cls, mem) -> tuple:
        """(link block ids, the node each link's signal is made at, whether each carries communicative IFP)
        of the links between two nodes."""
        node = graph.node.astype(np.int64)
        links = np.flatnonzero(kind_is(graph.kind, "storage", "link"))
        l_reader, l_state = node[links], facts["signal"][links]
        l_src = np.where(l_state >= 0, facts["state_node"][np.maximum(l_state, 0)], -1)
        if mem.link_from is not None:   # where each link's signal is made (a plant model's u_p: source -1)
            made = np.full(graph.n_blocks, -1, dtype=np.int64)
            made[mem.link_block] = mem.link_from
            l_src = np.where(made[links] >= 0, made[links], l_src)
        # network links join two nodes; a latency-s sensing element (a link inside one node) is memory
        cross = (l_src >= 0) & (l_src != l_reader)
        return links[cross], l_src[cross], cls.ifp_links[links[cross]]

    def cells(self, mem) -> list:
        """Delay cells per node."""
        return [int(v) for v in mem.cells_per_node]

    def patch_sources(self, graph, facts: dict, mem, gains, links) -> tuple:
        """(signals per node `ns`, cell keys node * ns + signal, cell lags, further keys a patch shows,
        keys whose first entry gives a patch's latency, those latencies) of the memory patches."""
        ns = max(facts["n_states"], 1)
        read_key = mem.read_node.astype(np.int64) * ns + mem.read_source
        return (ns, mem.cell_node.astype(np.int64) * ns + mem.cell_source, mem.cell_lag, read_key, read_key,
                mem.read_latency)

    def latency_offset(self, graph, facts: dict, keys, ns: int):
        """What to add to each patch's latency (lags counting from another instant than the link's)."""
        return 0

    def node_extras(self, facts: dict) -> dict:
        """Per-node columns of the circuit's own."""
        return {}

    def summary(self, graph, facts: dict, cls) -> dict:
        """The summary's circuit-specific fields: the method's name, the signal its gains read, and its own."""
        return {"method": facts["method"], "signal": _SIGNAL.get(facts["method"], "dhat")}


STATE_FEEDBACK = PageCircuit()


def page_circuit(graph) -> PageCircuit:
    """The PageCircuit of `graph`'s realization (its "viewer.circuit" hook; a SignalGraph or a realization's
    name, None: state feedback's)."""
    return STATE_FEEDBACK if graph is None else hook_for(graph, "viewer.circuit", STATE_FEEDBACK)


def page_data(graph: SignalGraph, report: dict, title: str, classification: EdgeClassification | None = None,
              mem: MemoryReport | None = None) -> dict:
    """The two JSON objects the page embeds (see module docstring): `summary` (network, per-node facts,
    report), parsed at load, and `detail` (memory patches and gains), parsed when a node is opened, with
    `realization` (the circuit's realization, whose hooks draw its summary; None: state feedback's).
    `report` is the CLI's report dict; `classification` and `mem` are the graph's passes (its circuit's:
    classify_outfb / outfb_memory for output feedback), or None to compute them."""
    circuit = page_circuit(graph)
    facts = _graph_facts(graph)
    facts.update(circuit.signals(graph, facts))
    cls, mem = circuit.passes(graph, classification, mem)
    n_nodes = facts["n_nodes"]
    gains = circuit.gains(graph)
    g_node, g_sig = graph.node[gains].astype(np.int64), facts["signal"][gains]
    letter = {**_LETTER, **{int(r): v for r, v in circuit.letters.items()}}
    g_letter = np.array([letter.get(int(r), "G") for r in graph.role[gains]], dtype=object)
    links, l_src, l_ifp = circuit.links(graph, facts, cls, mem)
    net_links = _network_links(graph, facts, gains, links, l_src, l_ifp)
    if not circuit.channels:
        del net_links["sharing"]
    link_pairs = np.stack([net_links["source"], net_links["target"]], axis=1).astype(np.int64).reshape(-1, 2)
    topo_edges = _topology_edges(graph, facts, link_pairs)
    plant_name = (report.get("plant") or {}).get("name") if isinstance(report, dict) else None
    shape = grid_shape(plant_name, n_nodes, topo_edges)
    xy = node_layout(n_nodes, topo_edges, shape=shape)

    actuated = np.zeros(n_nodes, dtype=bool)
    actuated[facts["actuator_node"]] = True
    fwd = np.zeros(n_nodes, dtype=bool)
    fwd[g_node[np.isin(g_letter, circuit.forward_letters)]] = True
    pred = np.zeros(n_nodes, dtype=bool)
    pred[g_node[np.isin(g_letter, circuit.predictive_letters)]] = True
    used, ifp, target = (np.asarray(net_links[k], dtype=t) for k, t in (("gains", np.int64), ("ifp", bool),
                                                                            ("target", np.int64)))
    labels = facts["labels"]
    nodes = {
        "x": xy[:, 0].tolist(), "y": xy[:, 1].tolist(),
        "label": [str(labels[i]) if labels is not None else str(i) for i in range(n_nodes)],
        "actuated": actuated.astype(int).tolist(), "forward": (fwd & actuated).astype(int).tolist(),
        "predictive": pred.astype(int).tolist(),
        "communicative_in": np.bincount(target[(used > 0) & ifp], minlength=n_nodes).tolist(),
        "sharing_in": np.bincount(target[(used > 0) & ~ifp], minlength=n_nodes).tolist(), "cells": circuit.cells(mem),
        "states": group_by_node(facts["state_node"], n_nodes),
        "actuators": group_by_node(facts["actuator_node"], n_nodes), **circuit.node_extras(facts),
    }
    summary = {
        "schema": "mesocircuit.viewer/1", "title": title, "n_nodes": n_nodes, "n_states": facts["n_states"],
        "state_node": facts["state_node"].tolist(), "actuator_node": facts["actuator_node"].tolist(),
        "nodes": nodes, "links": net_links, "layout": layout_kind(n_nodes, topo_edges, shape),
        "first_node": first_node(actuated, link_pairs[:, 0], link_pairs[:, 1], n_nodes), "report": report,
        "edge_colors": edge_class_hex(),   # the DOT export's and the figures' colours (graph/styles.py)
        **circuit.summary(graph, facts, cls),
    }
    # the per-node detail is parsed by the page only when a node is first opened
    detail = {"patch": _patches(graph, facts, circuit, mem, gains, links),
              "gains": _gains_table(graph, gains, g_node, g_letter, g_sig, n_nodes)}
    return {"summary": summary, "detail": detail, "realization": circuit.realization}


def _network_links(graph: SignalGraph, facts: dict, gains, links, l_src, l_ifp) -> dict:
    """The network's links, column-wise: one per (source node, reader, channel), its smallest latency, whether
    any of its links carries communicative IFP, the signals it carries (`states`), and the gains at the
    reader whose signal is made at the source node (`gains`, `max_gain`); `sharing`: its channel is 1."""
    nn = max(facts["n_nodes"], 1)
    node, signal_node = graph.node.astype(np.int64), facts["signal_node"]
    l_sig = facts["signal"][links]
    keys, inverse = np.unique((l_src * nn + node[links]) * 2 + facts["channel"][links], return_inverse=True)
    latency = np.full(keys.size, np.iinfo(np.int64).max)
    np.minimum.at(latency, inverse, graph.value[links].astype(np.int64))
    ifp = np.zeros(keys.size, dtype=bool)
    np.logical_or.at(ifp, inverse, l_ifp)
    # gains carried: gains at the reader whose source signal is made at the link's source node
    g_sig = facts["signal"][gains]
    g_src = np.where(g_sig >= 0, signal_node[np.maximum(g_sig, 0)], -1)
    g_key = np.where(g_src >= 0, (g_src * nn + node[gains]) * 2 + facts["channel"][gains], -1)
    at = np.clip(np.searchsorted(keys, g_key), 0, max(keys.size - 1, 0))
    carried = (keys[at] == g_key) if keys.size else np.zeros(g_key.size, dtype=bool)
    n_carried = np.bincount(at[carried], minlength=keys.size)
    max_carried = np.zeros(keys.size)
    np.maximum.at(max_carried, at[carried], np.abs(graph.value[gains])[carried])
    order = np.lexsort((l_sig, inverse))
    bounds = np.searchsorted(inverse[order], np.arange(keys.size + 1))
    pair = keys // 2
    return {"source": (pair // nn).tolist(), "target": (pair % nn).tolist(), "latency": latency.tolist(),
            "ifp": ifp.tolist(), "sharing": (keys % 2).astype(bool).tolist(), "gains": n_carried.tolist(),
            "max_gain": _sig_list(max_carried),
            "states": [sorted(set(l_sig[order[bounds[i]:bounds[i + 1]]].tolist())) for i in range(keys.size)]}


def _patches(graph: SignalGraph, facts: dict, circuit: PageCircuit, mem, gains, links) -> dict:
    """The memory patch runs: per (node, signal) the lags held in delay cells at the node, and the latency of
    the patch's first lag (its link's; 0 at home)."""
    ns, cell_key, cell_lag, shown, via_key, via_latency = circuit.patch_sources(graph, facts, mem, gains, links)
    cell_lag = np.asarray(cell_lag)
    pkeys = unique(np.concatenate([cell_key, shown]))
    vk, first = np.unique(via_key, return_index=True)
    at = np.clip(np.searchsorted(vk, pkeys), 0, max(vk.size - 1, 0))
    hit = (vk[at] == pkeys) if vk.size else np.zeros(pkeys.size, dtype=bool)
    latency = np.where(hit, np.asarray(via_latency)[first[at]] if vk.size else 0, 0).astype(np.int64)
    latency = latency + circuit.latency_offset(graph, facts, pkeys, ns)
    corder = np.lexsort((cell_lag, cell_key))
    return {"node": (pkeys // ns).tolist(), "source": (pkeys % ns).tolist(), "latency": latency.tolist(),
            "held": _runs_per_patch(cell_key[corder], cell_lag[corder], pkeys)}


def group_by_node(owner: np.ndarray, n_nodes: int) -> list[list[int]]:
    """For each node the indices (states or actuators) it owns."""
    out: list[list[int]] = [[] for _ in range(n_nodes)]
    for idx, v in enumerate(owner.tolist()):
        if 0 <= v < n_nodes:
            out[v].append(idx)
    return out


def _runs_per_patch(keys: np.ndarray, lags: np.ndarray, patch_keys: np.ndarray) -> list[list[list[int]]]:
    """Per patch key (sorted), its lags as [lo, hi] runs (a delay line is one run); `keys`, `lags` are
    the cells sorted by (key, lag). Vectorized over all cells: one list slice per patch."""
    if lags.size == 0:
        return [[] for _ in range(patch_keys.size)]
    lags = lags.astype(np.int64)
    breaks = np.flatnonzero((np.diff(keys) != 0) | (np.diff(lags) != 1))
    starts, ends = np.r_[0, breaks + 1], np.r_[breaks, lags.size - 1]
    runs = np.stack([lags[starts], lags[ends]], axis=1).tolist()
    first = np.searchsorted(np.searchsorted(patch_keys, keys[starts]), np.arange(patch_keys.size + 1))
    return [runs[first[i]:first[i + 1]] for i in range(patch_keys.size)]


def _gains_table(graph, gains, g_node, g_letter, g_src, n_nodes: int) -> dict:
    """The page's gain table, sorted by node (node v's gains are start[v] .. start[v + 1] - 1), then
    letter, row, source signal and k; `g_*` give each gain's node, map letter and source signal. Rows and
    sources are written as differences from the entry before (`row_step`, `source_step`: mostly 0 in
    that order) and the lag, when it is k minus one constant for every gain, as that constant
    (`lag_is_k_minus`; else `lag`): at 10^4 nodes this is 11 MB less page than whole indices."""
    order = np.lexsort((graph.k[gains], g_src, graph.index[gains], g_letter.astype(str), g_node))
    row = graph.index[gains][order].astype(np.int64)
    source = np.asarray(g_src, dtype=np.int64)[order]
    k = graph.k[gains][order].astype(np.int64)
    lag = graph.lag[gains][order].astype(np.int64)
    out = {
        "start": np.searchsorted(g_node[order], np.arange(n_nodes + 1)).tolist(),
        "letter": "".join(g_letter[order].tolist()),
        "row_step": np.diff(row, prepend=0).tolist(), "source_step": np.diff(source, prepend=0).tolist(),
        "k": k.tolist(), "value": _sig_list(graph.value[gains][order]),
    }
    shift = k - lag
    if shift.size and np.all(shift == shift[0]):
        out["lag_is_k_minus"] = int(shift[0])
    else:
        out["lag"] = lag.tolist()
    return out
