"""Figures of the experiments: the ablation map (the network with every communicative link coloured
by the cost its removal adds, beside bar charts per class, node and link) and sweep plots of any two
columns (the tolerance-price curve is one of the paper's figures: figures/draw.py). Each function returns a matplotlib Figure; `write_figure` renders PNG and SVG atomically."""

from __future__ import annotations

from pathlib import Path

import matplotlib.ticker
import numpy as np

from mesocircuit.figures.draw import PATHWAY_COLORS, PATHWAY_LABELS
from mesocircuit.figures.render import plain_text, render
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

__all__ = ["draw_ablation", "draw_sweep", "write_figure", "UNSTABLE_COLOR"]

UNSTABLE_COLOR = "#111111"
INCREASE_CMAP = "viridis_r"
# the link map's colour scale spans this many decades below the costliest link
LINK_DECADES = 2.0


def write_figure(fig: Figure, out_dir, name: str, dpi: int = 150) -> list[Path]:
    """Render `fig` to out_dir/name.png and .svg (both rendered before either is written)."""
    from mesocircuit.io.atomic import atomic_write_all

    out_dir = Path(out_dir)
    payloads = {out_dir / f"{name}.{fmt}": render(fig, fmt, dpi) for fmt in ("png", "svg")}
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_all(payloads)
    return list(payloads)


def _positions(graph, maps) -> tuple[dict, str]:
    """Node positions for the link map, chosen from the topology as the viewer chooses them (a line for a
    path, a circle for a ring, the lattice for a grid, a force layout otherwise), and the layout's kind."""
    import networkx as nx

    from mesocircuit.viewer.layout import grid_shape, node_layout

    topo = maps.plant.topology if maps is not None else nx.cycle_graph(graph.n_nodes)
    n = graph.n_nodes
    edges = np.array(sorted((min(u, v), max(u, v)) for u, v in topo.edges() if u != v), dtype=np.int64).reshape(-1, 2)
    shape = grid_shape(getattr(graph.plant, "name", None), n, edges)
    xy = node_layout(n, edges, shape=shape) / 1000.0
    degrees = np.bincount(edges.ravel(), minlength=n) if edges.size else np.zeros(n, dtype=np.int64)
    connected = n <= 1 or nx.is_connected(topo)
    kind = ("grid" if shape is not None else
            "path" if connected and len(edges) == n - 1 and degrees.max(initial=0) <= 2 else
            "ring" if connected and len(edges) == n and np.all(degrees == 2) else "force")
    return {v: (float(xy[v, 0]), float(xy[v, 1])) for v in range(n)}, kind


def link_norm(increases) -> LogNorm:
    """The link map's colour scale: log over the LINK_DECADES decades below the largest cost increase (an
    increase of 1e-9 beside 0.1 would otherwise stretch the scale over eight decades, and 0.02 and 0.11
    look alike); smaller increases take the end colour. None (unstable) and 0 entries are ignored."""
    positive = [v for v in increases if v is not None and v > 0]
    if not positive:
        return LogNorm(vmin=1e-6, vmax=1e-3)
    hi = max(positive)
    lo = max(min(positive), hi * 10.0 ** -LINK_DECADES, 1e-300)
    return LogNorm(vmin=lo, vmax=max(hi, lo * 10))


def _increase(entry) -> float | None:
    return None if entry.cost_ratio is None else max(entry.cost_ratio - 1.0, 0.0)


