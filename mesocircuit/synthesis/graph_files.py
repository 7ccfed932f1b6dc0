"""Topologies from graph files: CSV/TSV edge lists (source, target[, weight]; an optional header
row), GraphML and GML through networkx's readers. Node labels are kept for display; numeric labels
become integers so that they sort numerically. Files are data: sizes are bounded, weights checked."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np

from mesocircuit.errors import InputError
from mesocircuit.synthesis.plant import Plant, from_graph

__all__ = ["load_edge_graph", "plant_from_edge_file", "MAX_GRAPH_NODES"]

# the most nodes a graph file may name (the spec's node limit)
MAX_GRAPH_NODES = 10**6


def load_edge_graph(path) -> nx.Graph:
    """A topology from a graph file: .csv/.tsv/.txt edge list (source, target[, weight]; an optional
    header row), .graphml or .gml (networkx's readers). Node labels are kept as the graph's nodes;
    numeric labels become integers so they sort numerically."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"edge file {path} does not exist (or is not a file)")
    suffix = path.suffix.lower()
    try:
        if suffix in (".csv", ".tsv", ".txt", ".edges", ".edgelist"):
            graph = _read_edge_list(path, "\t" if suffix == ".tsv" else None)
        elif suffix == ".graphml":
            graph = nx.read_graphml(path)
        elif suffix == ".gml":
            graph = nx.read_gml(path, label="label")
        else:
            raise InputError(f"edge file {path} has suffix '{path.suffix}'; give .csv, .tsv, .graphml or .gml")
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the readers raise many types on bad input
        raise InputError(f"edge file {path} could not be read ({type(exc).__name__}: {exc})") from None
    if graph.number_of_nodes() == 0:
        raise InputError(f"edge file {path} holds no nodes; list at least one edge")
    if graph.number_of_nodes() > MAX_GRAPH_NODES:
        raise InputError(f"edge file {path} names {graph.number_of_nodes():,} nodes, more than the "
                         f"{MAX_GRAPH_NODES:,} a plant may have")
    if graph.is_directed() or graph.is_multigraph():
        simple = nx.Graph()
        simple.add_nodes_from(graph.nodes)
        for u, v, data in graph.edges(data=True):
            simple.add_edge(u, v, **data)
        graph = simple
    numeric = {node: _as_number(node) for node in graph.nodes}
    if all(isinstance(v, int) for v in numeric.values()):
        graph = nx.relabel_nodes(graph, numeric)
    for u, v, data in graph.edges(data=True):
        if "weight" in data:
            try:
                data["weight"] = float(data["weight"])
            except (TypeError, ValueError):
                raise InputError(f"edge file {path}: edge ({u}, {v}) has weight {data['weight']!r}, not a "
                                 f"number") from None
    return graph


def _as_number(label):
    if isinstance(label, (int, np.integer)) and not isinstance(label, bool):
        return int(label)
    if isinstance(label, str) and label.strip().lstrip("-").isdigit():
        return int(label.strip())
    return label


def _read_edge_list(path: Path, delimiter: str | None) -> nx.Graph:
    import csv

    text = path.read_text(encoding="utf-8-sig")
    if delimiter is None:
        sample = "\n".join(text.splitlines()[:20])
        delimiter = "\t" if "\t" in sample else ("," if "," in sample else " ")
    rows = [r for r in csv.reader(text.splitlines(), delimiter=delimiter, skipinitialspace=True)]
    rows = [[c.strip() for c in r if c.strip()] for r in rows]
    rows = [r for r in rows if r and not r[0].startswith("#")]
    graph = nx.Graph()
    if rows and len(rows[0]) >= 2 and _is_header(rows[0]):
        rows = rows[1:]
    for line, row in enumerate(rows, start=1):
        if len(row) not in (2, 3):
            raise InputError(f"edge file {path}: row {line} {row[:4]} has {len(row)} field(s); each row is "
                             f"source{delimiter}target or source{delimiter}target{delimiter}weight")
        u, v = row[0], row[1]
        attrs = {}
        if len(row) == 3:
            try:
                w = float(row[2])
            except ValueError:
                raise InputError(f"edge file {path}: row {line} has weight '{row[2]}', not a number") from None
            if not np.isfinite(w):
                raise InputError(f"edge file {path}: row {line} has weight {row[2]}; weights must be finite")
            attrs["weight"] = w
        graph.add_edge(u, v, **attrs)
        if graph.number_of_nodes() > MAX_GRAPH_NODES:
            raise InputError(f"edge file {path} names more than {MAX_GRAPH_NODES:,} nodes")
    return graph


def _is_header(row) -> bool:
    """A first row such as 'source,target,weight': a known column name, or a non-numeric weight."""
    if row[0].lower() in ("source", "src", "from", "u", "node1", "start"):
        return True
    if len(row) == 3:
        try:
            float(row[2])
        except ValueError:
            return True
    return False


def plant_from_edge_file(path, actuated="all", spectral_radius=None, self_weight=None) -> Plant:
    """`from_graph` on a graph file; nodes are indexed in sorted label order, labels kept for display."""
    return from_graph(load_edge_graph(path), actuated=actuated, spectral_radius=spectral_radius,
                      self_weight=self_weight, name=Path(path).stem)
