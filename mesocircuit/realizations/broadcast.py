"""SLS, broadcast histories (conventions section 8): each node j keeps one history of its own delta-hat_j,
lags 1 .. L_j with L_j = the largest (l - lambda) over every read of it (its own reads count with
lambda = 0); a link j -> i carries one signal per distinct lag l that node i reads,
delta-hat_j(t - (l - lambda)) taken from j's history, arriving lambda steps later. No delta-hat is
stored twice. The maps, the gains and the loop are the patch's."""

from __future__ import annotations

import numpy as np

from mesocircuit.realizations.size import check_graph_size
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.core.methods import Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations.base import Gains, register
from mesocircuit.realizations.patch import SLSPatch, sls_frame
from mesocircuit.realizations.wires import remote_channels


class SLSBroadcast(SLSPatch):
    name = Realization.BROADCAST

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        plant = maps.plant
        n = plant.n_states
        frame = sls_frame(b, maps, gains, plant_block)
        own = frame.reader == plant.state_node[gains.col]
        ch_reader, ch_source, ch_lag, ch_latency, channel_of = remote_channels(maps, gains, frame, own)
        # the history each source keeps: the largest lag read at home, or (l - lambda) sent away
        depth = np.zeros(n, dtype=np.int64)
        np.maximum.at(depth, gains.col[own], frame.lag[own])
        np.maximum.at(depth, ch_source, ch_lag - ch_latency)
        total = int(depth.sum())
        check_graph_size(maps.problem, blocks=b.n_blocks + total + ch_lag.size + gains.size,
                         edges=b.n_edges + total + ch_lag.size + 2 * gains.size, gains=int(gains.size),
                         candidates=int(gains.size) + (b.provenance.gains_dropped or 0), tol=b.provenance.tol or 0.0)
        # which history cells feed a forward path: those up to the largest lag an M gain needs from it
        is_m = gains.matrix == 1
        fwd_depth = np.full(n, -1, dtype=np.int64)
        np.maximum.at(fwd_depth, gains.col[own & is_m], frame.lag[own & is_m])
        remote_m = np.zeros(ch_lag.size, dtype=bool)
        remote_m[channel_of[is_m[~own]]] = True
        np.maximum.at(fwd_depth, ch_source[remote_m], (ch_lag - ch_latency)[remote_m])
        # cells: source j's cell l (l = 1..depth_j) holds delta-hat_j(t - l), at j's node
        start = np.r_[0, np.cumsum(depth)[:-1]]
        cell_src = np.repeat(np.arange(n), depth)
        cell_lag = np.arange(total) - start[cell_src] + 1
        cells = b.add_blocks(np.full(total, BlockKind.DELAY), plant.state_node[cell_src], role=Role.LINE,
                             source=cell_src, lag=cell_lag)

        def tap(source, lag):
            """The block holding delta-hat_source(t - lag) at the source's node."""
            return np.where(lag == 0, frame.delta[source], cells[np.minimum(start[source] + lag - 1,
                                                                             max(total - 1, 0))] if total else -1)

        prev = tap(cell_src, cell_lag - 1)
        chain_intent = np.where(fwd_depth[cell_src] >= cell_lag, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)
        b.connect_many(prev, cells, intent=chain_intent.astype(np.int8))
        # links: one per (reader, source, lag read), fed from the history at lag - lambda
        ifp = frame.has_xhat[ch_source]
        link_intent = np.where(ifp, EdgeClass.COMMUNICATIVE_IFP,
                               np.where(remote_m, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)).astype(np.int8)
        links = b.add_blocks(np.full(ch_lag.size, BlockKind.LINK), ch_reader, role=Role.LINK,
                             value=ch_latency.astype(float), source=ch_source)
        b.connect_many(tap(ch_source, ch_lag - ch_latency), links, intent=link_intent)
        remote_of = np.full(gains.size, -1, dtype=np.int64)
        remote_of[~own] = channel_of
        for mask, role, dest, tap_intent in ((~is_m, Role.R_GAIN, frame.xhat_of, EdgeClass.PREDICTIVE_IFP),
                                             (is_m, Role.M_GAIN, frame.u_of, EdgeClass.FORWARD)):
            local, ch = own[mask], remote_of[mask]
            src, lag = gains.col[mask], frame.lag[mask]
            taps = np.where(local, tap(src, lag), links[np.maximum(ch, 0)] if links.size else -1)
            edge_intent = np.where(~local & ifp[np.maximum(ch, 0)] if ifp.size else False,
                                   EdgeClass.COMMUNICATIVE_IFP, tap_intent).astype(np.int8)
            _build.add_gains_at(b, maps, gains.subset(mask), taps, edge_intent, role, dest, tap_intent, lag)


register(SLSBroadcast())
