"""The figure of one time response (`mesocircuit simulate --figure`, TimeResponse.figure): selected states
and inputs over time (left) and nodes x time heat maps of |x| and |u| (right; per node the largest
magnitude over its states or actuators), the view SLSpy and the MATLAB SLS toolbox give. Indices are
0-based, as the axis labels say."""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from mesocircuit.core.errors import InputError
from mesocircuit.figures.render import plain_text

__all__ = ["draw_time_response", "LINES_SHOWN", "HEAT_FLOOR"]

LINES_SHOWN = 8      # at most this many state / input curves in the line panels
HEAT_FLOOR = 1e-6    # heat-map colours span [peak * HEAT_FLOOR, peak] on a log scale


def _selected(values, given, count: int, what: str, first) -> list[int]:
    """The curves to draw: `given` (checked), else the columns in `first` and then the most excited others."""
    width = values.shape[1]
    if given is not None:
        picked = [int(v) for v in np.atleast_1d(given)]
        bad = [v for v in picked if not 0 <= v < width]
        if bad:
            raise InputError(f"{what} {bad[0]} is out of range: there are {width} ({what}s 0..{width - 1}, 0-based)")
        return picked
    peak = np.abs(values).max(axis=0) if values.size else np.zeros(width)
    order = [int(i) for i in first] + [int(i) for i in np.argsort(-peak, kind="stable") if i not in set(first)]
    return [i for i in order if peak[i] > 0][:count] or order[:min(count, width)]


def _per_node(values, node_of, n_nodes: int) -> np.ndarray:
    """(n_nodes, steps): per node the largest |value| over its columns (0 where it has none)."""
    out = np.zeros((n_nodes, values.shape[0]))
    if values.size:
        np.maximum.at(out, np.asarray(node_of, dtype=np.int64), np.abs(values).T)
    return out


def draw_time_response(run, states=None, inputs=None) -> Figure:
    """A Figure of `run` (an experiments.time_response.TimeResponse)."""
    n_nodes = int(max(np.max(run.state_node, initial=0), np.max(run.actuator_node, initial=0))) + 1
    disturbed_states = np.flatnonzero(np.isin(run.state_node, run.nodes)) if run.channel == "w" else []
    xs = _selected(run.x, states, LINES_SHOWN, "state", list(disturbed_states)[:LINES_SHOWN])
    us = _selected(run.u, inputs, LINES_SHOWN, "input", [p for p in range(run.u.shape[1])
                                                         if run.actuator_node[p] in run.nodes][:LINES_SHOWN])
    fig = Figure(figsize=(12.5, 6.8), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, gridspec_kw={"width_ratios": [1.0, 1.15]})
    steps = run.steps
    cmap = matplotlib.colormaps["magma_r"].with_extremes(bad="white", under="white")
    for row, (label, values, picked, node_of, what) in enumerate((
            ("x", run.x, xs, run.state_node, "state"), ("u", run.u, us, run.actuator_node, "input"))):
        ax = axes[row, 0]
        for i in picked:
            ax.plot(run.t, values[:, i], lw=1.2, drawstyle="steps-post",
                    label=f"{label}{i} (node {int(node_of[i])})")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{label}(t)")
        ax.set_title(f"{'states' if label == 'x' else 'inputs'} over time (0-based; at most {LINES_SHOWN} shown)",
                     fontsize=10)
        if picked:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), borderaxespad=0.2, frameon=False)
        heat = _per_node(values, node_of, n_nodes)
        peak = float(heat.max(initial=0.0))
        hx = axes[row, 1]
        shown = np.ma.masked_less_equal(heat, 0.0)
        image = hx.imshow(shown, aspect="auto", origin="lower", cmap=cmap, interpolation="nearest",
                          norm=LogNorm(vmin=max(peak, 1e-300) * HEAT_FLOOR, vmax=max(peak, 1e-300)),
                          extent=(-0.5, steps - 0.5, -0.5, n_nodes - 0.5))
        hx.set_ylabel("node (0-based)")
        hx.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=min(n_nodes, 12)))
        hx.set_title(f"|{label}(t)| per node (largest over its {what}s)", fontsize=10)
        cbar = fig.colorbar(image, ax=hx, extend="min", pad=0.01, aspect=20)
        cbar.set_label(f"|{label}|", fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel("time step t")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    where = "sensors" if run.channel == "v" else "states"
    seed = f", seed {run.seed}" if run.seed is not None else ""
    fig.suptitle(plain_text(f"{run.name}: {run.disturbance} in {run.channel} at node(s) "
                            f"{', '.join(str(v) for v in run.nodes[:10])}{'...' if len(run.nodes) > 10 else ''} "
                            f"(every {where[:-1]} there){seed}"), fontsize=11)
    return fig
