"""The report of a compiled output-feedback controller (conventions section 9): every pass of analysis/outfb.py,
causality and health run once (`analyze_outfb`), as text, as JSON, for a graph on its own (`check`, `view`) and
as notebook rows; registered as the output-feedback realization's analysis hooks (realizations/base.hook_for)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.health import radius_text
from mesocircuit.analysis.outfb import (OutfbClasses, OutfbMemory, OutfbPathways, OutfbRealizationReport,
                                        check_outfb_realization, classify_outfb, outfb_memory, outfb_pathways,
                                        pathway_counts)
from mesocircuit.analysis.pathways import ifp_ratio
from mesocircuit.analysis.report import pathway_table
from mesocircuit.core.display import json_number
from mesocircuit.core.methods import Realization
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.realizations.base import realization_of_graph, register_hook
from mesocircuit.realizations.output_feedback import REALIZATION, measurement_of_graph
from mesocircuit.realizations.output_feedback_loop import L_, M_, N_, R_

__all__ = ["OutfbAnalysis", "analyze_outfb", "outfb_report", "outfb_report_dict", "outfb_graph_report_dict",
           "OUTFB_REPORT_SCHEMA", "outfb_check_lines", "outfb_html_rows"]

OUTFB_REPORT_SCHEMA = "mesocircuit.outfb-report/1"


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

    graph, maps = compiled.graph, compiled.maps
    return OutfbAnalysis(check_outfb_realization(graph, maps), classify_outfb(graph), outfb_pathways(graph, maps),
                         outfb_memory(graph), check_causality(graph), realization_of_graph(graph).health(graph))


def outfb_report(compiled, analysis: OutfbAnalysis | None = None, warning: list | None = None) -> str:
    """The text report of a compiled output-feedback controller (every pass above, causality, health); its
    pathway counts in the state-feedback report's table (analysis/report.pathway_table); `warning`: the lines
    of an unstable loop's WARNING block (its normalized cost is then marked)."""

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

    from mesocircuit.core.display import json_number as num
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

    from mesocircuit.core.display import json_number as num

    plant, prov = graph.plant, graph.provenance
    C, sensor_node = measurement_of_graph(graph)
    g = REALIZATION.read_gains(graph)

    def realized(which):
        s = g.matrix == which
        return g.row[s], g.col[s]

    counts = pathway_counts(realized(R_), realized(M_), realized(N_), realized(L_), plant.state_node,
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

    for consumer, function in (("analysis.analyze", analyze_outfb), ("analysis.report_text", outfb_report),
                               ("analysis.report_dict", outfb_report_dict),
                               ("analysis.graph_report_dict", outfb_graph_report_dict),
                               ("analysis.check_lines", outfb_check_lines), ("analysis.html_rows", outfb_html_rows)):
        register_hook(Realization.OUTPUT_FEEDBACK, consumer, function)


_register()
