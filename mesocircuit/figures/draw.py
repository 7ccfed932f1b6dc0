"""Drawing of the paper's figures (matplotlib Figures) from their FigureData (figures/data.py): impulse responses,
sparsity, one node's memory patch, the IFP ratio over actuator density and the tolerance-price curve
(experiments/paper_figures.py computes the data and writes the files)."""

from __future__ import annotations

from mesocircuit.figures.render import plain_text  # first: it selects the Agg backend

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, LogNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from mesocircuit.analysis.report import short_list  # noqa: E402
from mesocircuit.figures.data import FigureData, RatioPoint, ordinal  # noqa: E402
from mesocircuit.graph.kinds import EdgeClass  # noqa: E402
from mesocircuit.graph.styles import EDGE_CLASS_STYLE  # noqa: E402
from mesocircuit.core.methods import METHOD_TITLES, METHODS  # noqa: E402
from mesocircuit.spec import Spec  # noqa: E402

__all__ = ["draw_impulse", "draw_sparsity", "draw_memory_patch", "draw_ratio", "draw_tolerance_price", "plain_axis",
           "problem_line", "PATHWAY_LABELS", "PATHWAY_COLORS", "PATHWAY_DASHED", "PATHWAY_MARKERS"]

PATHWAY_LABELS = {"forward": "forward paths", "predictive_ifp": "predictive IFPs",
                  "communicative_ifp": "communicative IFPs"}
_PATHWAY_CLASS = {"forward": EdgeClass.FORWARD, "predictive_ifp": EdgeClass.PREDICTIVE_IFP,
                  "communicative_ifp": EdgeClass.COMMUNICATIVE_IFP}
# the edge-class colours of the DOT export and the viewer: one table (graph/styles.py)
PATHWAY_COLORS = {key: EDGE_CLASS_STYLE[cls].hex for key, cls in _PATHWAY_CLASS.items()}
# the table's dashed classes (communicative IFPs, dashed in the DOT export) share their colour with another class
# (predictive IFPs, both red): the figures draw them with square markers, and dashed where a line's style does not
# already say something else (the ratio figure's dashes mean "allowed")
PATHWAY_DASHED = {key: EDGE_CLASS_STYLE[cls].dashed for key, cls in _PATHWAY_CLASS.items()}
PATHWAY_MARKERS = {key: "s" if dashed else "o" for key, dashed in PATHWAY_DASHED.items()}
RATIO_COLOR = "#7b241c"
SPARSITY_COLOR = "#1f4e79"
IMPULSE_CMAP = "magma_r"
# heat maps are on a log scale down to this fraction of each row's peak; exact zeros stay white
IMPULSE_FLOOR = 1e-4


def problem_line(spec: Spec) -> str:
    """The figures' subtitle: the plant, its actuators and the problem (d, c, a, T, FIR or truncated)."""
    p = spec.problem
    d = "none" if p.locality is None else p.locality
    c = "inf" if p.comm_speed is None else f"{p.comm_speed:g}"
    return (f"{plain_text(spec.plant.name)}: {spec.plant.n_nodes} nodes, actuators at nodes "
            f"{short_list(spec.plant.actuated_nodes, 10)}; d = {d}, c = {c}, a = {p.act_delay}, T = {p.T}, "
            f"{'FIR' if p.fir else 'truncated'}")


def _state_axis(plant) -> tuple[str, list[str]]:
    """Axis label and tick labels for the state rows: node names when every node has one state."""
    if plant.n_states == plant.n_nodes and np.array_equal(plant.state_node, np.arange(plant.n_nodes)):
        return "node (0-based)", [str(i) for i in range(plant.n_states)]
    return "state (0-based) @ node", [f"{i}@{int(v)}" for i, v in enumerate(plant.state_node)]


def _set_ticks(axis_set, labels, limit=24):
    """Ticks at every row/column when there are few, else at evenly spaced ones."""
    n = len(labels)
    step = max(1, int(np.ceil(n / limit)))
    pos = np.arange(0, n, step)
    axis_set(pos, [labels[i] for i in pos])


def _cost_text(r) -> str:
    return "n/a" if r.normalized_cost is None else f"{r.normalized_cost:.3f}"


