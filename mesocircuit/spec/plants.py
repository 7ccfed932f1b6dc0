"""Building the plant from a spec's checked [plant] values: one builder per kind. Each step runs under
`blame(key)`, so a refusal (the library's own message) is reported at the key that caused it.

Adding a plant kind: add its name to schema.PLANT_KINDS, its keys to schema.SCHEMA (with `kinds`),
and a builder here registered in BUILDERS.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager, Mapping

from mesocircuit.spec.values import INT_LIMIT, KeyProblem, show
from mesocircuit.synthesis.scale import ENTRY_MAX
from mesocircuit.synthesis.families import chain, edge_weights, from_graph, grid, ring
from mesocircuit.synthesis.plant import Plant, parse_actuated
# the library's own checks of a node count and a spectral radius (the messages a Python user gets too)
from mesocircuit.synthesis.families import check_count, check_jitter, check_radius

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["BUILDERS", "MAX_NODES", "build_plant"]

# a spec may not ask for more network nodes than this (refused before anything is built)
MAX_NODES = 10**6

Blame = Callable[[str], ContextManager[None]]


def build_plant(kind: str, values: Mapping[str, Any], blame: Blame) -> Plant:
    """`values`: every key that applies to `kind`, given or defaulted (REQUIRED ones are given)."""
    return BUILDERS[kind](values, blame)


def _size_guard(count: int, what: str) -> None:
    if count > MAX_NODES:
        raise KeyProblem(f"{what} is more than the {MAX_NODES:,} nodes a spec may ask for; synthesis and the "
                         f"compiled graph grow with the node count, so split the network or use a smaller one")


def _radius_and_actuated(values, blame: Blame, n_nodes: int):
    radius = values["spectral_radius"]
    if radius is not None:
        with blame("spectral_radius"):
            radius = check_radius(radius)
    with blame("actuated"):
        parse_actuated(values["actuated"], n_nodes)
    return radius, values["actuated"]


def _jitter(values, blame: Blame) -> dict:
    """jitter and seed, checked by the library (plant.jitter_weights) under their own keys."""
    with blame("jitter"):
        check_jitter(values["jitter"], 0)
    with blame("seed"):
        check_jitter(0.0, values["seed"])
    return {"jitter": values["jitter"], "seed": values["seed"]}


def _ring_like(build, label: str, minimum: int):
    def builder(values, blame: Blame) -> Plant:
        with blame("nodes"):
            n = check_count(f"{label} nodes", values["nodes"], minimum=minimum)
            _size_guard(n, f"nodes = {n}")
        radius, actuated = _radius_and_actuated(values, blame, n)
        jitter = _jitter(values, blame)
        with blame("kind"):
            return build(n, spectral_radius=radius, actuated=actuated, **jitter)

    return builder


def _grid(values, blame: Blame) -> Plant:
    with blame("rows"):
        rows = check_count("grid rows", values["rows"], minimum=1)
    cols = values["cols"]
    with blame("cols"):
        cols = rows if cols is None else check_count("grid cols", cols, minimum=1)
    # blame the larger dimension: that is the one to shrink
    with blame("cols" if values["cols"] is not None and cols > rows else "rows"):
        if rows * cols < 2:
            raise KeyProblem("a grid needs at least 2 nodes; use rows, cols >= 1 with rows*cols >= 2")
        _size_guard(rows * cols, f"rows x cols = {rows} x {cols} = {rows * cols}")
    periodic = values["periodic"]
    with blame("periodic"):
        if periodic and min(rows, cols) < 3:
            raise KeyProblem(f"a torus (periodic = true) needs rows, cols >= 3, got {rows} x {cols}: with 1 or 2 "
                             f"rows or columns the wrap-around edge is a self-loop or repeats an edge; use a larger "
                             f"grid, or periodic = false")
    radius, actuated = _radius_and_actuated(values, blame, rows * cols)
    jitter = _jitter(values, blame)
    with blame("kind"):
        return grid(rows, cols, spectral_radius=radius, actuated=actuated, periodic=periodic, **jitter)


def _graph(values, blame: Blame) -> Plant:
    n_nodes = values["nodes"]
    if n_nodes is not None:
        with blame("nodes"):
            if n_nodes < 1:
                raise KeyProblem(f"nodes must be >= 1 for a graph, got {n_nodes}")
            _size_guard(n_nodes, f"nodes = {n_nodes}")
    edges, path_key = values["edges"], "edges"
    if values["edges_file"] is not None:
        with blame("edges_file"):
            if edges is not None:
                raise KeyProblem("give the edges either inline (edges) or as a file (edges_file), not both")
        edges, path_key = values["edges_file"], "edges_file"
    if edges is None:
        with blame("edges"):
            raise KeyProblem("a graph plant (kind = 'graph', --plant graph) needs edges = [[i, j, weight], ...] (0-based node indices; the weight "
                             "is optional) or edges_file = \"PATH\" (CSV/TSV, GraphML, GML); on the command line: "
                             "--edges")
    if isinstance(edges, Path):
        from mesocircuit.io.graph_files import load_edge_graph

        with blame(path_key):
            graph = load_edge_graph(edges)
            if n_nodes is not None and graph.number_of_nodes() != n_nodes:
                raise KeyProblem(f"{edges} names {graph.number_of_nodes()} nodes but nodes = {n_nodes}")
    else:
        with blame("edges"):
            graph = edge_graph(edges, n_nodes)
    with blame(path_key):  # numeric, finite, in the float64 safe range (also checked by from_graph)
        edge_weights(graph)
    self_weight = values["self_weight"]
    if self_weight is not None:
        with blame("self_weight"):
            if abs(self_weight) > ENTRY_MAX:
                raise KeyProblem(f"self_weight = {self_weight:.3g} is outside the safe range [-{ENTRY_MAX:g}, "
                                 f"{ENTRY_MAX:g}] (the diagonal of A: a growth beyond a million per step makes "
                                 f"synthesis ill-conditioned in float64)")
    radius, actuated = _radius_and_actuated(values, blame, graph.number_of_nodes())
    kwargs = {} if self_weight is None else {"self_weight": self_weight}
    # what can still fail is rescaling a nilpotent A to the spectral radius asked for
    name = edges.stem if isinstance(edges, Path) else "graph"
    with blame("spectral_radius" if radius is not None else path_key):
        return from_graph(graph, actuated=actuated, spectral_radius=radius, name=name, **kwargs)


def _matrices(values, blame: Blame) -> Plant:
    from mesocircuit.io.plant_files import load_plant_file

    with blame("dt" if values.get("dt") is not None else "file"):
        return load_plant_file(values["file"], dt=values.get("dt"))


def edge_graph(edges: list, n_nodes: int | None) -> nx.Graph:
    """The topology from a checked edge list; KeyProblem (about the edge list) when an entry is wrong."""
    import networkx as nx  # only a graph plant needs it

    graph = nx.Graph()
    if n_nodes is not None:
        graph.add_nodes_from(range(n_nodes))
    for idx, edge in enumerate(edges):
        where = f"edges[{idx}] = {show(edge)}"
        if not isinstance(edge, (list, tuple)) or len(edge) not in (2, 3):
            raise KeyProblem(f"{where}: each edge must be [i, j] or [i, j, weight]")
        for end in edge[:2]:
            if isinstance(end, bool) or not isinstance(end, int) or end < 0:
                raise KeyProblem(f"{where}: node indices must be integers >= 0, got {show(end)}")
            if end >= MAX_NODES:
                raise KeyProblem(f"{where}: node {show(end)} is beyond the {MAX_NODES:,} nodes a spec may ask for")
            if n_nodes is not None and end >= n_nodes:
                raise KeyProblem(f"{where}: node {end} is out of range; nodes = {n_nodes} means nodes "
                                 f"0..{n_nodes - 1}")
        weight = edge[2] if len(edge) == 3 else 1.0
        if (isinstance(weight, bool) or not isinstance(weight, (int, float))
                or (isinstance(weight, int) and abs(weight) >= INT_LIMIT) or not math.isfinite(weight)):
            raise KeyProblem(f"{where}: the weight must be a finite number, got {show(weight)}")
        graph.add_edge(int(edge[0]), int(edge[1]), weight=float(weight))
        if graph.number_of_nodes() > MAX_NODES:
            raise KeyProblem(f"the edge list names more than {MAX_NODES:,} nodes; that is beyond what a spec "
                             f"may ask for")
    if graph.number_of_nodes() == 0:
        raise KeyProblem("the edge list is empty and nodes is not given: the topology has no nodes; list at "
                         "least one edge")
    if n_nodes is None:
        missing = set(range(max(graph.nodes) + 1)) - set(graph.nodes)
        if missing:
            raise KeyProblem(f"node(s) {sorted(missing)[:5]} appear in no edge; indices must cover "
                             f"0..{max(graph.nodes)}, or give nodes = N to allow isolated nodes")
    return graph


BUILDERS: Mapping[str, Callable[..., Plant]] = {
    "ring": _ring_like(ring, "ring", 3),
    "chain": _ring_like(chain, "chain", 2),
    "grid": _grid,
    "graph": _graph,
    "matrices": _matrices,
}
