"""The paper's figures: every file is written, and what each figure shows is the program's own data
(simulated traces of the compiled graphs, solved sparsity, the memory pass, the pathway counts)."""

from pathlib import Path

import numpy as np
import pytest

from mesocircuit.analysis import count_pathways, memory, memory_patch
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.core.methods import METHODS
from mesocircuit.experiments.paper_figures import figure_data, write_figures
from mesocircuit.figures import PATHWAY_LABELS, draw_impulse, draw_memory_patch, draw_ratio, draw_sparsity
from mesocircuit.graph.execute import simulate
from mesocircuit.spec import load_spec
from mesocircuit.synthesis import SynthesisProblem, comm_latency, ring, synthesize

SPEC_PATH = Path(__file__).resolve().parent.parent / "examples" / "paper_ring.toml"
NAMES = ("impulse", "sparsity", "memory_patch", "ifp_ratio", "tolerance_price")
RATIO_NODES = 16
NODE = 3


@pytest.fixture(scope="module")
def spec():
    return load_spec(SPEC_PATH)


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    # a folder that does not exist yet: write_figures creates it
    return tmp_path_factory.mktemp("figs") / "nested" / "figures"


@pytest.fixture(scope="module")
def figures(spec, out_dir):
    return write_figures(spec, out_dir, impulse_node=NODE, ratio_nodes=RATIO_NODES)


@pytest.fixture(scope="module")
def solved(spec):
    """The three controllers solved and compiled here, independently of figures.py."""
    out = {}
    for method in METHODS:
        maps = synthesize(spec.plant, spec.problem.replace(method=method))
        out[method] = (maps, compile_maps(maps, tol=spec.compile_tol).graph)
    return out


# ------------------------------------------------------------------ files

def test_every_figure_is_written_as_png_and_svg(figures, out_dir):
    expected = [out_dir / f"{name}.{fmt}" for name in NAMES for fmt in ("png", "svg")]
    assert [Path(p) for p in figures.paths] == expected
    for path in expected:
        data = path.read_bytes()
        assert len(data) > 1000, path
        if path.suffix == ".png":
            assert data.startswith(b"\x89PNG\r\n\x1a\n"), path
        else:
            assert b"<svg" in data[:2000], path
    # atomic writes leave no temporary files behind
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(p.name for p in expected)


def test_every_figure_says_indices_are_0_based(figures, out_dir):
    for name in NAMES:
        text = (out_dir / f"{name}.svg").read_text()
        assert "0-based" in text, f"{name}.svg names nodes without saying they are 0-based"


# ------------------------------------------------------------------ impulse

