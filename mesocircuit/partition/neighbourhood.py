"""One node's neighbourhood as a small SignalGraph, cut from per-part tables (partition/tables.py):
the node's blocks, every block one edge away from them (in its own part or across a boundary link),
the plant block when it is wired to them, and those edges. Block and edge numbering is canonical (by
what the blocks are, not where they came from), so a sharded folder and the whole graph cut into one
part give the same graph bit for bit; node, state and actuator numbers stay the whole plant's.

`folder_neighbourhood` reads only the manifest, the node's part and the blocks tables of the parts at
the other end of its boundary links; `graph_neighbourhood` does the same on a whole graph in memory."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import BlockKind, GraphBuilder, Role
from mesocircuit.graph.meta import PlantInfo, Provenance
from mesocircuit.partition.shards import load_manifest, read_blocks, read_part
from mesocircuit.partition.tables import BLOCK_COLUMNS, EXTERNAL, PLANT, part_tables

__all__ = ["folder_neighbourhood", "graph_neighbourhood", "part_of_node", "plant_arrays"]

# the provenance a neighbourhood carries: what both a folder's manifest and a whole graph know
_PROVENANCE_FIELDS = ("method", "horizon", "locality", "comm_speed", "act_delay", "tol", "realization")


def part_of_node(manifest: dict, node: int) -> int:
    """The part owning `node` (InputError when it is not a node of the plant)."""
    n_nodes = int(manifest["plant"]["n_nodes"])
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= node < n_nodes:
        raise InputError(f"--node {node} is out of range: the graph has nodes 0..{n_nodes - 1} (0-based)")
    order = np.asarray(manifest["partition"]["order"], dtype=np.int64)
    starts = np.asarray(manifest["partition"]["starts"], dtype=np.int64)
    position = int(np.flatnonzero(order == node)[0])
    return int(np.searchsorted(starts, position, side="right") - 1)


def plant_arrays(manifest: dict) -> tuple[np.ndarray, np.ndarray]:
    """(state_node, actuator_node) of the folder's plant (written by the partitioned compile)."""
    plant = manifest["plant"]
    if "state_node" not in plant or "actuator_node" not in plant:
        raise InputError("this graph folder's manifest has no plant.state_node / actuator_node (written before "
                         "they were recorded); compile it again with --graph-dir")
    return (np.asarray(plant["state_node"], dtype=np.int64), np.asarray(plant["actuator_node"], dtype=np.int64))


def folder_neighbourhood(folder, node: int):
    """Node `node`'s neighbourhood graph from a sharded graph folder (module docstring)."""
    folder = Path(folder)
    man = load_manifest(folder)
    p = part_of_node(man, node)
    blocks, edges = read_part(folder, p)
    bnd = {k: np.asarray(v) for k, v in man["boundary"].items()}
    at_node = blocks["node"] == node
    src_in, dst_in = _ends_at(edges["src"], at_node), _ends_at(edges["dst"], at_node)
    keep = src_in | dst_in
    # the far end of a boundary link: (part, local block) from the manifest's boundary columns
    order = np.argsort(bnd["key"])
    far = []
    for end, part_col, block_col, near in (("src", "src_part", "src", dst_in), ("dst", "dst_part", "dst", src_in)):
        rows = np.flatnonzero(keep & near & (edges[end] == EXTERNAL))
        at = order[np.searchsorted(bnd["key"], edges["key"][rows], sorter=order)]
        far.append((end, rows, bnd[part_col][at].astype(np.int64), bnd[block_col][at].astype(np.int64)))
    far_parts = np.unique(np.concatenate([f[2] for f in far]))
    other = {int(q): read_blocks(folder, int(q)) for q in far_parts if int(q) != p}
    other[p] = blocks
    prov = Provenance(**{k: man["provenance"].get(k) for k in _PROVENANCE_FIELDS})
    state_node, actuator_node = plant_arrays(man)
    info = PlantInfo(n_states=int(man["plant"]["n_states"]), n_inputs=int(man["plant"]["n_inputs"]),
                     n_nodes=int(man["plant"]["n_nodes"]), state_node=state_node, actuator_node=actuator_node)
    return _assemble(node, p, blocks, edges, keep, far, other, info, prov)


