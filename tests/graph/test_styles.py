"""One set of edge-class colours: the SVG that the DOT export lays out, the figures' pathway lines and
the viewer page's data show each class in the same colour (read from what each one emits)."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import pytest
from matplotlib.colors import to_hex

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.figures.data import RatioPoint
from mesocircuit.figures.draw import PATHWAY_LABELS, draw_ratio
from mesocircuit.graph.dot_blocks import CLASS_TEXT
from mesocircuit.graph.export_dot import svg_bytes, to_dot
from mesocircuit.graph.kinds import EdgeClass
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.viewer import to_html

_EDGE = re.compile(r'<g id="e\d+(?:x\d+)?" class="edge">.*?xlink:title="([^"]*)".*?<path fill="none" stroke="([^"]+)"',
                   re.S)


@pytest.fixture(scope="module")
def compiled():
    maps = synthesize(ring(n=4), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=4))
    return compile_maps(maps)


def _svg_colours(graph) -> dict[str, str]:
    """{class name: the stroke the laid-out SVG gives its edges}, from one node's drawing."""
    svg = svg_bytes(to_dot(graph, node=1)).decode("utf-8")
    seen: dict[str, set] = {}
    for title, stroke in _EDGE.findall(svg):   # a wire's tooltip ends with its class: "... (forward path)"
        cls = [c for c, text in CLASS_TEXT.items() if title.endswith(f"({text})")]
        assert len(cls) == 1, title
        seen.setdefault(cls[0].name.lower(), set()).add(to_hex(stroke))
    assert all(len(s) == 1 for s in seen.values()), seen   # one colour per class
    return {name: s.pop() for name, s in seen.items()}


def _figure_colours() -> dict[str, str]:
    """{pathway key: the colour of its realized-count line} in the pathway-ratio figure."""
    counts = {"forward": 2, "predictive_ifp": 4, "communicative_ifp": 6}
    points = tuple(RatioPoint(spacing=s, n_nodes=4, n_actuators=4 // s, locality=1, allowed=counts, realized=counts,
                              ratio={"allowed": 5.0, "realized": 5.0}, normalized_cost=1.0) for s in (1, 2))
    data = SimpleNamespace(ratio=points, ratio_plant="ring", ratio_locality=1, ratio_spectral_radius=1.8,
                           ratio_horizon=4, ratio_skipped=(), spec=None)
    fig = draw_ratio(data)
    by_label = {label: key for key, label in PATHWAY_LABELS.items()}
    return {by_label[line.get_label()]: to_hex(line.get_color()) for ax in fig.axes for line in ax.get_lines()
            if line.get_label() in by_label}


def test_dot_figures_and_viewer_show_each_edge_class_in_one_colour(compiled):
    svg = _svg_colours(compiled.graph)
    assert set(svg) == {c.name.lower() for c in EdgeClass}    # the drawing holds every class
    page = to_html(compiled, title="colours")
    data = re.search(r'<script id="mc-data" type="application/json">(.*?)</script>', page, re.S).group(1)
    viewer = {k: to_hex(v) for k, v in json.loads(data)["edge_colors"].items()}
    assert viewer == svg
    legend = dict((style, to_hex(colour)) for style, colour in
                  re.findall(r'border-top:2px (dashed|solid) (#[0-9a-fA-F]+)', page.split('id="mc-legend"', 1)[1][:400]))
    assert legend == {"dashed": svg["communicative_ifp"], "solid": svg["forward"]}   # the page's own legend
    figure = _figure_colours()
    assert set(figure) == set(PATHWAY_LABELS)
    assert figure == {k: svg[k] for k in figure}
    # the paper's convention: forward paths black, IFPs red, the plant grey
    assert svg["forward"] == "#000000" and svg["predictive_ifp"] == svg["communicative_ifp"] == "#ff0000"
    assert svg["plant"] not in (svg["forward"], svg["predictive_ifp"])


def test_the_viewer_script_takes_its_edge_colours_from_the_page_data():
    from importlib.resources import files

    script = files("mesocircuit.viewer").joinpath("assets/viewer.js").read_text(encoding="utf-8")
    assert re.search(r"\bvar C = D\.edge_colors\b", script)
    for name in ("BLACK", "RED", "COMM"):   # each edge colour is a field of the data, none a literal
        assert re.search(rf"\b{name} = C\.\w+", script), name
        assert not re.search(rf"\b{name}\s*=\s*\"#", script), name
    assert all(c in script for c in ("C.forward", "C.predictive_ifp", "C.communicative_ifp"))
