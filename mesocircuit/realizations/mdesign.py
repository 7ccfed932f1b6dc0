"""M-Design: disturbance sensors w_j and delay lines; u(t) = sum_k M(k) w(t-k) (forward paths only).
It never feeds the state back: its loop keeps the plant's own modes."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations._response import as_rows, run_response
from mesocircuit.linalg.spectral import spectral_radius_of
from mesocircuit.realizations.base import Gains, RealizationBase, register
from mesocircuit.realizations.health import health_report, open_loop_health


class MDesign(RealizationBase):
    name = Realization.MDESIGN
    gain_roles = {Role.M_GAIN: 1}
    method = Method.MDESIGN

    def candidate_gains(self, maps) -> Gains:
        from mesocircuit.realizations.patch import gains_of_parts

        return gains_of_parts([(1, k, sp.coo_array(maps.M[k]), maps.support_M(k))
                               for k in range(0, maps.horizon + 1)])

    def lower(self, b, maps, gains: Gains, plant_block: bool) -> None:
        plant = maps.plant
        pid, sensors = _build.add_plant_and_sensors(b, maps, BlockKind.DIST_SENSOR, plant_block)
        sensors = _build.sensed(b, maps, sensors, EdgeClass.FORWARD)
        u_of = _build.add_actuators(b, maps, gains, pid, plant_block)
        reader = plant.actuator_node[gains.row]
        lag = gains.k.astype(np.int64) - maps.problem.sense_delay  # u(t) = sum_k M(k) w(t - k), w sensed s late
        # the sensing element sits before the lines: blocks record their lag from the sensor itself
        s = maps.problem.sense_delay
        lines, pair_of_read = _build.add_lines(b, maps, reader, gains.col, lag, sensors,
                                               ifp_source=np.zeros(plant.n_states, dtype=bool), forward_lag=None,
                                               lag_offset=s)
        _build.add_gain_blocks(b, maps, gains, lines, pair_of_read, lag, sensors, Role.M_GAIN, u_of,
                               tap_intent=EdgeClass.FORWARD, out_intent=EdgeClass.FORWARD, lag_offset=s)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096):
        n, m = B.shape
        T = horizon
        return self.response_of(A, B, gains.elements(0, T + 1, n, n, True), gains.elements(1, T + 1, m, n, True),
                                None, steps, True, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        Rt, Mt = [as_rows(r, transposed) for r in R], [as_rows(x, transposed) for x in M]
        T = len(R) - 1
        m = B.shape[1]

        def controller(j0, j1):
            empty_m = sp.csr_array((j1 - j0, m))
            # u(t) = sum_k M(k) w(t - k), w(0) = I
            return lambda t, x, pruned: Mt[t][j0:j1] if t <= T else empty_m

        return run_response(A, B, Rt + Mt, controller, steps, chunk)


    def statespace(self, gains: Gains, n: int, m: int, T: int, plant):
        raise InputError("an M-Design controller acts on the sensed disturbance w (u = sum M(k) w(t-k)), not on x; "
                         "to_statespace realizes SLS and LQR controllers; synthesize with method 'sls'")

    def health(self, graph):
        return open_loop_health(graph.plant, self.method, truncated=_truncated(graph), what="M-Design feeds no "
                                "state back")

    def designed_health(self, maps):
        rho = spectral_radius_of(maps.plant.A, "A (the plant: M-Design feeds no state back)")
        return health_report(maps.method, not maps.problem.fir, None, None, rho)


def _truncated(graph):
    fir = graph.provenance.fir
    return None if fir is None else not fir


register(MDesign())
