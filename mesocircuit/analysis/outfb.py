"""The passes on an output-feedback graph (conventions section 9; realizations/output_feedback.py): the
realization check (impulses in w reproduce R and M, impulses in v reproduce N and L, executed on the
vectorized step with v injected at the measurement summers), classification derived from the wiring and
checked against the compiler's intents, pathway counts allowed / realized, memory, and the report.

Classification rules: plant edges (plant, x sensors, C gains, measurement summers) are physical; an edge
into or out of a link whose chain carries beta_j is a communicative IFP; the R gains on beta with the
delay-line cells only they read form the predictive IFP; a link carrying y_q is a sensor-sharing link
(its edges are on the forward path); every other controller edge (N and L gains on y, M gains on beta,
the lines they read, the actuator summers, a sensing element between y_q and its lines) is forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis.structure import trace_chains
from mesocircuit.core.errors import InputError
from mesocircuit.graph.execute import lower
from mesocircuit.graph.ir import EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import Evaluation, Part, Storage, ValueKind, kind_is

__all__ = ["OutfbRealizationReport", "check_outfb_realization", "OutfbClasses", "classify_outfb",
           "OutfbPathways", "outfb_pathways", "OutfbMemory", "outfb_memory", "run_outfb", "outfb_report",
           "OutfbAnalysis", "analyze_outfb", "outfb_report_dict", "outfb_graph_report_dict", "OUTFB_REPORT_SCHEMA",
           "outfb_check_lines", "outfb_html_rows"]

OUTFB_REPORT_SCHEMA = "mesocircuit.outfb-report/1"


# ------------------------------------------------------------------ executing with w and v

def run_outfb(graph: SignalGraph, w_at, v_at, steps: int, batch: int, low=None):
    """The vectorized step with measurement noise: yields (t, x(t), u(t)) (arrays (n, batch), (m, batch));
    w_at(t) -> (n, batch) or 0 enters the plant, v_at(t) -> (p, batch) or 0 is added to the measurement
    summers' outputs y_q (their stage is computed first, so every reader sees y_q + v_q)."""
    from mesocircuit.realizations.output_feedback import measurement_of_graph

    low = lower(graph) if low is None else low
    C, _ = measurement_of_graph(graph)
    p = C.shape[0]
    nz, n = low.n_z, low.n_states
    nzw = nz + n
    ys = np.flatnonzero(kind_is(graph.kind, "evaluation", Evaluation.SUM) & (graph.role == Role.Y))
    pos = np.full(graph.n_blocks, -1, dtype=np.int64)
    pos[low.y_block] = nzw + np.arange(low.y_block.size)
    y_at = np.full(p, -1, dtype=np.int64)
    y_at[graph.index[ys]] = pos[ys]
    ends = np.cumsum([s.shape[0] for s in low.stages], dtype=np.int64) + nzw
    stages = [(int(e - s.shape[0]), int(e), s) for s, e in zip(low.stages, ends)]
    inject = [np.flatnonzero((y_at >= a) & (y_at < b_)) for a, b_, _ in stages]
    v = np.zeros((low.n_v, batch))
    for t in range(steps):
        v[nz:nzw] = w_at(t)
        noise = v_at(t)
        for (a, b_, stage), q in zip(stages, inject):
            v[a:b_] = stage @ v
            if q.size and not np.isscalar(noise):
                v[y_at[q]] += noise[q]
        r = low.update @ v
        yield t, v[:n].copy(), r[nz:].copy()
        v[:nz] = r[:nz]


@dataclass(frozen=True, eq=False)
class OutfbRealizationReport:
    """Largest |executed - designed| over k = 0..steps-1 (<= T), per map: `error_R`, `error_M` (impulses
    w(0) = e_j, every state), `error_N`, `error_L` (impulses v(0) = e_q, every sensor)."""

    error_R: float
    error_M: float
    error_N: float
    error_L: float
    steps: int

    @property
    def max_error(self) -> float:
        return max(self.error_R, self.error_M, self.error_N, self.error_L)


