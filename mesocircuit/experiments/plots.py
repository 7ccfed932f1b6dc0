"""Figures of the experiments: the ablation map (the network with every communicative link coloured
by the cost its removal adds, beside bar charts per class, node and link) and sweep plots of any two
columns; the tolerance-price curve is one of the paper's figures (figures/draw.py) and is re-exported
here. Each function returns a matplotlib Figure; `write_figure` renders PNG and SVG atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mesocircuit.figures.draw import PATHWAY_COLORS, PATHWAY_LABELS, _render, draw_tolerance_price, plain_text  # noqa: F401
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

__all__ = ["draw_ablation", "draw_sweep", "draw_tolerance_price", "write_figure", "UNSTABLE_COLOR"]

UNSTABLE_COLOR = "#111111"
INCREASE_CMAP = "viridis_r"
# the link map's colour scale spans this many decades below the costliest link
LINK_DECADES = 2.0


def write_figure(fig: Figure, out_dir, name: str, dpi: int = 150) -> list[Path]:
    """Render `fig` to out_dir/name.png and .svg (both rendered before either is written)."""
    from mesocircuit.atomic_io import atomic_write_all

    out_dir = Path(out_dir)
    payloads = {out_dir / f"{name}.{fmt}": _render(fig, fmt, dpi) for fmt in ("png", "svg")}
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_all(payloads)
    return list(payloads)


def _positions(graph, maps) -> dict:
    import networkx as nx

    topo = maps.plant.topology if maps is not None else nx.cycle_graph(graph.n_nodes)
    if topo.number_of_edges() == topo.number_of_nodes() and all(d == 2 for _, d in topo.degree()):
        order = list(nx.cycle_basis(topo)[0]) if topo.number_of_nodes() > 2 else list(topo.nodes)
        angle = 2 * np.pi * np.arange(len(order)) / len(order)
        return {v: (np.sin(a), np.cos(a)) for v, a in zip(order, angle)}
    return nx.spring_layout(topo, seed=1)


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
    is matplotlib text ($...$ is mathtext): pass a user's string through figures.draw.plain_text."""
    fig = Figure(figsize=(15, 11), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1.05, 1])
    ax_net = fig.add_subplot(grid[:, 0])
    ax_cls, ax_nodes, ax_links = (fig.add_subplot(grid[r, 1]) for r in range(3))
    graph = result.graph
    pos = _positions(graph, result.maps)
    incs = [_increase(e) for e in result.links]
    norm = link_norm(incs)
    lo = norm.vmin
    import matplotlib

    cmap = matplotlib.colormaps[INCREASE_CMAP]
    actuated = set(int(v) for v in np.asarray(graph.plant.actuator_node))
    for v, (x, y) in pos.items():
        ax_net.scatter([x], [y], s=260, zorder=3, color="#ffffff", edgecolor="#222222",
                       linewidth=2.2 if v in actuated else 1.0)
        if graph.n_nodes <= 40:
            ax_net.annotate(str(v), (x, y), ha="center", va="center", fontsize=8, zorder=4)
    for e in result.links:
        (x0, y0), (x1, y1) = pos[e.source], pos[e.target]
        inc = _increase(e)
        colour = UNSTABLE_COLOR if inc is None else cmap(norm(max(inc, lo)))
        arrow = FancyArrowPatch((x0, y0), (x1, y1), connectionstyle="arc3,rad=0.18", arrowstyle="-|>",
                                mutation_scale=9, lw=1.6, color=colour, shrinkA=9, shrinkB=9,
                                linestyle="--" if inc is None else "-", zorder=2)
        ax_net.add_patch(arrow)
    ax_net.set_aspect("equal")
    ax_net.set_axis_off()
    ax_net.autoscale_view()
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    below = any(v is not None and v < lo for v in incs)
    cbar = fig.colorbar(sm, ax=ax_net, shrink=0.6, pad=0.02, location="bottom", extend="min" if below else "neither")
    cbar.set_label("cost increase of removing the link: H2 ablated / intact - 1\n(log scale over "
                   f"{LINK_DECADES:g} decades below the largest" + (f"; below {lo:.2g}: the end colour)" if below else ")"))
    ax_net.legend(handles=[Line2D([], [], color=UNSTABLE_COLOR, ls="--", label="removal destabilizes the loop"),
                           Line2D([], [], marker="o", ls="", markerfacecolor="white", markeredgecolor="#222",
                                  markeredgewidth=2.2, markersize=10, label="actuated node (0-based labels)")],
                  loc="upper left", fontsize=9, frameon=False)
    ax_net.set_title("communicative links j -> i (arrow from the node whose delta-hat is read)", fontsize=10)
    _bars(ax_cls, result.classes, [_class_label(e) for e in result.classes], "classes removed at once")
    node_entries = list(result.nodes)
    _bars(ax_nodes, node_entries, [str(e.node) for e in node_entries],
          "each node's predictive IFP (node, 0-based)")
    links = sorted(result.links, key=lambda e: -np.inf if e.cost_ratio is None else -e.cost_ratio)
    _bars(ax_links, links, [f"{e.source}>{e.target}" if len(links) <= 48 else "" for e in links],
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
    are marked on a separate strip above the bars, at their place on the same x axis, with their radius."""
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
    ax.set_xticks(xs, labels, fontsize=8 if len(entries) <= 16 else 6,
                  rotation=0 if len(entries) <= 16 else 90)
    ax.set_xlim(-0.6, len(entries) - 0.4)
    ax.set_ylabel("H2 ablated / intact")
    ax.set_ylim(0, top * 1.15)
    unstable = [(x, e) for x, e, r in zip(xs, entries, ratios) if r is None]
    if not unstable:
        ax.set_title(title, fontsize=10)
        return
    strip = ax.inset_axes([0.0, 1.02, 1.0, 0.2], sharex=ax)
    strip.scatter([x for x, _ in unstable], np.zeros(len(unstable)), marker="X", s=40, color=UNSTABLE_COLOR, zorder=3)
    if len(unstable) <= 16:
        for x, e in unstable:
            strip.annotate(f"rho {e.spectral_radius:.3f}", (x, 0.0), textcoords="offset points", xytext=(0, 6),
                           ha="center", va="bottom", fontsize=6.5)
    strip.set_ylim(-0.6, 1.2)
    strip.set_yticks([])
    strip.set_ylabel("unstable", rotation=0, ha="right", va="center", fontsize=8)
    strip.tick_params(axis="x", labelbottom=False, length=0)
    strip.set_title(title + f"  ({len(unstable)} unstable: no finite cost, marked above the bars)", fontsize=10)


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