def graph_neighbourhood(graph, node: int):
    """Node `node`'s neighbourhood graph from a whole SignalGraph (the whole graph as one part)."""
    if not 0 <= int(node) < graph.n_nodes:
        raise InputError(f"--node {node} is out of range: the graph has nodes 0..{graph.n_nodes - 1} (0-based)")
    blocks, edges = part_tables(graph, np.ones(graph.n_nodes, dtype=bool))
    at_node = blocks["node"] == node
    keep = _ends_at(edges["src"], at_node) | _ends_at(edges["dst"], at_node)
    prov = Provenance(**{k: getattr(graph.provenance, k) for k in _PROVENANCE_FIELDS})
    plant = graph.plant
    info = PlantInfo(n_states=plant.n_states, n_inputs=plant.n_inputs, n_nodes=plant.n_nodes,
                     state_node=plant.state_node, actuator_node=plant.actuator_node)
    return _assemble(int(node), 0, blocks, edges, keep, [], {0: blocks}, info, prov)


def _ends_at(ends: np.ndarray, at_node: np.ndarray) -> np.ndarray:
    local = ends >= 0
    out = np.zeros(ends.size, dtype=bool)
    out[local] = at_node[ends[local]]
    return out


def _assemble(node, p, blocks, edges, keep, far, parts, info: PlantInfo, prov: Provenance):
    """The graph of the kept edges of part p, their ends (local, plant, or the far ends `far`), and
    every block of the node (a block with no edge is kept too), numbered canonically."""
    rows = np.flatnonzero(keep)
    ends = {}
    for end in ("src", "dst"):
        ids = edges[end][rows]
        ref = np.stack([np.where(ids >= 0, p, -1), ids], axis=1)   # (part, local block); (-1, PLANT) the plant
        ends[end] = ref
    for end, far_rows, far_part, far_block in far:
        where = np.searchsorted(rows, far_rows)
        ends[end][where, 0], ends[end][where, 1] = far_part, far_block
    own = np.flatnonzero(blocks["node"] == node)
    refs = np.concatenate([ends["src"], ends["dst"], np.stack([np.full(own.size, p), own], axis=1)])
    refs = np.unique(refs, axis=0)
    cols = {c: [] for c in BLOCK_COLUMNS}
    for q, b in refs.tolist():
        if q < 0:
            for c, v in zip(BLOCK_COLUMNS, (int(BlockKind.PLANT), -1, int(Role.NONE), 0.0, -1, -1, -1, -1)):
                cols[c].append(v)
        else:
            for c in BLOCK_COLUMNS:
                cols[c].append(parts[q][c][b])
    table = {c: np.asarray(v) for c, v in cols.items()}
    canon = np.lexsort(tuple(table[c] for c in ("lag", "k", "source", "index", "role", "kind", "node")))
    new_id = np.empty(canon.size, dtype=np.int64)
    new_id[canon] = np.arange(canon.size)
    key = refs[:, 0] * (1 << 40) + refs[:, 1]

    def renumber(ref):
        return new_id[np.searchsorted(key, ref[:, 0] * (1 << 40) + ref[:, 1])]

    src, dst = renumber(ends["src"]), renumber(ends["dst"])
    e = {c: edges[c][rows] for c in ("src_port", "dst_port", "sign", "intent")}
    e_order = np.lexsort((e["intent"], e["sign"], e["src_port"], src, e["dst_port"], dst))
    builder = GraphBuilder(info, prov)
    b = {c: table[c][canon] for c in BLOCK_COLUMNS}
    builder.add_blocks(b["kind"], b["node"], role=b["role"], value=b["value"], index=b["index"], source=b["source"],
                       k=b["k"], lag=b["lag"])
    builder.connect_many(src[e_order], dst[e_order], src_port=e["src_port"][e_order], dst_port=e["dst_port"][e_order],
                         sign=e["sign"][e_order], intent=e["intent"][e_order])
    return builder.build(prov)