def draw_ablation(result, title: str = "") -> Figure:
    """Network map of the link ablations plus bar charts of the class, node and link ablations. `title`
    is matplotlib text ($...$ is mathtext): pass a user's string through figures.render.plain_text. The map
    keeps the layout's aspect: a wide one (a chain) spans the figure's width above the bars."""
    import matplotlib

    graph = result.graph
    pos, kind = _positions(graph, result.maps)
    xy = np.array(list(pos.values())) if pos else np.zeros((1, 2))
    span = np.ptp(xy, axis=0)
    # a path's links bend above and below its line (arc3: height ~ rad / 2 of the chord)
    rad = 0.35 if kind == "path" else 0.18
    longest = max((abs(pos[e.source][0] - pos[e.target][0]) for e in result.links), default=0.0)
    half_height = max(span[1] / 2, rad / 2 * longest + 0.04, 0.06)
    xlim = (xy[:, 0].min() - 0.05, xy[:, 0].max() + 0.05)
    ylim = (xy[:, 1].mean() - half_height - 0.05, xy[:, 1].mean() + half_height + 0.05)
    aspect = (xlim[1] - xlim[0]) / (ylim[1] - ylim[0])
    wide = aspect > 1.6
    if wide:   # the map across the top, its height from its aspect; the bars below it
        map_h = float(np.clip(14.0 / aspect, 2.2, 5.0))
        fig = Figure(figsize=(15, map_h + 10.5), layout="constrained")
        grid = fig.add_gridspec(3, 2, height_ratios=[map_h + 1.2, 4.2, 4.2])
        ax_net = fig.add_subplot(grid[0, :])
        ax_cls, ax_nodes = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
        ax_links = fig.add_subplot(grid[2, :])
    else:
        fig = Figure(figsize=(15, 11), layout="constrained")
        grid = fig.add_gridspec(3, 2, width_ratios=[1.05, 1])
        ax_net = fig.add_subplot(grid[:, 0])
        ax_cls, ax_nodes, ax_links = (fig.add_subplot(grid[r, 1]) for r in range(3))
    incs = [_increase(e) for e in result.links]
    norm = link_norm(incs)
    lo = norm.vmin
    cmap = matplotlib.colormaps[INCREASE_CMAP]
    actuated = set(int(v) for v in np.asarray(graph.plant.actuator_node))
    labelled = graph.n_nodes <= 60
    size = 260 if graph.n_nodes <= 40 else 150
    for v, (x, y) in pos.items():
        ax_net.scatter([x], [y], s=size, zorder=3, color="#ffffff", edgecolor="#222222",
                       linewidth=2.2 if v in actuated else 1.0)
        if labelled:
            ax_net.annotate(str(v), (x, y), ha="center", va="center", fontsize=8 if v < 100 else 6.5, zorder=4)
    for e in result.links:
        (x0, y0), (x1, y1) = pos[e.source], pos[e.target]
        inc = _increase(e)
        colour = UNSTABLE_COLOR if inc is None else cmap(norm(max(inc, lo)))
        arrow = FancyArrowPatch((x0, y0), (x1, y1), connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                                mutation_scale=9, lw=1.6, color=colour, shrinkA=9, shrinkB=9,
                                linestyle="--" if inc is None else "-", zorder=2)
        ax_net.add_patch(arrow)
    ax_net.set_xlim(*xlim)
    ax_net.set_ylim(*ylim)
    ax_net.set_aspect("equal", adjustable="box")
    ax_net.set_axis_off()
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    below = any(v is not None and v < lo for v in incs)
    cbar = fig.colorbar(sm, ax=ax_net, shrink=0.6, pad=0.02, location="right" if wide else "bottom",
                        extend="min" if below else "neither", aspect=12 if wide else 20)
    cbar.set_label("cost increase of removing the link:\nH2 ablated / intact - 1 (log scale over "
                   f"{LINK_DECADES:g} decades\nbelow the largest" + (f"; below {lo:.2g}: the end colour)" if below
                                                                      else ")"), fontsize=9)
    # the map's legend beside the bars' legend, below everything: never over a node
    fig.legend(handles=[Line2D([], [], color=UNSTABLE_COLOR, ls="--", label="removal destabilizes the loop"),
                        Line2D([], [], marker="o", ls="", markerfacecolor="white", markeredgecolor="#222",
                               markeredgewidth=2.2, markersize=10, label="actuated node (0-based labels)"),
                        Line2D([], [], marker="o", ls="", markerfacecolor="white", markeredgecolor="#222",
                               markeredgewidth=1.0, markersize=10, label="node without an actuator")],
               loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    ax_net.set_title("communicative links j -> i (arrow from the node whose delta-hat is read)", fontsize=10)
    _bars(ax_cls, result.classes, [_class_label(e) for e in result.classes], "classes removed at once")
    node_entries = list(result.nodes)
    _bars(ax_nodes, node_entries, [str(e.node) for e in node_entries],
          "each node's predictive IFP (node, 0-based)")
    links = sorted(result.links, key=lambda e: -np.inf if e.cost_ratio is None else -e.cost_ratio)
    _bars(ax_links, links, [f"{e.source}>{e.target}" for e in links],
          "each communicative link j -> i, costliest first (0-based)")
    fig.suptitle(title or (f"Ablation of the implemented SLS loop: intact H2 {result.intact_h2:.4g}, "
                           f"spectral radius {result.intact_spectral_radius:.3f}; {len(result.links)} communicative "
                           f"links, {sum(not e.stable for e in result.links)} of them needed for stability"),
                 fontsize=11)
    return fig


def _class_label(e) -> str:
    if e.pathway == "forward":
        return f"forward\nu{e.actuator} @ {e.node}"
    return PATHWAY_LABELS.get(e.pathway, e.pathway).replace(" ", "\n", 1)


def _bars(ax, entries, labels, title) -> None:
    """Bars of H2 ablated / intact for the entries with a finite cost; the unstable ones (no finite cost)
    are marked on a separate strip above the bars, at their place on the same x axis and at the height of
    their spectral radius (the strip's y axis), each also written out when the labels have room. Tick labels
    are thinned to what the axis can show."""
    if not entries:
        ax.text(0.5, 0.5, "nothing to remove", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    ratios = [e.cost_ratio for e in entries]
    finite = [r for r in ratios if r is not None]
    top = max(finite) if finite else 2.0
    xs = np.arange(len(entries))
    for x, e, r in zip(xs, entries, ratios):
        if r is not None:
            ax.bar(x, r, color=PATHWAY_COLORS.get(e.pathway, "#555555"))
    ax.axhline(1.0, color="#888888", lw=0.8, ls=":")
    # a flat label needs about 0.6 of its font size per character of its longest line; a rotated one (one
    # line) about 9 pt: labels that do not fit flat are turned, and thinned to every k-th when still too many
    width_pt = _axes_width_pt(ax)
    per_entry = width_pt / len(entries)
    flat = max((len(line) for t in labels for line in str(t).split("\n")), default=0) * 8 * 0.6 + 6 <= per_entry
    step = 1 if flat else max(1, int(np.ceil(9.0 / per_entry)))
    shown = [(t if flat else str(t).replace("\n", " ")) if i % step == 0 else "" for i, t in enumerate(labels)]
    ax.set_xticks(xs, shown, fontsize=8 if flat else 6.5, rotation=0 if flat else 90)
    ax.set_xlim(-0.6, len(entries) - 0.4)
    ax.set_ylabel("H2 ablated / intact")
    ax.set_ylim(0, top * 1.15)
    unstable = [(x, e) for x, e, r in zip(xs, entries, ratios) if r is None]
    if not unstable:
        ax.set_title(title + (f" (every {_nth(step)} labelled)" if step > 1 else ""), fontsize=10)
        return
    strip = ax.inset_axes([0.0, 1.03, 1.0, 0.24], sharex=ax)
    rho = np.array([e.spectral_radius for _, e in unstable], dtype=float)
    ux = np.array([x for x, _ in unstable], dtype=float)
    strip.scatter(ux, rho, marker="X", s=40, color=UNSTABLE_COLOR, zorder=3)
    lo, hi = float(np.nanmin(rho)), float(np.nanmax(rho))
    pad = max(hi - lo, 0.02) * 0.25
    strip.set_ylim(lo - pad, hi + pad + (hi - lo + 0.02) * 1.2)
    strip.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=2))
    strip.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%.2f"))
    strip.tick_params(axis="y", labelsize=7)
    # a label "rho 1.285" is about 36 pt wide at 6.5 pt: written only where neighbours leave that much room
    pt_per_entry = width_pt / max(len(entries), 1)
    if len(unstable) <= 16 and (len(ux) < 2 or np.min(np.diff(ux)) * pt_per_entry >= 40):
        for x, e in unstable:
            strip.annotate(f"rho {e.spectral_radius:.3f}", (x, e.spectral_radius), textcoords="offset points",
                           xytext=(0, 5), ha="center", va="bottom", fontsize=6.5)
    strip.set_ylabel("unstable:\nradius", rotation=0, ha="right", va="center", fontsize=8)
    strip.tick_params(axis="x", labelbottom=False, length=0)
    strip.set_title(title + f"  ({len(unstable)} unstable: no finite cost, marked above the bars)"
                    + (f"; every {_nth(step)} labelled" if step > 1 else ""), fontsize=10)


