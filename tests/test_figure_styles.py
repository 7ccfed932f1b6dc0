"""Predictive and communicative IFPs share the table's red (graph/styles.py); every figure that draws both
still tells them apart by the table's `dashed` flag (the DOT export draws communicative IFPs dashed), read
from the artists each figure holds."""

from __future__ import annotations

from types import SimpleNamespace

from matplotlib.colors import to_hex

from mesocircuit.figures.data import RatioPoint
from mesocircuit.figures.draw import PATHWAY_LABELS, draw_ratio, draw_tolerance_price
from mesocircuit.graph.kinds import EdgeClass
from mesocircuit.graph.styles import EDGE_CLASS_STYLE

_CLASS = {"forward": EdgeClass.FORWARD, "predictive_ifp": EdgeClass.PREDICTIVE_IFP,
          "communicative_ifp": EdgeClass.COMMUNICATIVE_IFP}


def _ratio_figure():
    counts = {"forward": 2, "predictive_ifp": 4, "communicative_ifp": 6}
    points = tuple(RatioPoint(spacing=s, n_nodes=4, n_actuators=4 // s, locality=1, allowed=counts, realized=counts,
                              ratio={"allowed": 5.0, "realized": 5.0}, normalized_cost=1.0) for s in (1, 2))
    data = SimpleNamespace(ratio=points, ratio_plant="ring", ratio_locality=1, ratio_spectral_radius=1.8,
                           ratio_horizon=4, ratio_skipped=(), spec=None)
    return draw_ratio(data)


def _tolerance_figure():
    rows = [{"tol": t, "feasible": True, "forward": 4, "predictive_ifp": 8, "communicative_ifp": 16,
             "realization_error": t, "implemented_cost_ratio": 1.0 + t} for t in (1e-12, 1e-8, 1e-4)]
    return draw_tolerance_price(rows)


def _class_lines(fig) -> dict[str, list]:
    """{pathway key: every line drawn for it}: the labelled line and, in the ratio figure, its unlabelled
    'allowed' twin (same colour, drawn just before it)."""
    by_label = {label: key for key, label in PATHWAY_LABELS.items()}
    out: dict[str, list] = {}
    for ax in fig.axes:
        lines = ax.get_lines()
        for i, line in enumerate(lines):
            key = by_label.get(line.get_label())
            if key is None:
                continue
            out.setdefault(key, []).append(line)
            if i and lines[i - 1].get_label().startswith("_") and lines[i - 1].get_color() == line.get_color():
                out[key].append(lines[i - 1])
    return out


def _look(line) -> tuple:
    return line.get_linestyle(), line.get_marker()


def test_every_figure_draws_predictive_and_communicative_ifps_apart_in_the_tables_colours():
    for fig in (_ratio_figure(), _tolerance_figure()):
        lines = _class_lines(fig)
        assert set(lines) == set(PATHWAY_LABELS), fig
        for key, drawn in lines.items():   # the colour is still the table's
            assert {to_hex(line.get_color()) for line in drawn} == {EDGE_CLASS_STYLE[_CLASS[key]].hex}
        assert EDGE_CLASS_STYLE[EdgeClass.PREDICTIVE_IFP].hex == EDGE_CLASS_STYLE[EdgeClass.COMMUNICATIVE_IFP].hex
        # same colour, so the style must differ: no communicative line looks like a predictive one
        predictive = {_look(line) for line in lines["predictive_ifp"]}
        communicative = {_look(line) for line in lines["communicative_ifp"]}
        assert predictive.isdisjoint(communicative), (predictive, communicative)
        # and the legend entry a reader matches them by differs too
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
        handles = {text.get_text(): handle for legend in legends
                   for text, handle in zip(legend.get_texts(), legend.legend_handles)}
        assert _look(handles[PATHWAY_LABELS["predictive_ifp"]]) != _look(handles[PATHWAY_LABELS["communicative_ifp"]])
