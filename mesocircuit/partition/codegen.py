"""`codegen --graph DIR`: the table-driven C variant (ccode/emit_table.py) per part of a sharded
graph folder, each part's tables in a folder of its own that compiles alone.

A node's program (ccode/program.py) reads its own blocks, the links it receives and the links that
carry its signals to other nodes; so part p's programs are built from the graph of p and the parts
its boundary links reach (each read from its shards; edges to parts further out are dropped, which
leaves only those neighbours' own programs incomplete), and the rows of p's nodes are kept. The rows
of every node are those of the whole graph's tables (`node_rows`); the offsets are rebased per part
and `mc_node_id[i]` names the plant node of the part's local node i."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import BlockKind, GraphBuilder, Role
from mesocircuit.graph.kinds import Inputs, kind_is
from mesocircuit.graph.meta import PlantInfo, Provenance
from mesocircuit.partition.neighbourhood import plant_arrays
from mesocircuit.partition.shards import load_manifest, read_part
from mesocircuit.partition.tables import BLOCK_COLUMNS, EXTERNAL, PLANT

__all__ = ["parts_graph", "part_programs", "slice_programs", "node_rows", "write_part_codegen"]


def parts_graph(folder, parts, core: int, manifest: dict | None = None):
    """The graph of the blocks of `parts` (in part order, each in the whole graph's order) and the plant
    block (last), with every edge whose both ends are among them. A single-input block that loses its
    input (it reads a part not loaded), and what reads it through single-input blocks, is left out;
    InputError if that reaches a block of part `core`."""
    folder = Path(folder)
    man = load_manifest(folder) if manifest is None else manifest
    parts = [int(q) for q in parts]
    bnd = {k: np.asarray(v) for k, v in man["boundary"].items()}
    order = np.argsort(bnd["key"])
    tables = [read_part(folder, q) for q in parts]
    base = np.r_[0, np.cumsum([b["kind"].size for b, _ in tables])].astype(np.int64)
    plant_id = int(base[-1])
    start = dict(zip(parts, base[:-1].tolist()))
    src_all, dst_all, cut, rest = [], [], [], {c: [] for c in ("src_port", "dst_port", "sign", "intent")}
    for (blocks, edges), q in zip(tables, parts):
        owned = edges["dst"] != EXTERNAL
        src, dst = edges["src"][owned].astype(np.int64), edges["dst"][owned].astype(np.int64)
        dst = np.where(dst == PLANT, plant_id, dst + start[q])
        ext = np.flatnonzero(src == EXTERNAL)
        local_src = src >= 0
        src = np.where(local_src, src + start[q], np.where(src == PLANT, plant_id, src))
        keep = np.ones(src.size, dtype=bool)
        if ext.size:
            at = order[np.searchsorted(bnd["key"], edges["key"][owned][ext], sorter=order)]
            far_part, far_block = bnd["src_part"][at].astype(np.int64), bnd["src"][at].astype(np.int64)
            loaded = np.isin(far_part, parts)
            keep[ext[~loaded]] = False
            cut.append(dst[ext[~loaded]])
            src[ext[loaded]] = np.array([start[int(f)] for f in far_part[loaded]], dtype=np.int64) + far_block[loaded]
        src_all.append(src[keep])
        dst_all.append(dst[keep])
        for c in rest:
            rest[c].append(edges[c][owned][keep])
    cols = {c: np.concatenate([b[c] for b, _ in tables] + [np.array([v])]) for c, v in
            zip(BLOCK_COLUMNS, (int(BlockKind.PLANT), -1, int(Role.NONE), 0.0, -1, -1, -1, -1))}
    src, dst = np.concatenate(src_all), np.concatenate(dst_all)
    rest = {c: np.concatenate(v) for c, v in rest.items()}
    alive = _prune(cols["kind"], src, dst, np.concatenate(cut) if cut else np.zeros(0, dtype=np.int64))
    core_blocks = np.zeros(alive.size, dtype=bool)
    core_blocks[base[parts.index(core)]:base[parts.index(core) + 1]] = True
    if np.any(core_blocks & ~alive):
        raise InputError(f"part {core} reads a part beyond its boundary neighbours; the folder is inconsistent")
    new_id = np.cumsum(alive) - 1
    wire = alive[src] & alive[dst]
    state_node, actuator_node = plant_arrays(man)
    n, m = int(man["plant"]["n_states"]), int(man["plant"]["n_inputs"])
    # the folder holds no A, B: the node programs never read them (only the closed-loop harness does)
    info = PlantInfo(n_states=n, n_inputs=m, n_nodes=int(man["plant"]["n_nodes"]), state_node=state_node,
                     actuator_node=actuator_node, A=sp.csr_array((n, n)), B=sp.csr_array((n, m)))
    prov = Provenance(**{k: man["provenance"].get(k) for k in
                         ("method", "horizon", "locality", "comm_speed", "act_delay", "tol", "realization")})
    builder = GraphBuilder(info, prov)
    b = {c: v[alive] for c, v in cols.items()}
    builder.add_blocks(b["kind"], b["node"], role=b["role"], value=b["value"], index=b["index"], source=b["source"],
                       k=b["k"], lag=b["lag"])
    builder.connect_many(new_id[src[wire]], new_id[dst[wire]], src_port=rest["src_port"][wire],
                         dst_port=rest["dst_port"][wire], sign=rest["sign"][wire], intent=rest["intent"][wire])
    return builder.build(prov)


def _prune(kind, src, dst, cut) -> np.ndarray:
    """Blocks still whole: not a single-input block whose input was cut, nor one reading such a block."""
    single = kind_is(kind, "inputs", Inputs.ONE)
    alive = np.ones(kind.size, dtype=bool)
    lost = np.unique(cut)
    lost = lost[single[lost]]
    while lost.size:
        alive[lost] = False
        nxt = np.unique(dst[np.isin(src, lost)])
        lost = nxt[single[nxt] & alive[nxt]]
    return alive


def _ranges(off: np.ndarray, owners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(new offsets, item indices) of the CSR ranges off[i]:off[i+1] of `owners`, in that order."""
    lengths = (off[owners + 1] - off[owners]).astype(np.int64)
    new_off = np.r_[0, np.cumsum(lengths)].astype(np.int64)
    items = np.repeat(off[owners] - new_off[:-1], lengths) + np.arange(new_off[-1])
    return new_off, items.astype(np.int64)


def slice_programs(prog, nodes: np.ndarray):
    """The NodePrograms of `nodes` only (local node i = nodes[i]): every node's rows as they are, the
    offsets rebased, the cells renumbered from 0 in line order."""
    nodes = np.asarray(nodes, dtype=np.int64)
    x_off, xi = _ranges(prog.x_off, nodes)
    u_off, ui = _ranges(prog.u_off, nodes)
    line_off, li = _ranges(prog.line_off, nodes)
    sum_off, si = _ranges(prog.sum_off, nodes)
    term_off, ti = _ranges(prog.term_off, si)
    out_off, oi = _ranges(prog.out_off, nodes)
    in_off, ii = _ranges(prog.in_off, nodes)
    line_len = prog.line_len[li]
    cells_into = (prog.term_cells - prog.term_off[:-1])[si]
    pick = (lambda a, sel: None if a is None else a[sel])
    return replace(prog, x_off=x_off, x_idx=prog.x_idx[xi], u_off=u_off, u_idx=prog.u_idx[ui], act=prog.act.take(ui),
                   line_off=line_off, line_len=line_len, line_cell=np.r_[0, np.cumsum(line_len)[:-1]].astype(np.int64),
                   line_source=prog.line_source[li], write=prog.write.take(li), sum_off=sum_off,
                   n_send=prog.n_send[nodes], sum_block=prog.sum_block[si], term_off=term_off,
                   terms=prog.terms.take(ti), out_off=out_off, out=prog.out.take(oi), out_links=prog.out_links[oi],
                   out_block=prog.out_block[oi], in_off=in_off, in_link=prog.in_link[ii],
                   in_latency=prog.in_latency[ii], in_from=prog.in_from[ii], in_source_node=prog.in_source_node[ii],
                   term_cells=(term_off[:-1] + cells_into).astype(np.int64), gain_blocks=prog.gain_blocks[nodes],
                   in_retimed=pick(prog.in_retimed, ii), in_composed=pick(prog.in_composed, ii))


def node_rows(prog, i: int) -> dict:
    """What the tables hold for node i (local to `prog`), free of offsets: its line lengths, its
    summers' terms, send count, outbox, actuator and line-write terms (coef, kind, index, depth)."""
    def terms(t, sel):
        return tuple(np.asarray(a[sel]).tolist() for a in (t.coef, t.kind, t.idx, t.depth))

    lines = slice(prog.line_off[i], prog.line_off[i + 1])
    sums = range(prog.sum_off[i], prog.sum_off[i + 1])
    return {"lines": prog.line_len[lines].tolist(), "write": terms(prog.write, lines),
            "n_send": int(prog.n_send[i]),
            "sums": [(terms(prog.terms, slice(prog.term_off[s], prog.term_off[s + 1])),
                      int(prog.term_cells[s] - prog.term_off[s])) for s in sums],
            "out": terms(prog.out, slice(prog.out_off[i], prog.out_off[i + 1])),
            "act": terms(prog.act, slice(prog.u_off[i], prog.u_off[i + 1])),
            "x": prog.x_idx[prog.x_off[i]:prog.x_off[i + 1]].tolist(),
            "u": prog.u_idx[prog.u_off[i]:prog.u_off[i + 1]].tolist()}


def part_programs(folder, p: int, manifest: dict | None = None):
    """(the plant nodes of part p, ascending; their NodePrograms)."""
    from mesocircuit.ccode.program import build_programs

    man = load_manifest(folder) if manifest is None else manifest
    bnd = man["boundary"]
    near = {p} | {int(s) for s, d in zip(bnd["src_part"], bnd["dst_part"]) if d == p} | \
           {int(d) for s, d in zip(bnd["src_part"], bnd["dst_part"]) if s == p}
    order = np.asarray(man["partition"]["order"], dtype=np.int64)
    starts = man["partition"]["starts"]
    nodes = np.sort(order[starts[p]:starts[p + 1]])
    prog = build_programs(parts_graph(folder, sorted(near), p, man))
    return nodes, slice_programs(prog, nodes)


def write_part_codegen(folder, out, float32: bool = False) -> dict:
    """Write the table variant of every part under `out`/part-NNNNN/ (and `out`/parts.json: each part's
    folder and nodes); returns {parts, nodes, files}."""
    from mesocircuit.ccode.cfmt import Real, c_array
    from mesocircuit.ccode.emit_table import emit_table
    from mesocircuit.io.atomic import atomic_write

    folder, out = Path(folder), Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file; name a folder for the generated code")
    man = load_manifest(folder)
    real = Real(float32)
    listing, n_files = [], 0
    for p in range(int(man["partition"]["parts"])):
        nodes, prog = part_programs(folder, p, man)
        files = emit_table(prog, real)
        files["node_offsets.c"] += "\n/* the plant node of each local node of this part */\n" + \
            c_array("const", "uint32_t", "mc_node_id", nodes)
        files["mesocircuit_nodes.h"] = files["mesocircuit_nodes.h"].replace(
            "#endif\n", "extern const uint32_t mc_node_id[];   /* plant node of local node i (this part) */\n#endif\n")
        target = out / f"part-{p:05d}"
        target.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            atomic_write(target / name, text.encode())
        n_files += len(files)
        listing.append({"part": p, "folder": target.name, "nodes": nodes.tolist()})
    atomic_write(out / "parts.json", (json.dumps({"parts": listing}, indent=1) + "\n").encode())
    return {"parts": len(listing), "nodes": int(sum(len(x["nodes"]) for x in listing)), "files": n_files + 1}