def draw_impulse(data: FigureData) -> Figure:
    plant = data.spec.plant
    node_label, state_ticks = _state_axis(plant)
    act_ticks = [str(int(v)) for v in plant.actuator_node]
    T = data.impulse[METHODS[0]].x.shape[0] - 1
    fig = Figure(figsize=(13.5, 7.2), layout="constrained")
    # the input row at least half the state row's height: its axis label must fit beside it
    heights = [plant.n_states, max(plant.n_inputs, 3, 0.5 * plant.n_states)]
    axes = fig.subplots(2, len(METHODS), sharex=True, gridspec_kw={"height_ratios": heights})
    # about 5.6 in of the figure's height hold the panels; a tick label needs about 0.2 in
    tick_limits = [max(2, int(5.6 * h / sum(heights) / 0.2)) for h in heights]
    cmap = matplotlib.colormaps[IMPULSE_CMAP].with_extremes(bad="white", under="white")
    for row, (signal, ticks, ylabel) in enumerate((("x", state_ticks, node_label),
                                                  ("u", act_ticks, "actuator at node (0-based)"))):
        arrays = [np.abs(getattr(data.impulse[m], signal)) for m in METHODS]
        peak = max(float(a.max(initial=0.0)) for a in arrays)
        norm = LogNorm(vmin=max(peak, 1e-300) * IMPULSE_FLOOR, vmax=max(peak, 1e-300))
        image = None
        for col, (method, arr) in enumerate(zip(METHODS, arrays)):
            ax = axes[row, col]
            shown = np.ma.masked_equal(arr.T, 0.0)
            image = ax.imshow(shown, aspect="auto", origin="lower", cmap=cmap, norm=norm, interpolation="nearest",
                              extent=(-0.5, T + 0.5, -0.5, arr.shape[1] - 0.5))
            _set_ticks(ax.set_yticks, ticks, limit=tick_limits[row])
            if row == 0:
                r = data.impulse[method]
                ax.set_title(f"{METHOD_TITLES[method]}   normalized cost {_cost_text(r)}", fontsize=11)
                ax.axhline(float(r.state), color="#2e86c1",
                           lw=0.8, ls=":", alpha=0.8)
            else:
                ax.set_xlabel("time step k")
                ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            if col == 0:
                ax.set_ylabel(("|x(k)|\n" if row == 0 else "|u(k)|\n") + ylabel)
        cbar = fig.colorbar(image, ax=axes[row, :].tolist(), extend="min", pad=0.01, aspect=25)
        cbar.set_label(f"|{signal}(k)|", fontsize=10)
    state = data.impulse[METHODS[0]].state
    fig.suptitle(f"Impulse w(0) = e_{state} (state {state}) at node {data.impulse_node} (0-based; dotted line), "
                 f"simulated on each compiled controller\n{problem_line(data.spec)}\n"
                 f"colour: log scale down to {IMPULSE_FLOOR:g} of each row's peak; white: smaller, or exactly 0",
                 fontsize=11)
    return fig


def draw_sparsity(data: FigureData) -> Figure:
    plant = data.spec.plant
    node_label, state_ticks = _state_axis(plant)
    act_ticks = [str(int(v)) for v in plant.actuator_node]
    n, m = plant.n_states, plant.n_inputs
    # cells about square without fixing the aspect (which constrained layout cannot place well)
    cell = float(np.clip(9.5 / (len(METHODS) * n), 0.02, 0.42))
    fig = Figure(figsize=(len(METHODS) * n * cell + 2.4, (max(m, 2) + n) * cell + 3.0), layout="constrained")
    axes = fig.subplots(2, len(METHODS), gridspec_kw={"height_ratios": [max(m, 2), n]})
    cmap = ListedColormap(["white", SPARSITY_COLOR])
    names = {"lqr": ("M(1) = K", "R(2) = A + BK")}
    for col, method in enumerate(METHODS):
        pat = data.sparsity[method]
        m_name, r_name = names.get(method, ("M(1)", "R(2)"))
        for row, (mask, name, rows_ticks, rows_label) in enumerate((
                (pat.M1, m_name, act_ticks, "actuator at node (0-based)"),
                (pat.R2, r_name, state_ticks, node_label))):
            ax = axes[row, col]
            ax.imshow(mask, cmap=cmap, vmin=0, vmax=1, interpolation="nearest", aspect="auto")
            ax.set_title(f"{METHOD_TITLES[method]}: {name}   ({int(mask.sum())} of {mask.size} nonzero)",
                         fontsize=10)
            # a tick label needs about 0.2 in of height and (at 10 pt) 0.085 in per character of width
            label_in = 0.085 * max(len(t) for t in state_ticks) + 0.12
            _set_ticks(ax.set_xticks, state_ticks, limit=max(2, int(mask.shape[1] * cell / label_in)))
            _set_ticks(ax.set_yticks, rows_ticks, limit=max(2, int(mask.shape[0] * cell / 0.2)))
            if mask.shape[1] <= 24:
                ax.set_xticks(np.arange(-0.5, mask.shape[1]), minor=True)
                ax.set_yticks(np.arange(-0.5, mask.shape[0]), minor=True)
                ax.grid(which="minor", color="#bbbbbb", lw=0.5)
                ax.tick_params(which="minor", length=0)
            ax.set_xlabel(f"source {node_label}", fontsize=9)
            if col == 0:
                ax.set_ylabel(rows_label, fontsize=9)
    fig.legend(handles=[Patch(color=SPARSITY_COLOR, label="nonzero entry of the solved map"),
                        Patch(facecolor="white", edgecolor="#999999", label="zero")],
               loc="outside lower center", ncol=2, fontsize=9)
    fig.suptitle(f"Sparsity of M(1) and R(2) (rows: where the signal is used, columns: where it comes from; "
                 f"0-based)\n{problem_line(data.spec)}", fontsize=11)
    return fig


