"""The measurement of output feedback (conventions section 9): y(t) = C x(t) + v(t), the sensors' nodes and the
process and measurement noise levels, and the sensed-node sets that build it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.scale import check_noise, check_sensor_entries

__all__ = ["Measurement", "measurement", "parse_sensed"]

_NOISE_NAMES = {"sigma_w": "process_noise sigma_w", "sigma_v": "measurement_noise sigma_v"}

@dataclass(frozen=True, eq=False)
class Measurement:
    """y(t) = C x(t) + v(t): `C` (n_sensors x n_states, CSR), `sensor_node[q]` the network node of sensor q,
    `sigma_w` / `sigma_v` the standard deviations of the independent process and measurement noises."""

    C: sp.csr_array
    sensor_node: np.ndarray
    sigma_w: float = 1.0
    sigma_v: float = 0.1
    sensed: str = ""          # how C was made ("all", "even", a node list), for reports

    def __post_init__(self):
        C = self.C
        if not sp.issparse(C):
            C = np.asarray(C, dtype=float)
            if C.ndim != 2:
                raise InputError(f"C must be a 2-D matrix (n_sensors x n_states), got {C.ndim} dimension(s)")
        C = sp.csr_array(C, dtype=float)
        if C.shape[0] == 0:
            raise InputError("C has no rows: nothing is measured; sense at least one node (sensed = 'all')")
        if not np.all(np.isfinite(C.data)):
            raise InputError("C has NaN or inf entries; replace them with finite numbers")
        C.eliminate_zeros()
        C.sort_indices()
        node = np.asarray(self.sensor_node, dtype=np.int64).ravel()
        if node.size != C.shape[0]:
            raise InputError(f"sensor_node has {node.size} entries but C has {C.shape[0]} rows (one node per sensor)")
        for name in ("sigma_w", "sigma_v"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(value) or value < 0:
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
            check_noise(_NOISE_NAMES[name], float(value))
            object.__setattr__(self, name, float(value))
        check_sensor_entries(C)
        node.setflags(write=False)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "sensor_node", node)

    @property
    def n_sensors(self) -> int:
        return self.C.shape[0]

    def check(self, plant: Plant) -> None:
        """Raise InputError unless this measurement fits `plant` (columns = states, sensor nodes exist)."""
        if self.C.shape[1] != plant.n_states:
            raise InputError(f"C has {self.C.shape[1]} columns but the plant has {plant.n_states} states; "
                             f"C must be (n_sensors x n_states)")
        bad = self.sensor_node[(self.sensor_node < 0) | (self.sensor_node >= plant.n_nodes)]
        if bad.size:
            raise InputError(f"sensor_node refers to node {int(bad[0])}, but the plant has nodes 0..{plant.n_nodes - 1}")

    def replace(self, **changes) -> "Measurement":
        from dataclasses import replace

        return replace(self, **changes)


def parse_sensed(sensed, n_nodes: int) -> np.ndarray:
    """The sensed node set from 'all', 'even', 'odd' or a list of 0-based node indices."""
    from mesocircuit.synthesis.plant import parse_actuated

    try:
        return np.sort(parse_actuated(sensed, n_nodes))
    except InputError as exc:  # same rules as the actuated set; say which set was wrong
        raise InputError(str(exc).replace("actuated", "sensed")) from None


def measurement(plant: Plant, sensed="all", sigma_v: float = 0.1, sigma_w: float = 1.0) -> Measurement:
    """Each sensed node measures all of its states (C is that row selection of the identity)."""
    nodes = parse_sensed(sensed, plant.n_nodes)
    chosen = np.zeros(plant.n_nodes, dtype=bool)
    chosen[nodes] = True
    states = np.flatnonzero(chosen[plant.state_node])
    C = sp.csr_array((np.ones(states.size), (np.arange(states.size), states)), shape=(states.size, plant.n_states))
    label = sensed if isinstance(sensed, str) else ",".join(str(int(v)) for v in nodes)
    return Measurement(C=C, sensor_node=plant.state_node[states], sigma_w=sigma_w, sigma_v=sigma_v, sensed=label)
