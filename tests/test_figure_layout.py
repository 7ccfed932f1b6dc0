"""Every figure is laid out for the plant it draws (issue 31): on the paper's ring, a chain, a 2-state chain
and the swing grid, no two pieces of text of a figure overlap and none falls outside the canvas, for every
figure the `figures` command writes and the one `ablate --figure` writes. Measured with matplotlib's own
renderer: each text artist the figure draws, at its window extent."""

from __future__ import annotations

from types import SimpleNamespace
from unittest import mock

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from mesocircuit.experiments.plots import draw_ablation
from mesocircuit.experiments.paper_figures import TOLERANCE_GRID, figure_data
from mesocircuit.figures import draw_impulse, draw_memory_patch, draw_ratio, draw_sparsity
from mesocircuit.figures.draw import draw_tolerance_price

SLACK = 0.5   # pixels: boxes that only touch do not overlap


def drawn_texts(fig) -> list:
    """(text, window extent) of every non-empty text the figure draws, in drawing order."""
    canvas = FigureCanvasAgg(fig)
    seen = []
    original = Text.draw

    def draw(self, renderer):
        original(self, renderer)
        if self.get_visible() and self.get_text().strip():
            seen.append((self, self.get_window_extent(renderer)))

    with mock.patch.object(Text, "draw", draw):
        canvas.draw()
    return seen


_DRAWN: dict = {}


def drawn_once(fig) -> list:
    """drawn_texts of a figure, drawn once for every check that reads it (the swing grid's take seconds)."""
    if id(fig) not in _DRAWN:
        _DRAWN[id(fig)] = (fig, drawn_texts(fig))
    return _DRAWN[id(fig)][1]


def layout_problems(fig) -> list[str]:
    """What is wrong with the figure's text: pairs that overlap and texts outside the canvas."""
    texts = drawn_once(fig)
    width, height = fig.bbox.width, fig.bbox.height
    out = []
    for t, box in texts:
        if box.x0 < -SLACK or box.y0 < -SLACK or box.x1 > width + SLACK or box.y1 > height + SLACK:
            out.append(f"outside the canvas: {t.get_text()!r} at {np.round(box.extents, 1)}")
    for a in range(len(texts)):
        ta, ba = texts[a]
        for b in range(a + 1, len(texts)):
            tb, bb = texts[b]
            dx = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
            dy = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
            if dx > SLACK and dy > SLACK:
                out.append(f"overlap: {ta.get_text()!r} and {tb.get_text()!r}")
    return out


def test_the_check_sees_an_overlap_and_a_text_off_the_canvas():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.text(0.5, 0.5, "one label", transform=ax.transAxes)
    ax.text(0.52, 0.5, "another label", transform=ax.transAxes)
    ax.text(1.3, 0.5, "far right", transform=ax.transAxes)
    problems = layout_problems(fig)
    assert any("overlap" in p and "one label" in p for p in problems)
    assert any("outside" in p and "far right" in p for p in problems)


# ------------------------------------------------------------------ the four plants


def _two_state_chain(folder):
    import networkx as nx

    from mesocircuit.spec import spec_from_options
    from mesocircuit.synthesis.swing import swing_plant

    rng = np.random.default_rng(5)
    n = 5
    plant = swing_plant(nx.path_graph(n), inertia=rng.uniform(2, 6, n), damping=rng.uniform(0.5, 1.5, n), dt=0.2,
                        generators=[0, 2, 4])
    path = folder / "swing_chain5.npz"
    dense = (lambda a: np.asarray(a.toarray() if hasattr(a, "toarray") else a))
    np.savez(path, A=dense(plant.A), B=dense(plant.B), state_node=plant.state_node,
             actuator_node=plant.actuator_node, edges=np.array(nx.path_graph(n).edges))
    return spec_from_options(kind="matrices", file=str(path), method="sls", locality=2, comm_speed=1, horizon=8,
                             fir=False, input_weight=0.01, quiet=True)


def _spec(name, folder):
    from mesocircuit.examples import example_path
    from mesocircuit.spec import load_spec, spec_from_options

    if name == "ring":
        return load_spec(example_path("paper_ring.toml")).with_overrides(quiet=True)
    if name == "chain":
        return spec_from_options(kind="chain", nodes=7, actuated=[0, 2, 4, 6], method="sls", locality=2,
                                 comm_speed=1, horizon=10, fir=False, quiet=True)
    if name == "two_state_chain":
        return _two_state_chain(folder)
    return load_spec(example_path("swing_grid.toml")).with_overrides(quiet=True)


PLANTS = ("ring", "chain", "two_state_chain", "swing_grid")


def _ablation(compiled, maps, big: bool):
    """The ablation the figure draws: computed (small plants), or on the swing grid (whose ablation takes
    minutes) every removal of its graph (ablation_targets) with costs and radii drawn at random, a tenth of
    them unstable."""
    from mesocircuit.experiments.ablation import ablate, ablation_targets

    if not big:
        return ablate(compiled, maps=maps)
    rng = np.random.default_rng(0)

    def entry(t):
        unstable = rng.random() < 0.1
        return SimpleNamespace(group=t.group, pathway=t.pathway, node=t.node, actuator=t.actuator, source=t.source,
                               target=t.target, cost_ratio=None if unstable else 1.0 + float(rng.exponential(0.05)),
                               spectral_radius=1.0 + float(rng.random()) * 0.05 if unstable else 0.6,
                               stable=not unstable)

    entries = [entry(t) for t in ablation_targets(compiled.graph)]
    pick = (lambda g: tuple(e for e in entries if e.group == g))
    return SimpleNamespace(graph=compiled.graph, maps=maps, classes=pick("classes"), nodes=pick("nodes"),
                           links=pick("links"), intact_h2=100.0, intact_spectral_radius=0.6)