def draw_memory_patch(data: FigureData) -> Figure:
    patch = data.memory_patch
    plant = data.spec.plant
    one_state = plant.n_states == plant.n_nodes
    fig = Figure(figsize=(12, max(3.2, 1.1 + 0.45 * max(patch.sources.size, 1))), layout="constrained")
    ax = fig.subplots()
    title = (f"Memory patch at node {patch.node} (0-based), {METHOD_TITLES.get(data.memory_method, data.memory_method)}"
             f" controller: {int(patch.held.sum())} delay cells")
    if patch.sources.size == 0:
        ax.text(0.5, 0.5, f"node {patch.node} holds no memory in the {data.memory_method} controller",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        fig.suptitle(title, fontsize=11)
        return fig
    palette = matplotlib.colormaps["tab10" if patch.sources.size <= 10 else "tab20"]
    source_nodes = np.asarray(plant.state_node)[patch.sources]
    n_lags = patch.lags.size
    for r, (src, latency) in enumerate(zip(patch.sources, patch.latency)):
        colour = palette(r % palette.N)
        for lag in np.flatnonzero(patch.held[r]):
            ax.add_patch(Rectangle((lag - 0.45, r - 0.4), 0.9, 0.8, facecolor=colour, edgecolor="none"))
        # the value at the link latency arrives this step (from the link or the node's own summer)
        ax.add_patch(Rectangle((latency - 0.45, r - 0.4), 0.9, 0.8, fill=False, edgecolor=colour, lw=1.4, ls="--"))
    reads = np.argwhere(patch.read)
    ax.scatter(reads[:, 1], reads[:, 0], s=9, color="black", zorder=3)
    # the front: the boundary before the first stored lag of each source (latency + 1), the
    # triangle that communication delay cuts into the patch
    edge = patch.latency + 0.5
    rows = np.arange(patch.sources.size)
    ax.plot(np.repeat(edge, 2), np.column_stack([rows - 0.5, rows + 0.5]).ravel(), color="#444444", lw=1.4)
    ax.set_xlim(-0.6, n_lags - 0.4)
    ax.set_ylim(patch.sources.size - 0.5, -0.5)
    ax.set_xticks(patch.lags)
    labels = [f"{int(j)}" if one_state else f"{int(j)}@{int(v)}" for j, v in zip(patch.sources, source_nodes)]
    ax.set_yticks(np.arange(patch.sources.size), labels)
    ax.set_ylabel(r"source of $\hat\delta_j$: " + ("node j (0-based)" if one_state else "state j @ node (0-based)"))
    ax.set_xlabel("lag = k \u2212 1: the gains R(k) and M(k) read lag k \u2212 1 (steps into the past; the most recent "
                  "value on the left)")
    ax.set_aspect("equal")
    ax.tick_params(length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    handles = [Patch(facecolor="#999999", label="delay cell held at this node (colour: source node)"),
               Patch(facecolor="none", edgecolor="#666666", ls="--", label="arrives this step (link latency)"),
               Line2D([], [], color="#444444", lw=1.2, label="front: first stored lag = latency + 1"),
               Line2D([], [], marker="o", ls="", color="black", markersize=3, label="read by a gain (R or M)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(f"{title}\n{problem_line(data.spec)}", fontsize=11)
    return fig


def _density_label(point: RatioPoint, unit: str = "node") -> str:
    every = f"every {unit}" if point.spacing == 1 else f"every {ordinal(point.spacing)} {unit}"
    return (f"{point.density}\n({every})\n"
            f"m = {point.n_actuators}, d = {point.locality}")


def plain_axis(ax, values, axis: str = "y") -> None:
    """Scale and ticks for positive counts or ratios, read as plain numbers: linear from 0 when they span
    less than a decade (a single point included), else log with ticks at 1, 2, 5 x 10^k written "20", "500"
    (never "2x10^1"), no minor labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    positive = [float(v) for v in values if v is not None and np.isfinite(v) and v > 0]
    lo, hi = (min(positive), max(positive)) if positive else (1.0, 1.0)
    target = ax.yaxis if axis == "y" else ax.xaxis
    set_scale, set_lim = (ax.set_yscale, ax.set_ylim) if axis == "y" else (ax.set_xscale, ax.set_xlim)
    if hi / lo < 10:
        set_scale("linear")
        set_lim(0, hi * 1.3)
        target.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10]))
        return
    set_scale("log")
    decades = np.log10(hi / lo)
    set_lim(lo / 1.6, hi * 1.9)
    target.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades <= 3 else (1.0,)))
    target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(NullFormatter())


def draw_ratio(data: FigureData) -> Figure:
    points = data.ratio
    xs = np.arange(len(points))
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    ax_count, ax_ratio = fig.subplots(1, 2)
    handles = []
    counts = []
    for key, label in PATHWAY_LABELS.items():
        colour, marker = PATHWAY_COLORS[key], PATHWAY_MARKERS[key]
        realized = [p.realized[key] for p in points]
        allowed = [p.allowed[key] for p in points]
        counts += realized + allowed
        ax_count.plot(xs, allowed, ls="--", marker=marker, markersize=9, markerfacecolor="none", color=colour, lw=1.2)
        handles += ax_count.plot(xs, realized, ls="-", marker=marker, markersize=4, color=colour, lw=1.6, label=label)
    # the realized counts written beside their points; at one density the three labels stack by value
    _label_points(ax_count, xs, {key: [p.realized[key] for p in points] for key in PATHWAY_LABELS},
                  {key: PATHWAY_COLORS[key] for key in PATHWAY_LABELS})
    plain_axis(ax_count, counts)
    ax_count.set_ylabel("pathway count")
    ax_count.set_title("pathways per kind", fontsize=11)
    ratio_realized = [p.ratio["realized"] for p in points]
    ratio_allowed = [p.ratio["allowed"] for p in points]
    ax_ratio.plot(xs, ratio_allowed, ls="--", marker="o", markersize=9, markerfacecolor="none", color=RATIO_COLOR,
                  lw=1.2)
    handles += ax_ratio.plot(xs, ratio_realized, ls="-", marker="o", markersize=4, color=RATIO_COLOR, lw=1.6,
                             label="(predictive + communicative IFPs) / forward paths")
    for x, v in zip(xs, ratio_realized):
        ax_ratio.annotate(f"{v:.3g}", (x, v), textcoords="offset points", xytext=(8, -4), fontsize=8,
                          color=RATIO_COLOR, va="top")
    plain_axis(ax_ratio, ratio_realized + ratio_allowed)
    ax_ratio.set_ylabel("IFPs per forward path")
    ax_ratio.set_title("IFP / forward ratio", fontsize=11)
    own = data.ratio_plant == "plant"
    for ax in (ax_count, ax_ratio):
        ax.set_xticks(xs, [_density_label(p, "actuator" if own else "node") for p in points], fontsize=8.5)
        # a lone density sits in the middle of a unit-wide axis, not on its edge
        ax.set_xlim(-0.6 if len(points) > 1 else -1.0, len(points) - 0.4 if len(points) > 1 else 1.0)
        ax.grid(True, which="major", color="#e5e5e5", lw=0.6)
        ax.set_xlabel("actuator density\n(the plant's actuators 0, s, 2s, ... kept, in B's column order; 0-based)"
                      if own else "actuator density (actuators at nodes 0, s, 2s, ...; 0-based)", fontsize=9.5)
    style = [Line2D([], [], color="#555555", ls="-", marker="o", markersize=4,
                    label="realized: gains in the compiled graph (count_pathways)"),
             Line2D([], [], color="#555555", ls="--", marker="o", markersize=9, markerfacecolor="none",
                    label="allowed by the locality and delay constraints")]
    # the legends below the axes, never over a point
    fig.legend(handles=handles + style, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    n = points[0].n_nodes if points else 0
    if own:
        p = data.spec.problem
        d = p.locality if data.ratio_locality is None else data.ratio_locality
        skipped = "".join(f"\nevery {ordinal(s_)} actuator skipped: {plain_text(why)}"
                          for s_, why in data.ratio_skipped)
        fig.suptitle(f"Internal feedback against forward paths as actuators get sparse: SLS on the spec's plant "
                     f"{plain_text(data.spec.plant.name)} ({n} nodes, {data.spec.plant.n_inputs} actuators)\n"
                     f"its own problem: d = {'none' if d is None else d}, "
                     f"c = {'inf' if p.comm_speed is None else f'{p.comm_speed:g}'}, a = {p.act_delay}, "
                     f"T = {data.ratio_horizon}, {'FIR' if p.fir else 'truncated'}" + skipped, fontsize=11)
        return fig
    locality = ("d = max(2, s): the tightest locality each density admits" if data.ratio_locality is None
                else f"d = {data.ratio_locality} at every density")
    fig.suptitle(f"Internal feedback outnumbers forward paths, more so as actuators get sparse: SLS on a {n}-node "
                 f"ring\n(spectral radius {data.ratio_spectral_radius:g}, c = 1, actuation delay 0, "
                 f"T = {data.ratio_horizon}, truncated; {locality})"
                 + ("\nthe paper's 1.8 is not stabilizable from every 4th node: the ring has an uncontrollable mode at "
                    "0.6 (1 + 2 cos(pi/4)) = 1.45" if data.ratio_spectral_radius != 1.8 and
                    max((p.spacing for p in points), default=1) >= 4 else ""), fontsize=11)
    return fig


def _label_points(ax, xs, series: dict, colours: dict) -> None:
    """Each series' value written to the right of its point; where values of several series meet at one x
    (forward and predictive counts coincide at full actuation), the labels are spread apart vertically
    (in points, bottom to top by value), so that no two print on each other."""
    for i, x in enumerate(xs):
        here = sorted(((series[k][i], k) for k in series), key=lambda t: (t[0], list(series).index(t[1])))
        for rank, (v, key) in enumerate(here):
            # lowest label below its point, the others above, each a line above the one before at equal values
            same = [w for w, _ in here[:rank] if w == v or (v > 0 and w > 0 and abs(np.log10(v / w)) < 0.06)]
            dy = -11 if rank == 0 else 3 + 10 * len(same)
            ax.annotate(f"{v}", (x, v), textcoords="offset points", xytext=(8, dy), fontsize=8, color=colours[key])


def draw_tolerance_price(rows: list[dict], title: str = "") -> Figure:
    """Realized pathway counts, realization error and the implemented loop's cost against tol. `title`
    is matplotlib text, as for draw_ablation."""
    rows = [r for r in rows if r.get("feasible")]
    tol = np.array([r["tol"] for r in rows], dtype=float)
    order = np.argsort(tol)
    tol = tol[order]
    rows = [rows[i] for i in order]
    fig = Figure(figsize=(13, 4.8), layout="constrained")
    ax_c, ax_e, ax_h = fig.subplots(1, 3)
    for key, label in PATHWAY_LABELS.items():
        ax_c.plot(tol, [r[key] for r in rows], marker=PATHWAY_MARKERS[key], ls="--" if PATHWAY_DASHED[key] else "-",
                  color=PATHWAY_COLORS[key], label=label)
    ax_c.set_ylabel("realized pathways")
    ax_c.set_title("pathways kept", fontsize=10)
    ax_c.legend(fontsize=9)
    err = np.array([r.get("realization_error") or np.nan for r in rows], dtype=float)
    ax_e.plot(tol, np.maximum(err, 1e-18), marker="o", color="#1f4e79")
    ax_e.set_yscale("log")
    # short, two-line labels: a label longer than its axes runs past it into the figure's title
    ax_e.set_title("realization error (0 drawn at 1e-18)", fontsize=10)
    ax_e.set_ylabel("max |response - map|, k <= T")
    price = np.array([np.nan if r.get("implemented_cost_ratio") is None else r["implemented_cost_ratio"] - 1.0
                      for r in rows], dtype=float)
    ax_h.plot(tol, np.maximum(np.abs(price), 1e-18), marker="o", color="#7b241c")
    ax_h.set_yscale("log")
    ax_h.set_title("price in cost (0 drawn at 1e-18)", fontsize=10)
    ax_h.set_ylabel("|H2 at tol / H2 with every gain - 1|")
    for ax in (ax_c, ax_e, ax_h):
        ax.set_xscale("log")
        ax.set_xlabel("tol (gains with |g| <= tol max|g| dropped)")
        ax.grid(True, color="#e5e5e5")
    fig.suptitle(title or "Tolerance-price curve: what coarser tolerances save and what they cost", fontsize=11)
    return fig
