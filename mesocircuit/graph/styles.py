"""The one table of edge-class colours (the paper's figures: forward paths black, predictive IFPs red,
communicative IFPs dashed red, the plant grey). The DOT exporter writes `dot_color`, the Graphviz
(X11) name; the figures (matplotlib) and the viewer page read `hex`, the same colour as #rrggbb, so the
three drawings of one graph agree (tests/graph/test_styles.py renders each and compares)."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

from mesocircuit.graph.kinds import EdgeClass

__all__ = ["EdgeClassStyle", "EDGE_CLASS_STYLE", "edge_class_hex"]


@dataclass(frozen=True)
class EdgeClassStyle:
    """How edges of one class are drawn: `dot_color` (the X11 colour name DOT writes), `hex` (that colour
    as #rrggbb: Graphviz's gray55 is 55 % of 255, #8c8c8c) and `dashed` (communicative IFPs)."""

    dot_color: str
    hex: str
    dashed: bool = False


EDGE_CLASS_STYLE = MappingProxyType({
    EdgeClass.FORWARD: EdgeClassStyle("black", "#000000"),
    EdgeClass.PREDICTIVE_IFP: EdgeClassStyle("red", "#ff0000"),
    EdgeClass.COMMUNICATIVE_IFP: EdgeClassStyle("red", "#ff0000", dashed=True),
    EdgeClass.PLANT: EdgeClassStyle("gray55", "#8c8c8c"),
})


def edge_class_hex() -> dict[str, str]:
    """{"forward": "#000000", "predictive_ifp": ..., "communicative_ifp": ..., "plant": ...}: the table's
    colours by the lower-case class names the reports use (figures, the viewer's data)."""
    return {cls.name.lower(): style.hex for cls, style in EDGE_CLASS_STYLE.items()}
