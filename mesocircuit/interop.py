"""python-control interop: `from_statespace` turns a discrete-time `control.StateSpace` into a Plant,
`to_statespace` turns a compiled controller into a discrete-time StateSpace from x to u, so that
python-control's `feedback` / `interconnect` with the plant reproduces the closed loop.

python-control is an optional extra (`pip install mesocircuit[control]`); it is imported on use.
"""

from __future__ import annotations

import numpy as np

from mesocircuit.arrays import unique
from mesocircuit.errors import InputError

__all__ = ["from_statespace", "to_statespace", "STATESPACE_STATE_LIMIT"]

# the SLS controller as a StateSpace has n (T - 1) states, stored dense by python-control
STATESPACE_STATE_LIMIT = 20000


def _control():
    try:
        import control
    except ImportError:  # pragma: no cover - the test extras install it
        raise InputError("python-control is not installed; install the extra: pip install 'mesocircuit[control]'") \
            from None
    return control


def from_statespace(sys, state_node=None, actuator_node=None, topology=None, name: str = "statespace"):
    """A Plant from a discrete-time StateSpace (its A and B; C and D play no part: the controller
    feeds back the state). `state_node` / `actuator_node` / `topology` (a networkx graph on nodes
    0..N-1 or k x 2 node pairs) default as for plant files: one state per node, actuators at the
    node their B column drives, nodes joined where A couples them."""
    control = _control()
    from mesocircuit.synthesis.plant_files import plant_from_matrices

    if not isinstance(sys, control.StateSpace):
        raise InputError(f"from_statespace needs a control.StateSpace, got {type(sys).__name__}; convert a "
                         f"transfer function with control.ss(tf)")
    if control.isctime(sys, strict=True):
        A = np.asarray(sys.A, dtype=float)
        fastest = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
        hint = (f"dt <= {0.1 / fastest:.3g} (a tenth of the fastest time constant, 1/{fastest:.3g})"
                if fastest > 0 else "your controller's sampling time")
        raise InputError(f"the StateSpace is continuous-time (dt = 0) but mesocircuit synthesizes discrete-time "
                         f"controllers; discretize it first, e.g. control.c2d(sys, dt) with {hint}")
    if sys.dt is None:
        raise InputError("the StateSpace has dt = None (time base unknown); give dt = True or the sampling time")
    return plant_from_matrices(np.asarray(sys.A), np.asarray(sys.B), state_node, actuator_node, topology,
                               name=name, where="StateSpace")


def _gain_maps(source):
    """(kind, T, n, m, R(k) dict, M(k) dict, K) from a CompiledController, SignalGraph or maps."""
    from mesocircuit.compiler import CompiledController
    from mesocircuit.graph.ir import BlockKind, Role, SignalGraph
    from mesocircuit.synthesis import ClosedLoopMaps

    if isinstance(source, ClosedLoopMaps):
        T, n, m = source.horizon, source.n_states, source.n_inputs
        if source.method == "lqr":
            return "lqr", T, n, m, {}, {}, np.asarray(source.K)
        R = {k: source.R[k].toarray() for k in range(2, T + 1)}
        M = {k: source.M[k].toarray() for k in range(0, T + 1)}
        return source.method, T, n, m, R, M, None
    graph = source.graph if isinstance(source, CompiledController) else source
    if not isinstance(graph, SignalGraph):
        raise InputError(f"to_statespace needs a compiled controller (compile_maps), a SignalGraph or "
                         f"ClosedLoopMaps, got {type(source).__name__}")
    n, m = graph.n_states, graph.n_inputs
    gains = np.flatnonzero(graph.kind == BlockKind.GAIN)
    role, k = graph.role[gains], graph.k[gains].astype(np.int64)
    row, col, val = graph.index[gains].astype(np.int64), graph.source[gains].astype(np.int64), graph.value[gains]
    if np.any(role == Role.K_GAIN):
        K = np.zeros((m, n))
        sel = role == Role.K_GAIN
        np.add.at(K, (row[sel], col[sel]), val[sel])
        return "lqr", 0, n, m, {}, {}, K
    method = "mdesign" if np.any(graph.kind == BlockKind.DIST_SENSOR) else "sls"
    T = int(k.max(initial=1))
    R, M = {}, {}
    for store, which, rows in ((R, Role.R_GAIN, n), (M, Role.M_GAIN, m)):
        sel = role == which
        for kk in unique(k[sel]):
            s = sel & (k == kk)
            mat = np.zeros((rows, n))
            np.add.at(mat, (row[s], col[s]), val[s])
            store[int(kk)] = mat
    return method, T, n, m, R, M, None


def to_statespace(compiled, dt=True):
    """The compiled controller as a discrete-time StateSpace from x (n inputs, named x[i]) to u
    (m outputs, named u[p]).

    SLS: the controller state is the delta-hat history xi = (delta-hat(t-1), ..., delta-hat(t-T+1));
    delta-hat(t) = x(t) - sum_{k>=2} R(k) delta-hat(t+1-k), u(t) = sum_{k>=1} M(k) delta-hat(t+1-k), so
    D = M(1), C = [M(k) - M(1) R(k)]_{k=2..T}, A shifts xi with first block row -[R(2) .. R(T)]. The
    sensing delay only zeroes early M(k): the map x -> u is the same. LQR: D = K, no state.
    M-Design reads the sensed disturbance w, not x, and has no x -> u realization here."""
    control = _control()
    method, T, n, m, R, M, K = _gain_maps(compiled)
    inputs, outputs = [f"x[{i}]" for i in range(n)], [f"u[{p}]" for p in range(m)]
    if method == "lqr":
        return control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((m, 0)), K, dt, inputs=inputs,
                          outputs=outputs, name="controller")
    if method == "mdesign":
        raise InputError("an M-Design controller acts on the sensed disturbance w (u = sum M(k) w(t-k)), not on x; "
                         "to_statespace realizes SLS and LQR controllers; synthesize with method 'sls'")
    states = n * (T - 1)
    if states > STATESPACE_STATE_LIMIT:
        raise InputError(f"the controller would have n (T - 1) = {states:,} states, more than the "
                         f"{STATESPACE_STATE_LIMIT:,} a dense python-control StateSpace should hold; use a "
                         f"smaller plant or horizon, or simulate with mesocircuit's own executors")
    zero_nn, zero_mn = np.zeros((n, n)), np.zeros((m, n))
    M1 = M.get(1, zero_mn)
    D = M1.copy()
    if T == 1:
        return control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((m, 0)), D, dt, inputs=inputs,
                          outputs=outputs, name="controller")
    Rk = [R.get(k, zero_nn) for k in range(2, T + 1)]
    Mk = [M.get(k, zero_mn) for k in range(2, T + 1)]
    A = np.zeros((states, states))
    A[:n, :] = -np.hstack(Rk)
    if T > 2:
        A[n:, :-n] = np.eye(n * (T - 2))
    B = np.zeros((states, n))
    B[:n] = np.eye(n)
    C = np.hstack([Mk[i] - M1 @ Rk[i] for i in range(T - 1)])
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, name="controller")
