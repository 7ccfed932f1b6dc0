"""The output-feedback controller's gains as the C generator reads them (ccode/outfb.py): read back through the
realization from the compiled graph into flat arrays sorted by phase (beta summers, then actuator summers) and
owning node, and fitted to single precision for --float32."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError

__all__ = ["outfb_tables", "fit_outfb_float32", "DST_BETA", "DST_U", "SRC_BETA", "SRC_Y"]

DST_BETA, DST_U = 0, 1   # a gain's phase: into a beta summer (R, N) or an actuator summer (M, L)
SRC_BETA, SRC_Y = 0, 1   # what it reads: beta (R, M) or y (N, L)


def outfb_tables(graph) -> dict:
    """The gains as flat arrays sorted by (phase, owning node): dst kind/index, src kind/index, lag, value, and
    per gain its matrix letter, k and node (to name it)."""
    from mesocircuit.realizations.base import realization_of_graph
    from mesocircuit.realizations.output_feedback import measurement_of_graph
    from mesocircuit.realizations.output_feedback_loop import M_, N_, R_

    real = realization_of_graph(graph, "output-feedback codegen")
    if not hasattr(real, "statespace_of_graph"):
        raise InputError("this graph is not an output-feedback controller; use `mesocircuit codegen` for state "
                         "feedback")
    g = real.read_gains(graph)
    C, _ = measurement_of_graph(graph)
    plant = graph.plant
    into_beta = (g.matrix == R_) | (g.matrix == N_)
    on_beta = (g.matrix == R_) | (g.matrix == M_)
    dst_kind = np.where(into_beta, DST_BETA, DST_U)
    src_kind = np.where(on_beta, SRC_BETA, SRC_Y)
    # lags in real time (beta(t + 1 - k), y(t - k)): a sensing delay only zeroes early M and L
    lag = np.where(on_beta, g.k - 1, g.k).astype(np.int64)
    owner = np.where(into_beta, plant.state_node[np.minimum(g.row, plant.n_states - 1)],
                     plant.actuator_node[np.minimum(g.row, plant.n_inputs - 1)]).astype(np.int64)
    order = np.lexsort((g.col, g.row, owner, dst_kind))
    n_nodes = int(graph.n_nodes)
    # per phase and node, the range of its gains: offsets[phase * (N + 1) + node]
    offsets = np.zeros(2 * (n_nodes + 1), dtype=np.int64)
    for phase in (DST_BETA, DST_U):
        counts = np.bincount(owner[dst_kind == phase], minlength=n_nodes)
        start = int(np.count_nonzero(dst_kind < phase))
        offsets[phase * (n_nodes + 1):(phase + 1) * (n_nodes + 1)] = start + np.r_[0, np.cumsum(counts)]
    letter = np.array(["R", "M", "N", "L"])[g.matrix.astype(np.int64)]
    return dict(dst_kind=dst_kind[order], dst=g.row[order].astype(np.int64), src_kind=src_kind[order],
                src=g.col[order].astype(np.int64), lag=lag[order], value=g.value[order].astype(float),
                owner=owner[order], letter=letter[order], k=g.k[order].astype(np.int64),
                offsets=offsets, C=sp.csr_array(C), n_nodes=n_nodes)


def fit_outfb_float32(t: dict):
    """`t` (outfb_tables) with every gain below the smallest normal float set to 0 (and a precision.Flushed saying so,
    None if none was), or InputError naming the first gain beyond the largest float (or not finite)."""
    from mesocircuit.ccode.precision import FLOAT32_MAX, FLOAT32_TINY, Flushed

    mag = np.abs(t["value"])
    bad = np.flatnonzero(~(mag <= FLOAT32_MAX))
    if bad.size:
        q = int(bad[np.argmax(np.nan_to_num(mag[bad], nan=np.inf))])
        raise InputError(f"--float32: gain {t['letter'][q]}({int(t['k'][q])})[{int(t['dst'][q])}, {int(t['src'][q])}] "
                         f"= {float(t['value'][q]):.3g} at node {int(t['owner'][q])} is outside the range of float "
                         f"(|value| <= {FLOAT32_MAX:.3g}); generate double code (leave out --float32) or rescale the "
                         f"plant's states so that the gains are smaller")
    tiny = (mag > 0) & (mag < FLOAT32_TINY)
    if not tiny.any():
        return t, None
    flushed = Flushed(count=int(tiny.sum()), largest=float(mag[tiny].max()),
                      nodes=tuple(int(v) for v in np.unique(t["owner"][tiny])))
    return {**t, "value": np.where(tiny, 0.0, t["value"])}, flushed
