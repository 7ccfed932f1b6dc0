"""Drawings of a signal-flow graph for notebooks and files: `Drawing` (the DOT source of the network
view or of one node's mesocircuit, shown as SVG; `save(path)` writes .svg or .dot), `drawing(graph)`
and `network_svg_or_none` (a compiled controller's _repr_svg_: None when too large to draw)."""

from __future__ import annotations

from mesocircuit.core.display import one_line

__all__ = ["Drawing", "drawing", "network_svg_or_none"]


class Drawing:
    """A drawing of a compiled controller (network view, or one node's mesocircuit) that a notebook
    shows as SVG. `source` is the DOT text; `svg()` the SVG bytes; `save(path)` writes .svg or .dot."""

    def __init__(self, dot, title: str):
        self.dot = dot
        self.title = title

    @property
    def source(self) -> str:
        return self.dot.source

    def svg(self) -> bytes:
        from mesocircuit.graph.export_dot import svg_bytes

        return svg_bytes(self.dot)

    def save(self, path):
        """Write the SVG (or, for a .dot path, the DOT source) atomically; returns the path."""
        from pathlib import Path

        from mesocircuit.graph.export_dot import render_svg, write_dot

        return write_dot(self.dot, path) if Path(path).suffix == ".dot" else render_svg(self.dot, path)

    def _repr_svg_(self) -> str:
        return self.svg().decode("utf-8")

    def __repr__(self) -> str:
        return one_line("Drawing", [self.title, f"{len(self.source)} characters of DOT"])


def drawing(graph, node=None, edge_class=None) -> Drawing:
    """The Drawing of `graph`: the network view, or `node`'s full mesocircuit (edges coloured by
    `edge_class`, the analysis' classes, when given)."""
    from mesocircuit.graph.export_dot import to_dot

    dot = to_dot(graph, node=node, edge_class=edge_class)
    return Drawing(dot, "network view" if node is None else f"node {node}")


def network_svg_or_none(graph, edge_class=None) -> str | None:
    """The network view's SVG for _repr_svg_, or None (the text repr) when the network is too
    large to draw or the drawing cannot be rendered."""
    from mesocircuit.core.errors import MesocircuitError

    try:
        return drawing(graph, edge_class=edge_class)._repr_svg_()
    except MesocircuitError:
        return None
