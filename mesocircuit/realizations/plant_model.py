"""SLS, plant model (conventions section 8; Tseng & Anderson's open-loop-stable realization, an
efference copy in the paper's terms): delta-hat(t) = x(t) - x-hat(t) with the model's prediction
x-hat(t) = A x(t-1) + B u(t-1), formed at each state's node from its own and its plant neighbours'
states (A gains on x_j(t-1): sensor-sharing links) and from the actions that reach it (B gains on
u_p(t-1): an efference copy, a communicative IFP when p lives at another node); u(t) = sum_k M(k)
delta-hat(t+1-k) as in the patch; no R gains. With exact feasibility delta-hat(t) = w(t-1), so it
realizes R, M exactly up to T; its loop keeps A's own modes (internally stable only if rho(A) < 1) and
a truncated design's tail A R(T) + B M(T) is not fed back. The model's gains are the plant's A and B
entries (the compile tolerance prunes M only). Causal only when every model read arrives in time:
lambda(1) <= 1 + s (a + ceil(1/c) <= 2 for s = 0); refused otherwise.

With a sensing delay s the controller runs s steps behind (as the patch's does): delta-hat at the
node is x(t-s) - A x(t-s-1) - B u(t-s-1), so the model reads x one step behind the sensing element
and u at lag s + 1."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.realizations.size import check_graph_size
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations._response import as_rows, run_response
from mesocircuit.linalg.spectral import spectral_radius_of
from mesocircuit.realizations.base import Gains, RealizationBase, gains_from_blocks, register
from mesocircuit.realizations.health import health_report, open_loop_health
from mesocircuit.realizations.patch import sls_candidate_gains

__all__ = ["SLSPlantModel", "model_gains"]

_MODEL_ROLES = {Role.A_GAIN: 0, Role.B_GAIN: 1}


def model_gains(graph) -> Gains:
    """The model's gains read back from a plant-model graph: matrix 0 = A (row state i, col state j),
    matrix 1 = B (row state i, col actuator p, kept in `k`: a B gain's `source` names no state)."""
    g = gains_from_blocks(graph, _MODEL_ROLES)
    return g


class SLSPlantModel(RealizationBase):
    name = Realization.PLANT_MODEL
    method = Method.SLS
    gain_roles = {Role.M_GAIN: 1}

    def candidate_gains(self, maps) -> Gains:
        return sls_candidate_gains(maps, with_r=False)

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        plant = maps.plant
        n, m = plant.n_states, plant.n_inputs
        s = int(maps.problem.sense_delay)
        A, B = sp.coo_array(sp.csr_array(plant.A)), sp.coo_array(sp.csr_array(plant.B))
        pid, sensors = _build.add_plant_and_sensors(b, maps, BlockKind.SENSOR, plant_block)
        delta = b.add_blocks(np.full(n, BlockKind.SUMMER), plant.state_node, role=Role.DELTA,
                             index=np.arange(n), source=np.arange(n))
        read_by_m = np.zeros(n, dtype=bool)
        read_by_m[gains.col] = True
        read_by_model = np.zeros(n, dtype=bool)
        read_by_model[A.col] = True
        sensed_intent = np.where(read_by_model & ~read_by_m, EdgeClass.PREDICTIVE_IFP,
                                 EdgeClass.FORWARD).astype(np.int8)
        sensed = _build.sensed(b, maps, sensors, sensed_intent)
        b.connect_many(sensed, delta, sign=1, intent=sensed_intent)
        u_of = _build.add_actuators(b, maps, gains, pid, plant_block)
        # model terms: A[i, j] x_j(t-1) and B[i, p] u_p(t-1) for actuators that act (have a summer)
        acts = u_of[B.col] >= 0
        b_row, b_col, b_val = B.row[acts], B.col[acts], B.data[acts]
        rows = unique(np.concatenate([A.row, b_row]).astype(np.int64))
        model = b.add_blocks(np.full(rows.size, BlockKind.SUMMER), plant.state_node[rows], role=Role.XHAT,
                             index=rows)
        b.connect_many(model, delta[rows], sign=-1, intent=EdgeClass.PREDICTIVE_IFP)
        model_of = np.full(n, -1, dtype=np.int64)
        model_of[rows] = model
        has_model = model_of >= 0
        _check_causal(maps, A, b_row, b_col, s)

        # M gains on delta-hat lines, as in the patch (every read is on a forward path)
        reader = _build.gain_nodes(maps, gains)
        lag = gains.k.astype(np.int64) - 1 - s
        probe = unique(reader.astype(np.int64) * n + gains.col)
        fwd_lag = np.full(probe.size, -1, dtype=np.int64)
        np.maximum.at(fwd_lag, np.searchsorted(probe, reader.astype(np.int64) * n + gains.col), lag)
        lines, pair_of_read = _build.add_lines(b, maps, reader, gains.col, lag, delta, ifp_source=has_model,
                                               forward_lag=fwd_lag)
        _build.add_gain_blocks(b, maps, gains, lines, pair_of_read, lag, delta, Role.M_GAIN, u_of,
                               tap_intent=EdgeClass.FORWARD, out_intent=EdgeClass.FORWARD)

        # A gains on x_j(t-1), one step behind the sensed signal: sensed data, on the prediction only
        a_gains = Gains(np.zeros(A.nnz, np.int8), np.ones(A.nnz, np.int64), A.row.astype(np.int64),
                        A.col.astype(np.int64), A.data.astype(float))
        a_reader = plant.state_node[a_gains.row]
        x_lines, x_pair = _build.add_lines(b, maps, a_reader, a_gains.col, np.ones(A.nnz, np.int64), sensed,
                                           ifp_source=np.zeros(n, dtype=bool),
                                           forward_lag=np.full(unique(a_reader.astype(np.int64) * n
                                                                      + a_gains.col).size, -1))
        ids = b.add_blocks(np.full(A.nnz, BlockKind.GAIN), a_reader, role=Role.A_GAIN, value=a_gains.value,
                           index=a_gains.row, source=a_gains.col, k=1, lag=1 + s)
        b.connect_many(x_lines.tap(x_pair, np.ones(A.nnz, np.int64), sensed), ids, intent=EdgeClass.PREDICTIVE_IFP)
        b.connect_many(ids, model_of[a_gains.row], intent=EdgeClass.PREDICTIVE_IFP)

        # B gains on u_p(t-1-s): an efference copy of the action, over a link when p lives elsewhere
        taps = _action_taps(b, maps, plant.state_node[b_row], b_col, u_of, s + 1)
        ids = b.add_blocks(np.full(b_row.size, BlockKind.GAIN), plant.state_node[b_row], role=Role.B_GAIN,
                           value=b_val, index=b_row, source=-1, k=b_col, lag=s + 1)
        b.connect_many(taps, ids, intent=EdgeClass.PREDICTIVE_IFP)
        b.connect_many(ids, model_of[b_row], intent=EdgeClass.PREDICTIVE_IFP)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096):
        n, m = B.shape
        return self.response_of(A, B, None, gains.elements(1, horizon + 1, m, n, True), None, steps, True, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        """delta-hat(t) = x(t) - A x(t-1) - B u(t-1), u(t) = sum_k M(k) delta-hat(t+1-k), in true time."""
        Mt = [as_rows(x, transposed) for x in M]
        T = len(Mt) - 1
        n, m = B.shape
        At, Bt = sp.csr_array(sp.csr_array(A).T), sp.csr_array(sp.csr_array(B).T)
        M_cat = sp.csr_array(sp.vstack(Mt[1:], format="csr"))

        def controller(j0, j1):
            c = j1 - j0
            history, xs, us = [], [sp.csr_array((c, n))], [sp.csr_array((c, m))]

            def step(t, x, pruned):
                history.append(pruned(x - xs[-1] @ At - us[-1] @ Bt))
                past = [history[t + 1 - k] if t + 1 - k >= 0 else sp.csr_array((c, n)) for k in range(1, T + 1)]
                u = sp.hstack(past, format="csr") @ M_cat
                xs.append(x)
                us.append(pruned(u))
                return u
            return step

        return run_response(A, B, Mt + [sp.csr_array(A), sp.csr_array(B)], controller, steps, chunk)

    def statespace_size(self, n: int, m: int, T: int) -> int:
        return n + m + n * max(T - 1, 0)

    def statespace(self, gains: Gains, n: int, m: int, T: int, plant):
        """State xi = (x(t-1), u(t-1), delta-hat(t-1) .. delta-hat(t-T+1)); the model is the plant's."""
        A = plant.A.toarray() if sp.issparse(plant.A) else np.asarray(plant.A)
        B = plant.B.toarray() if sp.issparse(plant.B) else np.asarray(plant.B)
        M = [x.toarray() for x in gains.elements(1, T + 1, m, n)]
        h = n * max(T - 1, 0)
        N = n + m + h
        # delta-hat(t) = x(t) + E xi, E = [-A, -B, 0]; u(t) = M(1) delta-hat(t) + [0, 0, M(2) .. M(T)] xi
        E = np.zeros((n, N))
        E[:, :n], E[:, n:n + m] = -A, -B
        F = np.zeros((m, N))
        if T >= 2:
            F[:, n + m:] = np.hstack(M[2:])
        C = M[1] @ E + F
        D = M[1].copy()
        Ac, Bc = np.zeros((N, N)), np.zeros((N, n))
        Bc[:n] = np.eye(n)                   # x(t-1) <- x(t)
        Ac[n:n + m], Bc[n:n + m] = C, D      # u(t-1) <- u(t)
        if h:
            Ac[n + m:n + m + n], Bc[n + m:n + m + n] = E, np.eye(n)   # delta-hat(t-1) <- delta-hat(t)
            if T > 2:
                Ac[n + m + n:, n + m:N - n] = np.eye(h - n)
        return Ac, Bc, C, D

    def health(self, graph):
        from mesocircuit.graph.step_matrices import lower

        plant = graph.plant
        model = model_gains(graph)
        n, m = plant.n_states, plant.n_inputs
        a = model.matrix == 0
        A_hat = sp.csr_array((model.value[a], (model.row[a], model.col[a])), shape=(n, n))
        B_hat = sp.csr_array((model.value[~a], (model.row[~a], model.k[~a])), shape=(n, m))
        truncated = None if graph.provenance.fir is None else not graph.provenance.fir
        used = np.zeros(m, dtype=bool)
        used[self.read_gains(graph).row] = True
        B_used = sp.csr_array(plant.B @ sp.diags(used.astype(float)))
        exact = abs(A_hat - plant.A).max() == 0 and abs(B_hat - B_used).max() == 0
        if exact:   # delta-hat = w(t-1): the loop is the plant's own, fed forward
            return open_loop_health(plant, Method.SLS, truncated, "the plant-model realization's delta-hat is "
                                    "w(t-1), so its loop keeps A's modes")
        if graph.plant_block is None:
            raise InputError("the plant-model graph's model differs from the plant, and it has no plant block to "
                             "form its loop from; compile it with plant_block=True")
        rho = spectral_radius_of(lower(graph).expand().Phi, "the executed one-step map (its model differs "
                                 "from the plant)")
        return health_report(Method.SLS.value, truncated, None, None, rho)


def _check_causal(maps, A, b_row, b_col, s: int) -> None:
    """Every model read must arrive in time: x_j(t-1) after the sensing element, u_p at lag s + 1."""
    plant = maps.plant
    for what, reader, src_node, limit in (
            ("state", plant.state_node[A.row], plant.state_node[A.col], 1),
            ("action", plant.state_node[b_row], plant.actuator_node[b_col], s + 1)):
        cross = reader != src_node
        if not np.any(cross):
            continue
        try:
            _, latency = _build.read_latency(maps, reader, src_node)
        except InputError:
            latency = np.where(cross, np.iinfo(np.int64).max, 0)
        late = latency > limit
        if np.any(late):
            q = int(np.flatnonzero(late)[0])
            p = maps.problem
            raise InputError(
                f"the plant-model realization is not causal here: node {int(reader[q])} needs the {what} of node "
                f"{int(src_node[q])} one step old, but it arrives only after {latency[q]} step(s) (act_delay a = "
                f"{p.act_delay}, comm_speed c = {p.comm_speed}; it needs a + ceil(1/c) <= 2); use realization patch, "
                f"wires or broadcast, or a faster link")


def _action_taps(b, maps, reader: np.ndarray, actuator: np.ndarray, u_of: np.ndarray, L: int) -> np.ndarray:
    """For each read (reader node, actuator p): the block holding u_p(t - L) at the reader: a link of
    latency lambda when p lives elsewhere (its signal depends on internal feedback: a communicative
    IFP), then unit delays up to lag L at the reader."""
    plant = maps.plant
    m = plant.n_inputs
    key = reader.astype(np.int64) * m + actuator
    pairs, pair_of = np.unique(key, return_inverse=True)
    p_reader, p_act = pairs // m, pairs % m
    src_node = plant.actuator_node[p_act]
    _, latency = _build.read_latency(maps, p_reader, src_node)
    cross = p_reader != src_node
    count = np.where(cross, L - latency, L)
    check_graph_size(maps.problem, blocks=b.n_blocks + int(cross.sum()) + int(count.sum()),
                     edges=b.n_edges + int(cross.sum()) + int(count.sum()), gains=0, candidates=0, tol=0.0)
    head = u_of[p_act].copy()
    cq = np.flatnonzero(cross)
    links = b.add_blocks(np.full(cq.size, BlockKind.LINK), p_reader[cq], role=Role.LINK,
                         value=latency[cq].astype(float), source=-1)
    b.connect_many(u_of[p_act[cq]], links, intent=EdgeClass.COMMUNICATIVE_IFP)
    head[cq] = links
    head_from_link = cross.copy()
    for step in range(int(count.max(initial=0))):
        grow = np.flatnonzero(count > step)
        if grow.size == 0:
            break
        cells = b.add_blocks(np.full(grow.size, BlockKind.DELAY), p_reader[grow], role=Role.LINE, source=-1,
                             lag=np.where(cross[grow], latency[grow], 0) + step + 1)
        intent = np.where(head_from_link[grow], EdgeClass.COMMUNICATIVE_IFP, EdgeClass.PREDICTIVE_IFP)
        b.connect_many(head[grow], cells, intent=intent.astype(np.int8))
        head[grow] = cells
        head_from_link[grow] = False
    tap = head[pair_of]
    # the gains' input edges: from a link directly they are communicative, else predictive
    if np.any(head_from_link[pair_of]):
        raise GraphError("an action read at lag 0 of its link: the plant-model realization reads u one step old")
    return tap


register(SLSPlantModel())
