"""Per-part facts whose sums (or maxima) are the whole-graph passes' results: edge classes,
pathway counts (realized and allowed), memory, the causality pass's read checks, the realization
check and the tolerance's price. Each is the whole-graph pass run on the part's halo graph and cut
to the part's nodes: a count of nodes is counted by the part owning the node, a count of pairs
(source, reader) by the reader's part, an edge by its destination's part."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis import check_causality, classify_edges, memory
from mesocircuit.analysis.realization import check_realization
from mesocircuit.analysis.structure import trace_chains
from mesocircuit.core.arrays import unique
from mesocircuit.graph.ir import EdgeClass
from mesocircuit.graph.kinds import ValueKind, kind_is
from mesocircuit.core.methods import Method, Realization

__all__ = ["PartFacts", "part_facts", "owned_edges"]


@dataclass(frozen=True, eq=False)
class PartFacts:
    """One part's share (see the module docstring). Pair counts are given as int64 keys
    (source node * N + reader node) only where a sum needs them; every other entry is a number."""

    p: int
    n_blocks: int
    n_edges: int
    class_counts: dict
    mismatched: int
    realized: dict
    realized_links: int
    allowed: dict
    allowed_links: int
    cells_per_node: tuple          # (global node ids, cells)
    cells_total: int
    link_elements: int
    signals_per_step: int
    redundancy: tuple              # (global source state ids, nodes storing it: this part's share)
    n_unavailable: int
    n_lag_mismatch: int
    per_k_R: np.ndarray | None
    per_k_M: np.ndarray | None
    tolerance_price: float
    gains_kept: int = 0
    gains_dropped: int = 0
    cost: float = 0.0


def owned_edges(graph, owned_block: np.ndarray) -> np.ndarray:
    """The edges a part owns: into one of its blocks, or from one of its blocks into the plant."""
    plant = graph.plant_block
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    to_plant = (dst == plant) if plant is not None else np.zeros(src.size, dtype=bool)
    return np.where(to_plant, owned_block[src], owned_block[dst])


def part_facts(graph, local, real, kept, blocks, edges, realization_check: bool) -> PartFacts:
    node_map = local.nodes
    owned_node = local.owned_node
    owned_block = np.where(graph.node >= 0, owned_node[np.maximum(graph.node, 0)], False)
    chains = trace_chains(graph)
    cls = classify_edges(graph, check=False, chains=chains)
    mine = owned_edges(graph, owned_block)
    counts = {c.name: int(np.count_nonzero(cls.edge_class[mine] == c)) for c in EdgeClass}
    mismatched = int(np.count_nonzero(np.isin(cls.mismatched, np.flatnonzero(mine))))
    realized, realized_links = _realized(graph, cls, chains, owned_block, node_map)
    allowed, allowed_links = _allowed(local.maps, graph.provenance.realization, owned_node, node_map)
    mem = memory(graph, chains=chains)
    own_nodes = np.flatnonzero(owned_node)
    own_links = owned_node[mem.link_reader]
    between = mem.link_from != mem.link_reader
    cell_owned = owned_node[mem.cell_node]
    read_owned = owned_node[mem.read_node]
    # redundancy: distinct (node, source) pairs among the part's cells and reads, per global source state
    n_nodes = graph.n_nodes
    keys = unique(np.concatenate([mem.cell_source[cell_owned] * n_nodes + mem.cell_node[cell_owned],
                                  mem.read_source[read_owned] * n_nodes + mem.read_node[read_owned]]))
    keys = keys[keys >= 0]
    src_state, count = np.unique(keys // n_nodes, return_counts=True)
    caus = check_causality(graph, max_loops=0, max_reads=None, chains=chains)
    n_unavail = sum(1 for r in caus.unavailable if owned_block[r.gain])
    n_mismatch = sum(1 for r in caus.lag_mismatch if owned_block[r.gain])
    per_k_R = per_k_M = None
    if realization_check:
        rep = check_realization(graph, local.maps, columns=local.owned_states_local, grouping="none")
        per_k_R, per_k_M = rep.per_k_R, rep.per_k_M
    price = _tolerance_price(local, kept, real)
    return PartFacts(p=local.p, n_blocks=int(blocks["kind"].size), n_edges=int(np.count_nonzero(edges["dst"] != -1)),
                     class_counts=counts, mismatched=mismatched, realized=realized, realized_links=realized_links,
                     allowed=allowed, allowed_links=allowed_links,
                     cells_per_node=(node_map[own_nodes], mem.cells_per_node[own_nodes]),
                     cells_total=int(np.count_nonzero(cell_owned)),
                     link_elements=int(mem.link_latency[own_links].sum()),
                     signals_per_step=int(np.count_nonzero(own_links & between)),
                     redundancy=(local.states[src_state], count), n_unavailable=n_unavail,
                     n_lag_mismatch=n_mismatch, per_k_R=per_k_R, per_k_M=per_k_M, tolerance_price=price)


def _pairs(a, b, n) -> np.ndarray:
    cross = a != b
    return unique(a[cross].astype(np.int64) * n + b[cross])


def _realized(graph, cls, chains, owned_block, node_map) -> tuple[dict, int]:
    """analysis.pathways' realized counts, for the gains at the part's nodes."""
    kind, node = graph.kind, graph.node
    nb = graph.n_blocks
    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    gains = np.flatnonzero(is_gain & (graph.value != 0) & owned_block)
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    out_of_gain = is_gain[src] & (graph.value[src] != 0)
    fwd_gain = np.zeros(nb, dtype=bool)
    pred_gain = np.zeros(nb, dtype=bool)
    fwd_gain[src[out_of_gain & (cls.edge_class == EdgeClass.FORWARD) & cls.drives_actuator[dst]]] = True
    pred_gain[src[out_of_gain & (cls.edge_class == EdgeClass.PREDICTIVE_IFP)]] = True
    forward = int(unique(node[gains[fwd_gain[gains]]]).size)
    predictive = int(unique(node[gains[pred_gain[gains]]]).size)
    root = chains.root[gains]
    ok = root >= 0
    reader, root = node[gains[ok]], root[ok]
    source_node = node[root]
    on_ifp = cls.feedback_signal[gains[ok]]
    n = graph.n_nodes
    comm = int(_pairs(source_node[on_ifp], reader[on_ifp], n).size)
    links = int(_pairs(source_node, reader, n).size)
    return {"forward": forward, "predictive_ifp": predictive, "communicative_ifp": comm}, links


def _allowed(maps, realization, owned_node, node_map) -> tuple[dict, int]:
    """analysis.pathways' allowed counts (from the supports), for the rows at the part's nodes."""
    if realization == Realization.PLANT_MODEL:
        raise NotImplementedError("the partitioned allowed counts do not cover the plant-model realization yet")
    plant = maps.plant
    T = maps.horizon
    act_node, state_node = np.asarray(plant.actuator_node), np.asarray(plant.state_node)
    if maps.method == Method.LQR:
        raise NotImplementedError("LQR is not partitioned (its gain is dense)")
    support_M = [maps.support_M(k) for k in range(T + 1)]
    support_R = [maps.support_R(k) for k in range(2, T + 1)] if maps.method == Method.SLS else []
    m_rows, r_rows, readers, sources = [], [], [], []
    for masks, row_node, rows_out in ((support_M, act_node, m_rows), (support_R, state_node, r_rows)):
        for mask in masks:
            coo = sp.coo_array(mask)
            reader = row_node[coo.row]
            own = owned_node[reader]
            rows_out.append(reader[own])
            readers.append(reader[own])
            sources.append(state_node[coo.col][own])
    cat = (lambda parts: np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64))
    n = plant.n_nodes
    links = int(_pairs(cat(sources), cat(readers), n).size)
    comm = links if maps.method == Method.SLS else 0
    return {"forward": int(unique(cat(m_rows)).size), "predictive_ifp": int(unique(cat(r_rows)).size),
            "communicative_ifp": comm}, links


def _tolerance_price(local, kept, real) -> float:
    """compiler's realization error (largest |response - designed map|, k <= T) over the part's impulses."""
    from mesocircuit.synthesis.approx_local import designed_response

    maps = local.maps
    T = maps.horizon
    R, M = designed_response(maps, real)
    want_R = [sp.csr_array(r.T) for r in R]
    want_M = [sp.csr_array(x.T) for x in M]
    own = np.zeros(maps.n_states, dtype=bool)
    own[local.owned_states_local] = True
    err = 0.0
    for j0, j1, X, U in real.response(maps.plant.A, maps.plant.B, kept, T, T):
        rows = np.flatnonzero(own[j0:j1])
        if rows.size == 0:
            continue
        for k in range(T + 1):
            for got, want in ((X[k], want_R[k]), (U[k], want_M[k])):
                diff = sp.csr_array(sp.csr_array(got)[rows] - want[j0:j1][rows])
                err = max(err, float(np.abs(diff.data).max(initial=0.0)))
    return err