def _nth(k: int) -> str:
    return f"{k}{'th' if 10 <= k % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th')}"


def _axes_width_pt(ax) -> float:
    """The axes' width in points as laid out now (before constrained layout moves it; a fair estimate)."""
    fig = ax.get_figure()
    return float(ax.get_position().width * fig.get_figwidth() * 72.0 * 0.9)


def draw_sweep(rows: list[dict], x: str, y: str, by: str | None = None) -> Figure:
    """Column `y` against column `x` of sweep rows (one line per value of `by`); infeasible points
    are marked on the x axis."""
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax = fig.subplots()
    groups: dict = {}
    for row in rows:
        groups.setdefault(row.get(by) if by else None, []).append(row)
    for key, members in groups.items():
        pts = [(r[x], r[y]) for r in members if r.get("feasible") and r.get(y) is not None]
        bad = [r[x] for r in members if not r.get("feasible")]
        if pts:
            px, py = zip(*pts)
            ax.plot(px, py, marker="o", label=plain_text(f"{by} = {key}" if by else y))
        if bad:
            ax.scatter(bad, [0] * len(bad), marker="x", color="#c0392b", label="infeasible" if key == list(groups)[0]
                       else None, zorder=3)
    ax.set_xlabel(plain_text(x))
    ax.set_ylabel(plain_text(y))
    ax.grid(True, color="#e5e5e5")
    ax.legend(fontsize=9)
    ax.set_title(plain_text(f"sweep: {y} against {x}"), fontsize=11)
    return fig
