"""`view` of a sharded graph folder: the network summary (edges per class, memory, a table of the
parts), read one part at a time, and one node's mesocircuit (partition/neighbourhood.py), drawn as
the whole-graph drawing draws it (graph/export_dot.py's node view, coloured by the compiler's intended
classes, which `check` confirms are the derived ones), as DOT, SVG or a self-contained HTML page."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import EdgeClass
from mesocircuit.graph.kinds import Storage, kind_is, per_kind
from mesocircuit.partition.shards import load_manifest, read_part
from mesocircuit.partition.tables import EXTERNAL

__all__ = ["folder_summary", "summary_text", "summary_html", "node_drawing", "NODE_FORMATS"]

NODE_FORMATS = (".dot", ".svg", ".html")
_CLASSES = [c.name.lower() for c in EdgeClass]


def folder_summary(folder) -> dict:
    """The network summary of a sharded graph folder: per part its nodes, blocks, edges (by the
    class the compiler gave them), boundary links in and out, delay cells and link delay elements;
    and their totals (each part's tables are read, one at a time)."""
    folder = Path(folder)
    man = load_manifest(folder)
    starts = np.asarray(man["partition"]["starts"], dtype=np.int64)
    rows = []
    for p in range(int(man["partition"]["parts"])):
        blocks, edges = read_part(folder, p)
        owned = edges["dst"] != EXTERNAL
        intent = edges["intent"][owned].astype(np.int64)
        kind = blocks["kind"]
        links = kind_is(kind, "storage", Storage.LINK)
        rows.append({"part": p, "nodes": int(starts[p + 1] - starts[p]), "blocks": int(kind.size),
                     "edges": int(np.count_nonzero(owned)),
                     "classes": {c.name.lower(): int(np.count_nonzero(intent == c)) for c in EdgeClass},
                     "boundary_in": int(np.count_nonzero(edges["src"] == EXTERNAL)),
                     "boundary_out": int(np.count_nonzero(edges["dst"] == EXTERNAL)),
                     "cells": int(np.count_nonzero(kind_is(kind, "storage", Storage.CELL))),
                     "link_elements": int(per_kind(kind[links], blocks["value"][links], "latency", np.int64).sum())})
    total = {k: sum(r[k] for r in rows) for k in ("nodes", "blocks", "edges", "boundary_in", "cells", "link_elements")}
    total["classes"] = {c: sum(r["classes"][c] for r in rows) for c in _CLASSES}
    total["memory"] = total["cells"] + total["link_elements"]
    return {"plant": {k: man["plant"][k] for k in ("n_nodes", "n_states", "n_inputs")},
            "provenance": man.get("provenance", {}), "parts": rows, "total": total}


def summary_text(summary: dict, name: str) -> str:
    """The summary as the text the command prints."""
    t, plant, prov = summary["total"], summary["plant"], summary["provenance"]
    lines = [f"mesocircuit view: {name} (sharded graph: {plant['n_nodes']} nodes, {len(summary['parts'])} parts; "
             f"{prov.get('method') or 'method n/a'}, T = {prov.get('horizon')})",
             f"  graph      {t['blocks']} blocks (+ the plant), {t['edges']} edges, {t['boundary_in']} boundary links",
             "  classes    " + ", ".join(f"{c.replace('_', ' ')} {t['classes'][c]}" for c in _CLASSES),
             f"  memory     {t['memory']} elements ({t['cells']} cells at nodes, {t['link_elements']} in links)",
             f"  {'part':>6} {'nodes':>8} {'blocks':>10} {'edges':>10} {'in':>7} {'out':>7} {'cells':>10} {'link el.':>10}"]
    for r in summary["parts"]:
        lines.append(f"  {r['part']:>6} {r['nodes']:>8} {r['blocks']:>10} {r['edges']:>10} {r['boundary_in']:>7} "
                     f"{r['boundary_out']:>7} {r['cells']:>10} {r['link_elements']:>10}")
    return "\n".join(lines)


def _table(head: list[str], rows: list[list]) -> str:
    cells = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{cells}</tr></thead><tbody>{body}</tbody></table>"


_STYLE = ("body{font-family:Helvetica,Arial,sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
          "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#f3f3f3}")


def _page(title: str, body: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")


def summary_html(summary: dict, title: str) -> str:
    """The summary as one self-contained HTML page (the same numbers as summary_text)."""
    t, plant = summary["total"], summary["plant"]
    facts = _table(["nodes", "states", "actuators", "parts", "blocks", "edges", "boundary links", "memory"],
                   [[plant["n_nodes"], plant["n_states"], plant["n_inputs"], len(summary["parts"]), t["blocks"],
                     t["edges"], t["boundary_in"], t["memory"]]])
    classes = _table([c.replace("_", " ") for c in _CLASSES], [[t["classes"][c] for c in _CLASSES]])
    parts = _table(["part", "nodes", "blocks", "edges", "boundary in", "boundary out", "cells", "link elements"]
                   + [c.replace("_", " ") for c in _CLASSES],
                   [[r["part"], r["nodes"], r["blocks"], r["edges"], r["boundary_in"], r["boundary_out"], r["cells"],
                     r["link_elements"]] + [r["classes"][c] for c in _CLASSES] for r in summary["parts"]])
    return _page(title, f"<h2>network</h2>{facts}<h2>edges per class</h2>{classes}<h2>parts</h2>{parts}")


def node_drawing(graph, node: int, suffix: str) -> bytes:
    """Node `node`'s mesocircuit from its neighbourhood graph, as DOT text, SVG, or an HTML page holding
    the SVG and the node's counts (by `suffix`, one of NODE_FORMATS)."""
    from mesocircuit.graph.export_dot import svg_bytes, to_dot

    if suffix not in NODE_FORMATS:
        raise InputError(f"view --node writes {', '.join(NODE_FORMATS)}; --out ends in {suffix or 'nothing'}")
    dot = to_dot(graph, node=node)
    if suffix == ".dot":
        return dot.source.encode()
    svg = svg_bytes(dot)
    if suffix == ".svg":
        return svg
    at = graph.node == node
    kind = graph.kind
    mine = at[graph.dst] | ((graph.dst == graph.plant_block) & at[graph.src])
    counts = _table(["blocks", "delay cells", "link delay elements"] + [c.replace("_", " ") for c in _CLASSES],
                    [[int(np.count_nonzero(at)), int(np.count_nonzero(at & kind_is(kind, "storage", Storage.CELL))),
                      int(graph.latency()[at & kind_is(kind, "storage", Storage.LINK)].sum())]
                     + [int(np.count_nonzero(graph.intent[mine] == c)) for c in EdgeClass]])
    svg_text = svg.decode()
    svg_text = svg_text[svg_text.find("<svg"):]
    return _page(f"mesocircuit of node {node}", f"{counts}\n{svg_text}").encode()
