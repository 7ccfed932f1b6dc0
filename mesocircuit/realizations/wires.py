"""SLS, delayed wires (conventions section 8; the paper's "memory may be implicitly contained in delayed
wires"): node i keeps a delay line for its own delta-hat_i only; every remote read (reader node i,
source state j, lag l) gets its own wire from j's delta-hat summer, a link of latency l (l link
elements; a wire of delay 0 carries delta-hat_j(t)), read directly by the gains at that lag. The maps,
the gains and the loop are the patch's; only where memory sits and what is sent differ."""

from __future__ import annotations

import numpy as np

from mesocircuit.realizations.size import check_graph_size
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.core.methods import Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations.base import Gains, register
from mesocircuit.realizations.patch import SLSFrame, SLSPatch, patch_reads, sls_frame


def remote_channels(maps, gains: Gains, frame: SLSFrame, own: np.ndarray):
    """The distinct remote reads (reader node, source state, lag) and each remote gain's channel, with
    the latency its link needs (refused when a gain reads earlier than the link delivers)."""
    plant = maps.plant
    n = plant.n_states
    reader, source, lag = frame.reader[~own], gains.col[~own], frame.lag[~own]
    T = int(frame.lag.max(initial=0)) + 1
    key = (reader.astype(np.int64) * n + source) * (T + 1) + lag
    keys, channel_of = np.unique(key, return_inverse=True)
    ch_lag = keys % (T + 1)
    ch_pair = keys // (T + 1)
    ch_reader, ch_source = ch_pair // n, ch_pair % n
    src_node = plant.state_node[ch_source]
    hops, latency = _build.read_latency(maps, ch_reader, src_node)
    _build.refuse_early_reads(ch_reader, ch_source, src_node, ch_lag, hops, latency)
    return ch_reader, ch_source, ch_lag, latency, channel_of


class SLSWires(SLSPatch):
    name = Realization.WIRES

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        plant = maps.plant
        frame = sls_frame(b, maps, gains, plant_block)
        own = frame.reader == plant.state_node[gains.col]
        # own reads: the patch's delay line at the node (no link)
        patch_reads(b, maps, gains.subset(own), _subset(frame, own))
        remote = gains.subset(~own)
        ch_reader, ch_source, ch_lag, _, channel_of = remote_channels(maps, gains, frame, own)
        check_graph_size(maps.problem, blocks=b.n_blocks + ch_lag.size + remote.size,
                         edges=b.n_edges + ch_lag.size + 2 * remote.size, gains=int(gains.size),
                         candidates=int(gains.size) + (b.provenance.gains_dropped or 0), tol=b.provenance.tol or 0.0)
        # a wire carrying internal feedback (delta-hat_j with an x-hat behind it) is a communicative IFP;
        # otherwise it carries sensed x_j: forward when an M gain reads it, else on the reader's prediction
        ifp = frame.has_xhat[ch_source]
        read_by_m = np.zeros(ch_lag.size, dtype=bool)
        read_by_m[channel_of[remote.matrix == 1]] = True
        intent = np.where(ifp, EdgeClass.COMMUNICATIVE_IFP,
                          np.where(read_by_m, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)).astype(np.int8)
        wires = b.add_blocks(np.full(ch_lag.size, BlockKind.LINK), ch_reader, role=Role.LINK,
                             value=ch_lag.astype(float), source=ch_source)
        b.connect_many(frame.delta[ch_source], wires, intent=intent)
        is_r = remote.matrix == 0
        lag = frame.lag[~own]
        for mask, role, dest, tap_intent in ((is_r, Role.R_GAIN, frame.xhat_of, EdgeClass.PREDICTIVE_IFP),
                                             (~is_r, Role.M_GAIN, frame.u_of, EdgeClass.FORWARD)):
            ch = channel_of[mask]
            _build.add_gains_at(b, maps, remote.subset(mask), wires[ch],
                                np.where(ifp[ch], EdgeClass.COMMUNICATIVE_IFP, tap_intent).astype(np.int8), role,
                                dest, tap_intent, lag[mask])


def _subset(frame: SLSFrame, mask) -> SLSFrame:
    return SLSFrame(delta=frame.delta, xhat_of=frame.xhat_of, u_of=frame.u_of, has_xhat=frame.has_xhat,
                    reader=frame.reader[mask], lag=frame.lag[mask], is_r=frame.is_r[mask])


register(SLSWires())