def test_impulse_data_is_the_simulated_trace_of_each_compiled_graph(figures, solved, spec):
    steps = spec.problem.T + 1
    w = np.zeros((steps, spec.plant.n_states))
    w[0, NODE] = 1.0
    for method in METHODS:
        shown = figures.impulse[method]
        # the very graph the figure used, re-simulated
        again = simulate(figures.controllers[method].graph, w)
        np.testing.assert_array_equal(shown.x, again.x)
        np.testing.assert_array_equal(shown.u, again.u)
        # and a controller solved and compiled independently here
        maps, graph = solved[method]
        trace = simulate(graph, w)
        np.testing.assert_allclose(shown.x, trace.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(shown.u, trace.u, rtol=0, atol=1e-9)
        assert shown.normalized_cost == pytest.approx(maps.normalized_cost, rel=1e-9)


def test_impulse_heat_maps_draw_the_trace_arrays(figures):
    fig = draw_impulse(figures)
    heat = [ax for ax in fig.axes if ax.images]
    assert len(heat) == 2 * len(METHODS)
    rows = {"x": heat[:len(METHODS)], "u": heat[len(METHODS):]}
    for signal, axes in rows.items():
        for ax, method in zip(axes, METHODS):
            drawn = np.ma.filled(ax.images[0].get_array(), 0.0)
            np.testing.assert_array_equal(drawn, np.abs(getattr(figures.impulse[method], signal)).T)
    titles = [ax.get_title() for ax in heat[:len(METHODS)]]
    assert titles[0].startswith("LQR") and "1.000" in titles[0]
    assert titles[2].startswith("SLS") and f"{figures.impulse['sls'].normalized_cost:.3f}" in titles[2]
    assert "0-based" in heat[0].get_ylabel()


def test_sls_impulse_is_local_and_lqr_is_global(figures):
    # DESIGN.md: an impulse at node 3 moves only nodes 2, 3, 4 under SLS (above 1e-3 of the peak)
    def moved(r):
        x_nodes = np.flatnonzero(np.abs(r.x).max(axis=0) > 1e-3 * np.abs(r.x).max())
        u_nodes = r.actuator_node[np.abs(r.u).max(axis=0) > 1e-3 * np.abs(r.u).max()]
        return set(x_nodes.tolist()) | set(u_nodes.tolist())

    assert moved(figures.impulse["sls"]) == {2, 3, 4}
    assert moved(figures.impulse["lqr"]) == set(range(8))
    assert figures.impulse["sls"].normalized_cost == pytest.approx(1.037, abs=1e-3)
    assert figures.impulse["lqr"].normalized_cost == pytest.approx(1.0, abs=1e-9)


# ------------------------------------------------------------------ sparsity

def test_sparsity_patterns_are_the_solved_maps(figures, solved):
    for method in METHODS:
        maps, _ = solved[method]
        pattern = figures.sparsity[method]
        np.testing.assert_array_equal(pattern.M1, (maps.M[1] != 0).toarray())
        np.testing.assert_array_equal(pattern.R2, (maps.R[2] != 0).toarray())
    lqr = solved["lqr"][0]
    np.testing.assert_array_equal(figures.sparsity["lqr"].M1, lqr.K != 0)
    A_BK = (lqr.plant.A + lqr.plant.B @ lqr.K)
    np.testing.assert_array_equal(figures.sparsity["lqr"].R2, np.asarray(A_BK) != 0)
    # the local controllers stay within d = 2 hops; LQR's gain is dense
    assert figures.sparsity["lqr"].M1.all()
    assert not figures.sparsity["sls"].M1.all()


def test_sparsity_figure_draws_the_masks(figures):
    fig = draw_sparsity(figures)
    images = [ax.images[0].get_array() for ax in fig.axes if ax.images]
    expected = [figures.sparsity[m].M1 for m in METHODS] + [figures.sparsity[m].R2 for m in METHODS]
    for drawn, mask in zip(images, expected, strict=True):
        np.testing.assert_array_equal(np.asarray(drawn), mask)


# ------------------------------------------------------------------ memory patch

def test_memory_patch_is_the_memory_pass_of_the_spec_method(figures, solved, spec):
    assert figures.memory_method == spec.problem.method == "sls"
    assert figures.memory_node == NODE
    _, graph = solved["sls"]
    want = memory_patch(graph, NODE)
    got = figures.memory_patch
    assert got.node == want.node
    for name in ("sources", "lags", "held", "read", "latency"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(got.held, memory(figures.controllers["sls"].graph).patch(NODE).held)


def test_memory_patch_front_follows_the_communication_delay(figures, solved):
    maps, _ = solved["sls"]
    patch = figures.memory_patch
    hops = np.abs(patch.sources - NODE)  # ring distance; node 3 of 8 never wraps within d = 2
    np.testing.assert_array_equal(patch.latency, comm_latency(hops, maps.problem.comm_speed,
                                                              maps.problem.act_delay))
    # the triangle: farther sources arrive later, and nothing is held before it arrives
    assert patch.latency[hops == 2].min() > patch.latency[hops <= 1].max()
    for row, lat in enumerate(patch.latency):
        held = np.flatnonzero(patch.held[row])
        assert held.size and held.min() == lat + 1


def test_memory_patch_figure_draws_one_cell_per_held_entry(figures):
    fig = draw_memory_patch(figures)
    ax = fig.axes[0]
    filled = [p for p in ax.patches if p.get_fill()]
    assert len(filled) == int(figures.memory_patch.held.sum())
    cells = sorted((round(p.get_y() + 0.4), round(p.get_x() + 0.45)) for p in filled)
    assert cells == sorted(map(tuple, np.argwhere(figures.memory_patch.held).tolist()))
    assert "0-based" in ax.get_ylabel()


# ------------------------------------------------------------------ IFP ratio

def test_ratio_points_are_count_pathways_of_the_compiled_graphs(figures):
    assert [p.spacing for p in figures.ratio] == [1, 2, 4, 8]
    point = figures.ratio[1]
    assert (point.n_nodes, point.n_actuators, point.locality) == (RATIO_NODES, RATIO_NODES // 2, 2)
    plant = ring(RATIO_NODES, spectral_radius=figures.ratio_spectral_radius,
                 actuated=list(range(0, RATIO_NODES, 2)))
    problem = SynthesisProblem(method="sls", horizon=figures.ratio_horizon, locality=2, comm_speed=1,
                               act_delay=0, fir=False)
    maps = synthesize(plant, problem)
    counts = count_pathways(compile_maps(maps, tol=figures.spec.compile_tol).graph, maps)
    assert dict(point.realized) == counts.realized
    assert dict(point.allowed) == counts.allowed
    assert dict(point.ratio) == counts.ratio
    # the paper's claim: m forward paths, n predictive IFPs, and more IFPs per forward path as m falls
    for p in figures.ratio:
        assert p.realized["forward"] == p.n_actuators
        assert p.realized["predictive_ifp"] == RATIO_NODES
        assert p.ratio["realized"] > 1
    ratios = [p.ratio["realized"] for p in figures.ratio]
    assert ratios == sorted(ratios) and ratios[-1] > ratios[0]


def test_ratio_figure_plots_the_points(figures):
    fig = draw_ratio(figures)
    count_ax, ratio_ax = fig.axes[:2]
    by_label = {line.get_label(): line for line in count_ax.get_lines()}
    for key, label in PATHWAY_LABELS.items():
        np.testing.assert_array_equal(by_label[label].get_ydata(), [p.realized[key] for p in figures.ratio])
    dashed = [line for line in count_ax.get_lines() if line.get_linestyle() == "--"]
    allowed = {tuple(line.get_ydata()) for line in dashed}
    assert allowed == {tuple(p.allowed[key] for p in figures.ratio) for key in PATHWAY_LABELS}
    solid = [line for line in ratio_ax.get_lines() if line.get_linestyle() == "-"]
    np.testing.assert_array_equal(solid[0].get_ydata(), [p.ratio["realized"] for p in figures.ratio])
    assert "0-based" in count_ax.get_xlabel()


# ------------------------------------------------------------------ inputs

def test_bad_impulse_node_is_refused_with_the_valid_range(spec, tmp_path):
    with pytest.raises(InputError, match=r"0\.\.7"):
        write_figures(spec, tmp_path, impulse_node=8)
    assert not any(tmp_path.iterdir())


def test_an_unstabilizable_ratio_sweep_names_the_density(spec):
    with pytest.raises(InfeasibleError, match="every 4th node"):
        figure_data(spec, ratio_nodes=8, ratio_spacings=(4,), ratio_spectral_radius=1.8)


def test_a_controller_without_memory_draws_a_note(spec):
    data = figure_data(spec.with_overrides(method="lqr"), ratio_nodes=4, ratio_spacings=(1,))
    assert data.memory_method == "lqr" and data.memory_patch.sources.size == 0
    fig = draw_memory_patch(data)
    assert "holds no memory" in fig.axes[0].texts[0].get_text()


TEX_NAMES = [r"x$\undefinedcmd{$y", r"cost $\frac{1}{2}$ of a$b", "$", r"a\$b", "$$"]


def test_a_plant_name_with_tex_is_drawn_as_typed(figures, spec):
    # the plant's name is a file's stem; figures show it in their titles as plain text, never as mathtext
    import dataclasses
    import html

    from mesocircuit.figures.render import render as _render

    name = " ".join(TEX_NAMES)
    named = dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, name=name))
    data = dataclasses.replace(figures, spec=named)
    for draw in (draw_impulse, draw_sparsity, draw_memory_patch):
        # drawing parses every text (an unknown TeX command there raised ValueError)
        assert f"{html.escape(name, quote=False)}: 8 nodes" in _render(draw(data), "svg", 40).decode(), draw.__name__


@pytest.mark.parametrize("name", TEX_NAMES)
def test_plain_text_renders_each_name_as_typed(name):
    import html

    from matplotlib.figure import Figure

    from mesocircuit.figures.render import plain_text, render as _render

    fig = Figure()
    fig.suptitle(plain_text(name))
    assert html.escape(name, quote=False) in _render(fig, "svg", 50).decode()
    assert _render(fig, "png", 50).startswith(b"\x89PNG")


def test_sweep_labels_with_dollars_are_plain_text():
    from mesocircuit.experiments.plots import draw_sweep
    from mesocircuit.figures.render import render as _render

    rows = [{"x": 1.0, "y": 2.0, "by": r"$\nope{$", "feasible": True}, {"x": 2.0, "y": 3.0, "by": "$", "feasible": True}]
    fig = draw_sweep(rows, "x", "y", by="by")
    svg = _render(fig, "svg", 50).decode()
    assert r"by = $\nope{$" in svg and "by = $" in svg


# ------------------------------------------------------------------ a user's own plant (issue 24, item 8)

@pytest.fixture(scope="module")
def swing_spec(tmp_path_factory):
    """A user's plant brought as matrices: a 6-bus swing ring, two states per bus, generators at 0, 2, 4."""
    import networkx as nx

    from mesocircuit.spec import spec_from_options
    from mesocircuit.synthesis.swing import swing_plant

    rng = np.random.default_rng(11)
    plant = swing_plant(nx.cycle_graph(6), inertia=rng.uniform(2, 6, 6), damping=rng.uniform(0.5, 1.5, 6), dt=0.2,
                        generators=[0, 2, 4])
    path = tmp_path_factory.mktemp("swing") / "swing6.npz"
    np.savez(path, A=np.asarray(plant.A.toarray() if hasattr(plant.A, "toarray") else plant.A),
             B=np.asarray(plant.B.toarray() if hasattr(plant.B, "toarray") else plant.B),
             state_node=plant.state_node, actuator_node=plant.actuator_node, edges=np.array(nx.cycle_graph(6).edges))
    return spec_from_options(kind="matrices", file=str(path), method="sls", locality=2, comm_speed=1, horizon=8,
                             fir=False, input_weight=0.01)


@pytest.fixture(scope="module")
def swing_figures(swing_spec):
    return figure_data(swing_spec, impulse_node=3, ratio_spacings=(1, 2, 3))


def test_a_users_plant_gets_its_own_ifp_sweep_not_the_paper_ring(swing_figures, swing_spec):
    data = swing_figures
    assert data.ratio_plant == "plant"
    # every point is the user's plant (6 buses), its actuators thinned: 3, then 0 and 2 (every 2nd), then 0
    assert [p.n_nodes for p in data.ratio] == [swing_spec.plant.n_nodes] * len(data.ratio)
    for p in data.ratio:
        kept = np.asarray(swing_spec.plant.actuator_node)[np.arange(0, swing_spec.plant.n_inputs, p.spacing)]
        assert p.actuator_node == tuple(kept.tolist()) and p.n_actuators == kept.size
        assert p.realized["forward"] <= p.n_actuators
    skipped = {s for s, _ in data.ratio_skipped}
    assert {p.spacing for p in data.ratio} | skipped == {1, 2, 3}
    # the full-density point is the figures' own SLS controller, counted by count_pathways
    full = next(p for p in data.ratio if p.spacing == 1)
    counts = count_pathways(data.controllers["sls"].graph, data.controllers["sls"].maps)
    assert dict(full.realized) == counts.realized and dict(full.allowed) == counts.allowed
    fig = draw_ratio(data)
    assert "64-node ring" not in fig._suptitle.get_text() and "ring" not in fig._suptitle.get_text()
    assert swing_spec.plant.name in fig._suptitle.get_text()
    assert "actuator" in fig.axes[0].get_xticklabels()[0].get_text()


def test_the_impulse_title_names_the_state_the_impulse_is_at(swing_figures):
    data = swing_figures
    state = int(np.flatnonzero(data.spec.plant.state_node == 3)[0])
    assert state == 6 and all(r.state == state for r in data.impulse.values())
    # the trace starts where the title says: x(1) = R(1) e_6 moves state 6
    assert all(np.abs(r.x[1, state]) > 0 for r in data.impulse.values())
    title = draw_impulse(data)._suptitle.get_text()
    assert "e_6" in title and "at node 3" in title and "e_3" not in title


def test_the_memory_patch_axis_says_lag_is_k_minus_1(figures):
    label = draw_memory_patch(figures).axes[0].get_xlabel()
    assert "lag = k \u2212 1" in label and "R(k)" in label


def test_tolerance_price_labels_stay_below_the_title():
    from mesocircuit.figures.draw import draw_tolerance_price

    rows = [{"tol": t, "feasible": True, "forward": 4, "predictive_ifp": 8, "communicative_ifp": 16,
             "realization_error": t, "implemented_cost_ratio": 1.0 + t} for t in (1e-12, 1e-8, 1e-4, 1e-1)]
    fig = draw_tolerance_price(rows, title="Tolerance-price curve: what coarser tolerances save and what they cost\n"
                                           "paper_ring: 8 nodes, actuators at nodes 0, 2, 4, 6; d = 2 (0-based)")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    title_bottom = fig._suptitle.get_window_extent(renderer).y0
    for ax in fig.axes:
        label = ax.yaxis.label.get_window_extent(renderer)
        assert label.y1 <= title_bottom, (ax.get_ylabel(), label.y1, title_bottom)
        assert label.height <= ax.get_window_extent(renderer).height, ax.get_ylabel()


def _entry(ratio, pathway="communicative_ifp", rho=0.5, **more):
    from types import SimpleNamespace

    return SimpleNamespace(cost_ratio=ratio, pathway=pathway, spectral_radius=rho, stable=ratio is not None, **more)


def test_ablation_marks_unstable_entries_on_a_strip_not_as_bars():
    from matplotlib.figure import Figure

    from mesocircuit.experiments.plots import _bars

    entries = [_entry(1.2), _entry(None, rho=1.31), _entry(3.0), _entry(None, rho=1.05)]
    ax = Figure().subplots()
    _bars(ax, entries, ["a", "b", "c", "d"], "classes")
    bars = [p for p in ax.patches if p.get_height() > 0]
    # one bar per finite cost, at its place and height; no bar stands for an unstable entry
    assert sorted((round(b.get_x() + b.get_width() / 2), b.get_height()) for b in bars) == [(0, 1.2), (2, 3.0)]
    assert not any(p.get_hatch() for p in ax.patches)
    strip = [child for child in ax.child_axes]
    assert len(strip) == 1
    marked = strip[0].collections[0].get_offsets()
    np.testing.assert_array_equal(np.asarray(marked)[:, 0], [1, 3])
    assert {t.get_text() for t in strip[0].texts} == {"rho 1.310", "rho 1.050"}


def test_link_map_colours_tell_a_costly_link_from_a_cheap_one(paper_compiled_for_figures):
    from types import SimpleNamespace

    from mesocircuit.experiments.plots import draw_ablation, link_norm

    compiled = paper_compiled_for_figures
    links = [_entry(None if v is None else 1.0 + v, source=s, target=t) for v, (s, t) in
             zip((1e-9, 0.02, 0.11, None), ((0, 1), (1, 2), (2, 3), (3, 4)))]
    result = SimpleNamespace(graph=compiled.graph, maps=compiled.maps, links=links, entries=links, classes=[], nodes=[],
                             intact_h2=1.0, intact_spectral_radius=0.6)
    fig = draw_ablation(result)
    cax = next(ax for ax in fig.axes if ax.get_label() == "<colorbar>")
    shown = cax._colorbar.norm
    assert shown.vmax == pytest.approx(0.11) and shown.vmin == pytest.approx(link_norm([1e-9, 0.02, 0.11]).vmin)
    # 0.02 and 0.11 lie a fifth of the colour scale apart or more (0.09 on the old 1e-9..0.11 log scale)
    assert shown(0.11) - shown(0.02) >= 0.2
    arrows = [p for p in fig.axes[0].patches if type(p).__name__ == "FancyArrowPatch"]
    colours = [tuple(np.round(a.get_edgecolor(), 3)) for a in arrows]
    assert len(set(colours)) == len(colours)   # every link its own colour, the unstable one black


@pytest.fixture(scope="module")
def paper_compiled_for_figures(figures):
    return figures.controllers["sls"]
