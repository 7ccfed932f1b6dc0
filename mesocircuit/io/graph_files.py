"""Topologies from graph files: CSV/TSV edge lists (source, target[, weight]; an optional header
row), GraphML and GML through networkx's readers. Node labels are kept for display; numeric labels
become integers so that they sort numerically. Files are data: sizes are bounded, weights checked.

A graph file is read only if it is a regular file within a size cap, checked before anything is
parsed: MAX_EDGE_LIST_BYTES for CSV/TSV (32 MiB: a 10^6-node ring with weights), MAX_MARKUP_BYTES for
GraphML (8 MiB, some 10^5 edges) and GML (4 MiB; networkx parses GML about 3 x slower than GraphML,
and GraphML at some 0.4 s and 30 bytes of memory per byte of file). Messages
quote the file only in short, escaped excerpts."""

from __future__ import annotations

import io
from pathlib import Path

import networkx as nx
import numpy as np

from mesocircuit.io.bounded_read import read_bounded
from mesocircuit.core.display import display_path, excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.families import from_graph
from mesocircuit.synthesis.plant import Plant

__all__ = ["load_edge_graph", "plant_from_edge_file", "MAX_GRAPH_NODES", "MAX_EDGE_LIST_BYTES", "MAX_MARKUP_BYTES"]

# the most nodes a graph file may name (the spec's node limit), and the largest files read
MAX_GRAPH_NODES = 10**6
MAX_EDGE_LIST_BYTES = 32 * 2**20
MAX_MARKUP_BYTES = {".graphml": 8 * 2**20, ".gml": 4 * 2**20}
_EDGE_LISTS = (".csv", ".tsv", ".txt", ".edges", ".edgelist")


def load_edge_graph(path) -> nx.Graph:
    """Read a topology from a graph file: an edge list, GraphML or GML.

    Edge lists (.csv, .tsv, .txt, .edges, .edgelist) hold one ``source, target[, weight]`` per
    line with an optional header row; .graphml and .gml go through networkx's readers. Node labels
    are kept as the graph's nodes; numeric labels become integers, so they sort numerically. Files
    are bounded before parsing (edge lists 32 MiB, GraphML 8 MiB, GML 4 MiB). Pass the graph to
    `from_graph` or `swing_plant` for a plant.

    Parameters
    ----------
    path : str or pathlib.Path
        The graph file.

    Returns
    -------
    networkx.Graph
        Edge weights, where the file gives them, in the edge attribute "weight".

    Raises
    ------
    TypeError
        `path` is not a str or path-like.
    InputError
        An unknown suffix, a missing, too large or malformed file, or more than 10^6 nodes.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> graph = mc.load_edge_graph(mc.example_path("paper_ring_edges.csv"))
    >>> graph.number_of_nodes(), graph.number_of_edges(), sorted(graph.nodes)[:3]
    (8, 8, [0, 1, 2])
    >>> mc.from_graph(graph, actuated="even", spectral_radius=1.8).n_nodes
    8
    """
    path = Path(path)
    shown = display_path(path)
    suffix = path.suffix.lower()
    if suffix not in _EDGE_LISTS + (".graphml", ".gml"):
        raise InputError(f"edge file {shown} has suffix {excerpt(path.suffix)}; give .csv, .tsv, .graphml or .gml")
    if not path.exists():
        raise InputError(f"edge file {shown} does not exist (or is not a file)")
    limit = MAX_EDGE_LIST_BYTES if suffix in _EDGE_LISTS else MAX_MARKUP_BYTES[suffix]
    raw = read_bounded(path, limit, "edge file", "give a large topology as a CSV edge list (source,target"
                                                "[,weight] per line), or the plant as a .npz file")
    try:
        if suffix in _EDGE_LISTS:
            graph = _read_edge_list(raw, shown, "\t" if suffix == ".tsv" else None)
        elif suffix == ".graphml":
            graph = nx.read_graphml(io.BytesIO(raw))
        else:
            graph = nx.read_gml(io.BytesIO(raw), label="label")
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the readers raise many types on bad input
        raise InputError(f"edge file {shown} could not be read ({type(exc).__name__}: {excerpt(exc, 60)})") from None
    del raw
    path = shown   # from here on the path appears in messages only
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
                raise InputError(f"edge file {path}: edge ({excerpt(u, 20)}, {excerpt(v, 20)}) has weight "
                                 f"{excerpt(data['weight'])}, not a number") from None
    return graph


def _as_number(label):
    if isinstance(label, (int, np.integer)) and not isinstance(label, bool):
        return int(label)
    if isinstance(label, str) and label.strip().lstrip("-").isdigit():
        return int(label.strip())
    return label


def _read_edge_list(raw: bytes, path: str, delimiter: str | None) -> nx.Graph:
    import csv

    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"edge file {path} is not UTF-8 text ({exc.reason} at byte {exc.start}); an edge list "
                         f"is text: source,target[,weight] per line") from None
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
            raise InputError(f"edge file {path}: row {line} {excerpt(delimiter.join(row), 24)} has {len(row)} field(s); "
                             f"each row is source{delimiter}target or source{delimiter}target{delimiter}weight")
        u, v = row[0], row[1]
        attrs = {}
        if len(row) == 3:
            try:
                w = float(row[2])
            except ValueError:
                raise InputError(f"edge file {path}: row {line} has weight {excerpt(row[2])}, not a number") from None
            if not np.isfinite(w):
                raise InputError(f"edge file {path}: row {line} has weight {excerpt(row[2])}; weights must be "
                                 f"finite")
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