def check_outfb_realization(graph: SignalGraph, maps, steps: int | None = None,
                            grouping: str = "auto") -> OutfbRealizationReport:
    """Impulses in w (every state) and in v (every sensor) on the compiled graph, compared with R, M and
    N, L (k = 0..T). `grouping` "none": every impulse its own batch column; "support": impulses whose
    designed responses touch no common state or input share one column, each scaled by a weight in
    [1, 2) so that errors of different impulses cannot cancel (an error is then reported at up to
    twice its size), w and v impulses in separate columns; "auto": "support" above
    GROUPING_THRESHOLD states (the number of columns then stays bounded as the network grows, and
    the work is linear in its size), as the state-feedback check does."""
    from mesocircuit.analysis.realization import GROUPING_THRESHOLD, GROUPINGS, _BATCH_FLOATS, _weights, \
        color_columns

    if grouping not in GROUPINGS:
        raise InputError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    n, m, p, T = maps.plant.n_states, maps.plant.n_inputs, maps.measurement.n_sensors, maps.horizon
    steps = T + 1 if steps is None else min(int(steps), T + 1)
    if grouping == "auto":
        grouping = "support" if n > GROUPING_THRESHOLD else "none"
    # columns 0..n-1: w impulses (R, M), n..n+p-1: v impulses (N, L)
    if grouping == "support":
        touch_w = sp.csr_array((n + m, n), dtype=np.float64)
        touch_v = sp.csr_array((n + m, p), dtype=np.float64)
        for k in range(steps):
            touch_w = touch_w + abs(sp.vstack([maps.R[k], maps.M[k]], format="csr"))
            touch_v = touch_v + abs(sp.vstack([maps.N[k], maps.L[k]], format="csr"))
        eye = sp.csr_array((np.ones(n), (np.arange(n), np.arange(n))), shape=(n + m, n))
        touch_w = sp.csr_array(touch_w + eye)        # w_j always reaches x_j
        touch_w.data[:] = 1.0
        touch_v = sp.csr_array(touch_v)
        touch_v.data[:] = 1.0
        run_w = color_columns(touch_w)
        run_v = color_columns(touch_v) + int(run_w.max(initial=-1)) + 1
        run_of = np.concatenate([run_w, run_v])
        weight = 1.0 + _weights(np.arange(n + p))
    else:
        run_of = np.arange(n + p)
        weight = np.ones(n + p)
    n_runs = int(run_of.max(initial=-1)) + 1
    low = lower(graph)
    batch = int(max(1, min(max(n_runs, 1), _BATCH_FLOATS // max(low.n_v + 2 * (n + m), 1))))
    err = dict(R=0.0, M=0.0, N=0.0, L=0.0)
    is_v = np.arange(n + p) >= n
    for r0 in range(0, n_runs, batch):
        width = min(n_runs, r0 + batch) - r0
        sel = np.flatnonzero((run_of >= r0) & (run_of < r0 + width))
        w_sel, v_sel = sel[~is_v[sel]], sel[is_v[sel]]
        Ew = sp.csr_array((weight[w_sel], (w_sel, run_of[w_sel] - r0)), shape=(n, width))
        Ev = sp.csr_array((weight[v_sel], (v_sel - n, run_of[v_sel] - r0)), shape=(p, width))
        W0, V0 = Ew.toarray(), Ev.toarray()
        w_cols = np.zeros(width, dtype=bool)
        w_cols[run_of[w_sel] - r0] = True
        for k, x, u in run_outfb(graph, lambda t: W0 if t == 0 else 0.0, lambda t: V0 if t == 0 else 0.0, steps,
                                 width, low=low):
            want_x = (maps.R[k] @ Ew + maps.N[k] @ Ev).toarray()
            want_u = (maps.M[k] @ Ew + maps.L[k] @ Ev).toarray()
            dx, du = np.abs(x - want_x), np.abs(u - want_u)
            for f, d, cols in (("R", dx, w_cols), ("M", du, w_cols), ("N", dx, ~w_cols), ("L", du, ~w_cols)):
                err[f] = max(err[f], float(d[:, cols].max(initial=0.0)))
    return OutfbRealizationReport(err["R"], err["M"], err["N"], err["L"], steps)


# ------------------------------------------------------------------ classification

@dataclass(frozen=True, eq=False)
class OutfbClasses:
    """`derived[e]`: the EdgeClass of edge e from the wiring (module docstring); `mismatch`: edges whose
    derived class differs from the compiler's intent; `counts`: edges per class name; `sensor_sharing`:
    the links carrying a measurement y_q between nodes (their edges count as forward)."""

    derived: np.ndarray
    mismatch: np.ndarray
    counts: dict
    sensor_sharing: int
    beta_links: int

    @property
    def edge_class(self) -> np.ndarray:
        """The derived class per edge, under EdgeClassification's name (drawings and viewer read either)."""
        return self.derived


def classify_outfb(graph: SignalGraph) -> OutfbClasses:
    kind, role = graph.kind, graph.role
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    chains = trace_chains(graph)
    root = chains.root
    # what a kind is comes from the kind table (graph/kinds.py); what the compiler meant it for, from its role
    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    is_cell = kind_is(kind, "storage", Storage.CELL)
    joins = kind_is(kind, "joins_nodes", True)
    is_plant = kind_is(kind, "part", Part.PLANT)
    reads_plant = ~kind_is(kind, "plant_port", None)   # the sensors on the plant's output (not a sensing delay)
    physical = is_plant | reads_plant | (is_gain & (role == Role.C_GAIN))
    y_summer = kind_is(kind, "evaluation", Evaluation.SUM) & (role == Role.Y)
    derived = np.full(src.size, EdgeClass.FORWARD, dtype=np.int8)
    # predictive: R gains and the cells that only R gains read (cell lag beyond the line's largest forward read)
    is_r = is_gain & (role == Role.R_GAIN)
    # a beta line is (signal root, reader node); a cell is forward when an M gain reads its line at its lag or later
    line_key = root.astype(np.int64) * graph.n_nodes + graph.node
    forward = np.flatnonzero(is_gain & (role == Role.M_GAIN))
    fwd_lag = np.full(graph.n_blocks * graph.n_nodes if graph.n_blocks else 0, -1, dtype=np.int64) \
        if graph.n_blocks * graph.n_nodes <= 10**7 else None
    cells = is_cell & (role == Role.LINE)
    cell_ids = np.flatnonzero(cells)
    keys = np.unique(line_key[forward])
    best = np.full(keys.size, -1, dtype=np.int64)
    np.maximum.at(best, np.searchsorted(keys, line_key[forward]), graph.lag[forward].astype(np.int64))
    at = np.minimum(np.searchsorted(keys, line_key[cell_ids]), max(keys.size - 1, 0))
    cell_forward = np.zeros(graph.n_blocks, dtype=bool)
    if keys.size:
        cell_forward[cell_ids] = (keys[at] == line_key[cell_ids]) & (best[at] >= graph.lag[cell_ids])
    del fwd_lag
    predictive_dst = is_r[dst] | (cells[dst] & ~cell_forward[dst])
    derived[predictive_dst | is_r[src]] = EdgeClass.PREDICTIVE_IFP
    beta_link = joins & (role == Role.LINK)
    derived[beta_link[src] | beta_link[dst]] = EdgeClass.COMMUNICATIVE_IFP
    derived[physical[src] | physical[dst] | y_summer[dst]] = EdgeClass.PLANT
    derived[kind_is(kind[src], "part", Part.ACTUATOR) & is_plant[dst]] = EdgeClass.PLANT
    mismatch = np.flatnonzero(derived != graph.intent)
    counts = {c.name: int(np.count_nonzero(derived == c)) for c in EdgeClass}
    y_links = int(np.count_nonzero(joins & (role == Role.Y_LINK)))
    return OutfbClasses(derived, mismatch, counts, y_links, int(np.count_nonzero(beta_link)))


# ------------------------------------------------------------------ pathways

@dataclass(frozen=True, eq=False)
class OutfbPathways:
    """Pathways at the paper's granularity, `allowed` (from section 9's supports) and `realized` (from the
    graph's gains): forward = actuated nodes with an M or L gain; predictive = nodes with an R gain on beta;
    communicative = ordered node pairs (j -> i), j != i, where node i reads beta of a state at j;
    sensor_sharing = ordered node pairs where node i reads y of a sensor at j."""

    allowed: dict
    realized: dict


def _pathway_counts(R, M, N, L, state_node, actuator_node, sensor_node) -> dict:
    """R, M, N, L: (row, col) index arrays of the entries present (R for k >= 2, M k >= 1, N k >= 1, L k >= 0)."""
    def pairs(rows_node, cols_node):
        keep = rows_node != cols_node
        return {(int(a), int(b)) for a, b in zip(cols_node[keep], rows_node[keep])}

    predictive = set(state_node[R[0]].tolist())
    forward = set(actuator_node[M[0]].tolist()) | set(actuator_node[L[0]].tolist())
    comm = pairs(state_node[R[0]], state_node[R[1]]) | pairs(actuator_node[M[0]], state_node[M[1]])
    share = pairs(state_node[N[0]], sensor_node[N[1]]) | pairs(actuator_node[L[0]], sensor_node[L[1]])
    return {"forward": len(forward), "predictive": len(predictive), "communicative": len(comm),
            "sensor_sharing": len(share)}


def outfb_pathways(graph: SignalGraph, maps) -> OutfbPathways:
    plant, meas, sup = maps.plant, maps.measurement, maps.supports
    T = maps.horizon

    def allowed(f, k0):
        ent = [sup.entries[f][k] for k in range(k0, T + 1)]
        return (np.concatenate([e[0] for e in ent]) if ent else np.zeros(0, np.int64),
                np.concatenate([e[1] for e in ent]) if ent else np.zeros(0, np.int64))

    nodes = (plant.state_node, plant.actuator_node, meas.sensor_node)
    a = _pathway_counts(allowed("R", 2), allowed("M", 1), allowed("N", 1), allowed("L", 0), *nodes)
    from mesocircuit.realizations.output_feedback import L_, M_, N_, R_, REALIZATION

    g = REALIZATION.read_gains(graph)

    def realized(which):
        s = g.matrix == which
        return g.row[s], g.col[s]

    r = _pathway_counts(realized(R_), realized(M_), realized(N_), realized(L_), *nodes)
    return OutfbPathways(a, r)


# ------------------------------------------------------------------ memory

@dataclass(frozen=True, eq=False)
class OutfbMemory:
    """Delay cells per node (beta lines and y lines separately, `cells_beta`, `cells_y`), link delay
    elements (sum of link latencies, the sensing elements' s steps included, as state feedback counts them)
    and links, beta and y; `sense_elements`: the steps inside the sensing elements (s per sensor, conventions
    section 3), `sensing`: how many sensing elements (they stay inside their node: no link between nodes)."""

    cells_beta: np.ndarray
    cells_y: np.ndarray
    link_elements: int
    links_beta: int
    links_y: int
    sense_elements: int = 0
    sensing: int = 0

    @property
    def total_cells(self) -> int:
        return int(self.cells_beta.sum() + self.cells_y.sum())

    @property
    def total(self) -> int:
        """Every delay the controller holds: cells at nodes and link delay elements (sensing included)."""
        return self.total_cells + int(self.link_elements)


def outfb_memory(graph: SignalGraph) -> OutfbMemory:
    kind, role, node = graph.kind, graph.role, graph.node
    per = []
    is_cell = kind_is(kind, "storage", Storage.CELL)
    for r in (Role.LINE, Role.Y_LINE):
        sel = is_cell & (role == r)
        per.append(np.bincount(node[sel], minlength=graph.n_nodes))
    links = kind_is(kind, "storage", Storage.LINK)
    sense = links & ~kind_is(kind, "joins_nodes", True)   # the SENSE kind: inside its node (graph/kinds.py)
    latency = graph.latency()
    return OutfbMemory(per[0], per[1], int(latency[links].sum()),
                       int(np.count_nonzero(links & (role == Role.LINK))),
                       int(np.count_nonzero(links & (role == Role.Y_LINK))),
                       int(latency[sense].sum()), int(np.count_nonzero(sense)))


# ------------------------------------------------------------------ report

@dataclass(frozen=True, eq=False)
class OutfbAnalysis:
    """Every pass on one compiled output-feedback controller, run once (the text and JSON reports read it)."""

    realization: OutfbRealizationReport
    classes: OutfbClasses
    pathways: OutfbPathways
    memory: OutfbMemory
    causality: object
    health: object

    @property
    def classification(self) -> OutfbClasses:
        """The classes under AnalysisReport's name (Result.view, the drawings)."""
        return self.classes


def analyze_outfb(compiled) -> OutfbAnalysis:
    from mesocircuit.analysis.causality import check_causality
    from mesocircuit.realizations import realization_of_graph

    graph, maps = compiled.graph, compiled.maps
    return OutfbAnalysis(check_outfb_realization(graph, maps), classify_outfb(graph), outfb_pathways(graph, maps),
                         outfb_memory(graph), check_causality(graph), realization_of_graph(graph).health(graph))


def outfb_report(compiled, analysis: OutfbAnalysis | None = None, warning: list | None = None) -> str:
    """The text report of a compiled output-feedback controller (every pass above, causality, health); its
    pathway counts in the state-feedback report's table (analysis/report.pathway_table); `warning`: the lines
    of an unstable loop's WARNING block (its normalized cost is then marked)."""
    from mesocircuit.analysis.pathways import ifp_ratio
    from mesocircuit.analysis.report import json_number, pathway_table

    graph, maps = compiled.graph, compiled.maps
    meas, prob = maps.measurement, maps.problem
    an = analyze_outfb(compiled) if analysis is None else analysis
    real, cls, paths, mem, caus, health = (an.realization, an.classes, an.pathways, an.memory, an.causality,
                                           an.health)
    nc = maps.normalized_cost
    d = "none" if prob.locality is None else prob.locality
    lines = [
        f"output-feedback SLS controller (conventions section 9), {maps.plant.n_states} states, "
        f"{maps.plant.n_inputs} actuators, {meas.n_sensors} sensors (sensed {meas.sensed or 'custom'}), "
        f"sigma_w = {meas.sigma_w:g}, sigma_v = {meas.sigma_v:g}",
        f"  constraints: T = {maps.horizon}, locality d = {d}, comm speed c = {prob.comm_speed}, "
        f"actuation delay a = {prob.act_delay}, " + (f"sensing delay s = {prob.sense_delay}, " if prob.sense_delay
                                                      else "") + ('FIR' if prob.fir else 'truncated'),
        f"  H2 cost {maps.h2_cost:.6f}" + (f", normalized {nc:.6f} (vs {maps.reference_note})" if nc else "")
        + (" [NOT MEANINGFUL: the implemented loop is unstable; see the WARNING below]" if warning and nc else ""),
        f"  solver {maps.solver}, feasibility residual {maps.feasibility_residual.max():.2g}",
        f"  gains: {compiled.gains_kept} kept, {compiled.gains_dropped} dropped (tol {compiled.tol:g}); "
        f"blocks {graph.n_blocks}, edges {graph.n_edges}",
    ]
    # the state-feedback report's table (analysis/report.pathway_table), so the two reports compare by eye
    both = (paths.allowed, paths.realized)
    ratio = tuple(json_number(ifp_ratio(c["forward"], c["predictive"], c["communicative"])) for c in both)
    lines += pathway_table(*(tuple(c[key] for c in both) for key in ("forward", "predictive", "communicative",
                                                                    "sensor_sharing")), ratio)
    lines.append("edges by class (derived from the wiring): " + ", ".join(f"{k.lower()} {v}" for k, v in
                                                                          cls.counts.items())
                 + f"; {cls.mismatch.size} differ from the compiler's intent")
    lines.append(f"  links: {cls.beta_links} carry beta (communicative IFP), {cls.sensor_sharing} carry y "
                 f"(sensor sharing)")
    lines.append(f"memory: {mem.total_cells} cells at nodes ({int(mem.cells_beta.sum())} beta, "
                 f"{int(mem.cells_y.sum())} y; max {int((mem.cells_beta + mem.cells_y).max(initial=0))} at one node), "
                 f"{mem.link_elements} link delay elements"
                 + (f" ({mem.sense_elements} of them in {mem.sensing} sensing elements, s = {prob.sense_delay})"
                    if mem.sensing else ""))
    lines.append(f"causality: {'ok' if caus.ok else 'VIOLATED'} ({caus.n_loops} algebraic loops, "
                 f"{caus.n_unavailable} early reads)")
    lines.append(f"realization check (impulses in w -> R, M; in v -> N, L; k <= T): max error {real.max_error:.2g} "
                 f"(R {real.error_R:.2g}, M {real.error_M:.2g}, N {real.error_N:.2g}, L {real.error_L:.2g})")
    from mesocircuit.analysis.health import radius_text

    rho = radius_text(health.spectral_radius, *health.bounds, health.exact)
    lines.append(f"health: implemented-loop spectral radius {rho} "
                 f"({'internally stable' if health.stable else 'NOT internally stable' if health.stable is False else 'undecided'})"
                 f"; {health.note}")
    lines += list(warning or ())
    return "\n".join(lines) + "\n"


def outfb_report_dict(compiled, analysis: OutfbAnalysis | None = None) -> dict:
    """The JSON report (`compile --feedback output --json`): the state-feedback report's sections (plant,
    problem, cost, synthesis, compile, graph, pathways, memory, causality, realization, health) with the
    measurement, the four maps' residuals (per equation block, and the truncation tails), the realization
    check per map, and the sensor-sharing counts. Deterministic: no timings, sorted keys."""
    import json

    from mesocircuit.analysis.report import json_number as num
    from mesocircuit.synthesis.outfb import EQUATION_NAMES

    graph, maps = compiled.graph, compiled.maps
    plant, meas, prob = maps.plant, maps.measurement, maps.problem
    an = analyze_outfb(compiled) if analysis is None else analysis
    caus, health = an.causality, an.health
    tails = {}
    if maps.residual is not None:
        for f, tail in zip(("R", "N", "M", "L"), maps.residual):
            tail = sp.csr_array(tail)
            tails[f] = num(float(np.abs(tail.data).max(initial=0.0)))
    keys = ("column_RM", "column_NL", "row_RN", "row_ML", "R1_identity")
    ifp = an.pathways.realized["predictive"] + an.pathways.realized["communicative"]
    out = {
        "schema": OUTFB_REPORT_SCHEMA,
        "method": "sls-output-feedback",
        "plant": {"name": plant.name, "nodes": int(plant.n_nodes), "states": int(plant.n_states),
                  "inputs": int(plant.n_inputs), "actuated_nodes": [int(v) for v in plant.actuated_nodes]},
        "measurement": {"sensors": int(meas.n_sensors), "sensed": meas.sensed or "custom",
                        "sensed_nodes": [int(v) for v in np.unique(meas.sensor_node)],
                        "sigma_w": float(meas.sigma_w), "sigma_v": float(meas.sigma_v), "C_nnz": int(meas.C.nnz)},
        "problem": {"horizon": int(prob.T), "locality": None if prob.locality is None else int(prob.locality),
                    "comm_speed": None if prob.comm_speed is None else float(prob.comm_speed),
                    "act_delay": int(prob.act_delay), "sense_delay": int(prob.sense_delay), "fir": bool(prob.fir)},
        "cost": {"h2": num(maps.h2_cost), "reference": num(maps.reference_cost),
                 "normalized": num(maps.normalized_cost), "reference_note": maps.reference_note},
        "synthesis": {"solver": maps.solver, "status": maps.status, "notes": list(maps.notes),
                      "feasibility_residual": num(float(np.max(maps.feasibility_residual, initial=0.0))),
                      "residuals": {key: num(float(v)) for key, v in zip(keys, maps.feasibility_residual)},
                      "equations": dict(zip(keys, EQUATION_NAMES)),
                      "truncation_residual": None if maps.residual is None else num(maps.residual_norm),
                      "tails": tails or None},
        "compile": {"tol": float(compiled.tol), "gains_kept": int(compiled.gains_kept),
                    "gains_dropped": int(compiled.gains_dropped),
                    "realization_error": num(compiled.realization_error)},
        "graph": {"blocks": int(graph.n_blocks), "edges": int(graph.n_edges)},
        "pathways": {"allowed": dict(an.pathways.allowed), "realized": dict(an.pathways.realized),
                     "internal_feedback": int(ifp), "ifp_outnumber_forward": bool(ifp > an.pathways.realized["forward"]),
                     "links": {"beta": int(an.classes.beta_links), "y": int(an.classes.sensor_sharing)}},
        "edges": {"by_class": {k.lower(): int(v) for k, v in an.classes.counts.items()},
                  "mismatch": int(an.classes.mismatch.size)},
        "memory": {"cells_total": an.memory.total_cells, "cells_beta": int(an.memory.cells_beta.sum()),
                   "cells_y": int(an.memory.cells_y.sum()),
                   "per_node": [int(v) for v in an.memory.cells_beta + an.memory.cells_y],
                   "link_elements": int(an.memory.link_elements),
                   "sense_elements": int(an.memory.sense_elements)},
        "causality": {"ok": bool(caus.ok), "n_loops": int(caus.n_loops), "n_unavailable": int(caus.n_unavailable)},
        "realization": {"steps": int(an.realization.steps), "max_error": num(an.realization.max_error),
                        **{f"error_{f}": num(getattr(an.realization, f"error_{f}")) for f in "RMNL"}},
        "health": {"spectral_radius": num(health.spectral_radius), "lower": num(health.bounds[0]),
                   "upper": num(health.bounds[1]), "exact": health.exact, "stable": health.stable,
                   "note": health.note},
    }
    return json.loads(json.dumps(out, sort_keys=True))


def outfb_graph_report_dict(graph: SignalGraph) -> dict:
    """The JSON report of an output-feedback graph on its own (a graph JSON read back: `check`, `view`), in
    outfb_report_dict's layout: what the graph alone decides (realized pathways, links, edge classes, memory,
    causality, health from the kept gains); what needs the maps (costs, allowed counts, the realization
    check, the synthesis) is null."""
    import json

    from mesocircuit.analysis.causality import check_causality
    from mesocircuit.analysis.report import json_number as num
    from mesocircuit.realizations.output_feedback import L_, M_, N_, R_, REALIZATION, measurement_of_graph

    plant, prov = graph.plant, graph.provenance
    C, sensor_node = measurement_of_graph(graph)
    g = REALIZATION.read_gains(graph)

    def realized(which):
        s = g.matrix == which
        return g.row[s], g.col[s]

    counts = _pathway_counts(realized(R_), realized(M_), realized(N_), realized(L_), plant.state_node,
                             plant.actuator_node, sensor_node)
    cls, mem, caus, health = classify_outfb(graph), outfb_memory(graph), check_causality(graph), REALIZATION.health(graph)
    ifp = counts["predictive"] + counts["communicative"]
    out = {
        "schema": OUTFB_REPORT_SCHEMA, "method": "sls-output-feedback",
        "plant": {"name": None, "nodes": int(plant.n_nodes), "states": int(plant.n_states),
                  "inputs": int(plant.n_inputs), "actuated_nodes": [int(v) for v in np.unique(plant.actuator_node)]},
        "measurement": {"sensors": int(C.shape[0]), "sensed": "C", "sensed_nodes": [int(v) for v in
                                                                                   np.unique(sensor_node)],
                        "C_nnz": int(C.nnz)},
        "problem": {"horizon": prov.horizon, "locality": prov.locality, "comm_speed": prov.comm_speed,
                    "act_delay": prov.act_delay, "sense_delay": prov.sense_delay, "fir": prov.fir},
        "cost": None, "synthesis": None, "realization": None,
        "compile": {"tol": prov.tol, "gains_kept": int(g.size), "gains_dropped": prov.gains_dropped,
                    "realization_error": num(prov.realization_error)},
        "graph": {"blocks": int(graph.n_blocks), "edges": int(graph.n_edges)},
        "pathways": {"allowed": None, "realized": counts, "internal_feedback": int(ifp),
                     "ifp_outnumber_forward": bool(ifp > counts["forward"]),
                     "links": {"beta": int(cls.beta_links), "y": int(cls.sensor_sharing)}},
        "edges": {"by_class": {k.lower(): int(v) for k, v in cls.counts.items()}, "mismatch": int(cls.mismatch.size)},
        "memory": {"cells_total": mem.total_cells, "cells_beta": int(mem.cells_beta.sum()),
                   "cells_y": int(mem.cells_y.sum()), "per_node": [int(v) for v in mem.cells_beta + mem.cells_y],
                   "link_elements": int(mem.link_elements), "sense_elements": int(mem.sense_elements)},
        "causality": {"ok": bool(caus.ok), "n_loops": int(caus.n_loops), "n_unavailable": int(caus.n_unavailable)},
        "health": {"spectral_radius": num(health.spectral_radius), "lower": num(health.bounds[0]),
                   "upper": num(health.bounds[1]), "exact": health.exact, "stable": health.stable,
                   "note": health.note},
    }
    return json.loads(json.dumps(out, sort_keys=True))


def outfb_check_lines(graph: SignalGraph, data: dict, shown: str) -> list:
    """What `mesocircuit check` prints for an output-feedback graph JSON (`shown`: the file as the user named
    it), from its outfb_graph_report_dict `data`: what the graph alone decides."""
    pw, links, mem, cz, h = (data["pathways"]["realized"], data["pathways"]["links"], data["memory"],
                             data["causality"], data["health"])
    lines = [f"mesocircuit check: {shown} ({graph.n_blocks} blocks, {graph.n_edges} edges, "
             f"output feedback, {data['measurement']['sensors']} sensors)"]
    lines.append(f"  pathways   forward {pw['forward']}, predictive IFP {pw['predictive']}, communicative IFP "
                 f"{pw['communicative']}, sensor sharing {pw['sensor_sharing']} (realized)")
    lines.append(f"  links      {links['beta']} carry beta (communicative IFP), {links['y']} carry y (sensor sharing)")
    lines.append(f"  memory     {mem['cells_total'] + mem['link_elements']} elements ({mem['cells_total']} cells: "
                 f"{mem['cells_beta']} beta, {mem['cells_y']} y; {mem['link_elements']} in links)")
    lines.append(f"  causality  {'ok' if cz['ok'] else 'VIOLATED'} ({cz['n_loops']} algebraic loops, {cz['n_unavailable']} "
                 f"early reads)")
    verdict = {True: "internally stable", False: "NOT internally stable", None: "undecided"}[h["stable"]]
    from mesocircuit.analysis.health import radius_text

    rho = radius_text(h["spectral_radius"], h.get("lower"), h.get("upper"), h.get("exact", True))
    lines.append(f"  health     implemented-loop spectral radius {rho} ({verdict})")
    return lines


def outfb_html_rows(data: dict) -> list:
    """The notebook's table rows (Result._repr_html_) of outfb_report_dict's JSON report: its own pathway names."""
    from mesocircuit.core.display import short_nodes as _nodes, short_number as _g   # as the notebook formats them

    pw = data["pathways"]
    rows = [("pathways (allowed / realized)",)]
    for key, label in (("forward", "forward"), ("predictive", "predictive IFP"),
                       ("communicative", "communicative IFP"), ("sensor_sharing", "sensor-sharing links")):
        rows.append((label, f"{pw['allowed'][key]} / {pw['realized'][key]}"))
    mem = data["memory"]
    rows += [("memory",), ("total elements", mem["cells_total"] + mem["link_elements"]),
             ("cells at nodes", mem["cells_total"]), ("in links", mem["link_elements"]),
             ("per node", _nodes(mem["per_node"], 16))]
    rows += [("causality",), ("ok", data["causality"]["ok"])]
    re_ = data["realization"]
    rows += [("realization",), ("max error", _g(re_["max_error"], ".1e")), ("steps", re_["steps"])]
    return rows


# this realization's passes, as the consumers ask them (realizations/base.py hook_for): the run's analysis, the
# text and JSON reports of a compiled controller, the report and the check lines of a graph on its own
def _register() -> None:
    from mesocircuit.core.methods import Realization
    from mesocircuit.realizations.base import register_hook

    for consumer, function in (("analysis.analyze", analyze_outfb), ("analysis.report_text", outfb_report),
                               ("analysis.report_dict", outfb_report_dict),
                               ("analysis.graph_report_dict", outfb_graph_report_dict),
                               ("analysis.check_lines", outfb_check_lines), ("analysis.html_rows", outfb_html_rows)):
        register_hook(Realization.OUTPUT_FEEDBACK, consumer, function)


_register()