# the swing grid's figures take about two minutes to build on 2 loaded cores: make test-slow runs them
@pytest.fixture(scope="module", params=[pytest.param(p, marks=pytest.mark.slow) if p == "swing_grid" else p
                                        for p in PLANTS])
def plant_figures(request, tmp_path_factory):
    """Every figure of `figures` and `ablate --figure` for one plant, as matplotlib Figures."""
    from mesocircuit.experiments.sweeps import tolerance_price

    name = request.param
    spec = _spec(name, tmp_path_factory.mktemp(name))
    big = name == "swing_grid"
    # the default sweep (spacings 1, 2, 4, 8) on the ring; the swing grid's 2nd/4th/8th are skipped anyway
    data = figure_data(spec, impulse_node=min(3, spec.plant.n_nodes - 1), ratio_nodes=16,
                       **({"ratio_spacings": (1, 2, 4)} if big else {}))
    if big:   # its tolerance-price sweep takes minutes: rows with its own counts at the default grid
        counts = dict(data.ratio[0].realized)
        rows = [{"tol": t, "feasible": True, "forward": counts["forward"],
                 "predictive_ifp": counts["predictive_ifp"],
                 "communicative_ifp": int(counts["communicative_ifp"] * (1 - i / 20)),
                 "realization_error": t * 10, "implemented_cost_ratio": 1.0 + t} for i, t in enumerate(TOLERANCE_GRID)]
    else:
        rows = tolerance_price(spec, TOLERANCE_GRID)
    sls = data.controllers["sls"]
    figs = {"impulse": draw_impulse(data), "sparsity": draw_sparsity(data), "memory_patch": draw_memory_patch(data),
            "ifp_ratio": draw_ratio(data),
            "tolerance_price": draw_tolerance_price(rows, title="Tolerance-price curve: what coarser tolerances "
                                                    "save and what they cost\n" + spec.plant.name + " (0-based)"),
            "ablation": draw_ablation(_ablation(sls, sls.maps, big))}
    return name, figs


FIGURES = ("impulse", "sparsity", "memory_patch", "ifp_ratio", "tolerance_price", "ablation")


@pytest.mark.parametrize("figure", FIGURES)
def test_no_text_overlaps_or_leaves_the_canvas(plant_figures, figure):
    name, figs = plant_figures
    problems = layout_problems(figs[figure])
    assert not problems, f"{figure} on the {name}:\n" + "\n".join(problems[:20])


def _data_points(fig) -> np.ndarray:
    """Display coordinates of every drawn data point: line vertices and scatter markers of every axes."""
    from matplotlib.collections import PathCollection

    pts = []
    for ax in fig.axes:
        for line in ax.get_lines():
            xy = np.column_stack([line.get_xdata(orig=False), line.get_ydata(orig=False)]).astype(float)
            if line.get_visible() and xy.size and line.get_marker() not in (None, "", "None", " "):
                pts.append(line.get_transform().transform(xy))
        for coll in ax.collections:
            if isinstance(coll, PathCollection) and coll.get_visible() and len(coll.get_offsets()):
                pts.append(coll.get_offset_transform().transform(np.asarray(coll.get_offsets(), dtype=float)))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


@pytest.mark.parametrize("figure", FIGURES)
def test_legends_stay_off_the_data_and_ticks_are_plain_numbers(plant_figures, figure):
    name, figs = plant_figures
    fig = figs[figure]
    texts = drawn_once(fig)   # the figure drawn (its layout final)
    renderer = fig.canvas.get_renderer()
    points = _data_points(fig)
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    for legend in legends:
        box = legend.get_window_extent(renderer)
        inside = points[(points[:, 0] > box.x0) & (points[:, 0] < box.x1) & (points[:, 1] > box.y0)
                        & (points[:, 1] < box.y1)]
        assert not inside.size, f"{figure} on the {name}: a legend covers data points at {inside[:3].round(1)}"
    # "9.4x10^0" is no way to write 9.4 on an axis
    ticks = {id(t) for ax in fig.axes for t in ax.get_xticklabels(which="both") + ax.get_yticklabels(which="both")}
    sci = [t.get_text() for t, _ in texts if id(t) in ticks and "times" in t.get_text()]
    assert not sci, f"{figure} on the {name}: tick labels in scientific notation: {sci[:5]}"


def test_the_link_map_takes_its_share_of_the_ablation_figure(plant_figures):
    # issue 31: a chain's link map was squashed into a strip of the figure
    name, figs = plant_figures
    fig = figs["ablation"]
    drawn_once(fig)
    renderer = fig.canvas.get_renderer()
    ax_net = fig.axes[0]
    box = ax_net.get_window_extent(renderer)
    # its longer side spans most of the figure's (a chain's map the figure's width)
    share = max(box.width / fig.bbox.width, box.height / fig.bbox.height)
    assert share >= 0.55, f"the {name}'s link map spans {share:.0%} of the figure"
    nodes = ax_net.collections[0].get_offset_transform().transform(
        np.concatenate([np.asarray(c.get_offsets(), dtype=float) for c in ax_net.collections
                        if len(c.get_offsets()) == 1]))
    spread = np.ptp(nodes, axis=0)
    assert max(spread[0] / box.width, spread[1] / box.height) >= 0.6, (name, spread, box)
