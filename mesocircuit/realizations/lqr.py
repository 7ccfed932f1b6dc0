"""LQR: u = K x, static gains read by sensors, a latency-0 link per cross-node (reader, source) pair;
no memory. Its loop is A + B K."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.graph.ir import BlockKind, EdgeClass, Role
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations._response import as_rows, run_response
from mesocircuit.linalg.spectral import dense_radius
from mesocircuit.realizations.base import Gains, RealizationBase, register
from mesocircuit.realizations.health import health_report, lqr_health


class LQR(RealizationBase):
    name = Realization.LQR
    gain_roles = {Role.K_GAIN: 1}
    method = Method.LQR

    def candidate_gains(self, maps) -> Gains:
        from mesocircuit.realizations.patch import gains_of_parts

        # u = K x has no locality: every entry of K is a candidate (an exact zero is dropped, counted)
        return gains_of_parts([(1, 0, sp.coo_array(sp.csr_array(maps.K)), np.ones(maps.K.shape, dtype=bool))])

    def lower(self, b, maps, gains: Gains, plant_block: bool) -> None:
        plant = maps.plant
        pid, sensors = _build.add_plant_and_sensors(b, maps, BlockKind.SENSOR, plant_block)
        u_of = _build.add_actuators(b, maps, gains, pid, plant_block)
        reader = plant.actuator_node[gains.row]
        lag = np.zeros(gains.value.size, dtype=np.int64)
        lines, pair_of_read = _build.add_lines(b, maps, reader, gains.col, lag, sensors,
                                               ifp_source=np.zeros(plant.n_states, dtype=bool), forward_lag=None,
                                               instantaneous=True)
        _build.add_gain_blocks(b, maps, gains, lines, pair_of_read, lag, sensors, Role.K_GAIN, u_of,
                               tap_intent=EdgeClass.FORWARD, out_intent=EdgeClass.FORWARD)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096):
        n, m = B.shape
        return self.response_of(A, B, None, None, gains.static(m, n, transposed=True), steps, True, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        Kt = as_rows(K, transposed)
        return run_response(A, B, [Kt], lambda j0, j1: (lambda t, x, pruned: x @ Kt), steps, chunk)


    def statespace(self, gains: Gains, n: int, m: int, T: int, plant):
        D = gains.static(m, n).toarray()
        return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((m, 0)), D

    def health(self, graph):
        plant = graph.plant
        return lqr_health(self.read_gains(graph).static(plant.n_inputs, plant.n_states), plant)

    def designed_health(self, maps):
        plant = maps.plant
        rho = dense_radius(plant.dense_A() + plant.dense_B() @ maps.K, "A + BK")
        return health_report(maps.method, False, None, None, rho)


register(LQR())
