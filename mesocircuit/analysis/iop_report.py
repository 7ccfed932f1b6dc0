"""The reports of an IOP controller (analysis/iop.py's passes): the text report, the JSON report of a compiled
controller (`compile --feedback output --parametrization iop --json`), the JSON report and the `check` lines of
an IOP graph on its own, the notebook's rows; registered as the IOP realization's consumer hooks
(realizations/base.register_hook), as analysis/outfb.py registers output feedback's."""

from __future__ import annotations

import json

import numpy as np

from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.health import radius_text
from mesocircuit.analysis.iop import (IOP_REPORT_SCHEMA, IOPAnalysis, analyze_iop, classify_iop, iop_counts,
                                      iop_memory)
from mesocircuit.analysis.pathways import ifp_ratio
from mesocircuit.analysis.report import pathway_table
from mesocircuit.core.display import json_number as num, short_nodes, short_number
from mesocircuit.core.methods import Realization
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.realizations.base import register_hook
from mesocircuit.realizations.iop import REALIZATION, Y_, Z_
from mesocircuit.realizations.output_feedback import measurement_of_graph

__all__ = ["iop_report", "iop_report_dict", "iop_graph_report_dict", "iop_check_lines", "iop_html_rows"]


def _health_dict(health) -> dict:
    return {"spectral_radius": num(health.spectral_radius), "lower": num(health.bounds[0]),
            "upper": num(health.bounds[1]), "exact": health.exact, "stable": health.stable, "note": health.note}


def _memory_dict(mem) -> dict:
    return {"cells_total": mem.total_cells, "cells_y": int(mem.cells_y.sum()), "cells_u": int(mem.cells_u.sum()),
            "per_node": [int(v) for v in mem.cells_y + mem.cells_u], "link_elements": int(mem.link_elements)}


def _pathways_dict(allowed, realized, cls) -> dict:
    ifp = realized["predictive"] + realized["communicative"]
    return {"allowed": None if allowed is None else dict(allowed), "realized": dict(realized),
            "internal_feedback": int(ifp), "ifp_outnumber_forward": bool(ifp > realized["forward"]),
            "links": {"u": int(cls.u_links), "y": int(cls.sensor_sharing)}}


def iop_report_dict(compiled, analysis: IOPAnalysis | None = None) -> dict:
    """The JSON report of a compiled IOP controller, in the output-feedback report's layout (plant, measurement,
    problem, cost, synthesis, compile, graph, pathways, edges, memory, causality, realization, health) with the
    IOP's own: the plant taps the design saw and the norm of the first one dropped. Deterministic."""
    graph, maps = compiled.graph, compiled.maps
    plant, meas, prob = maps.plant, maps.measurement, maps.problem
    an = analyze_iop(compiled) if analysis is None else analysis
    out = {
        "schema": IOP_REPORT_SCHEMA, "method": "iop-output-feedback",
        "plant": {"name": plant.name, "nodes": int(plant.n_nodes), "states": int(plant.n_states),
                  "inputs": int(plant.n_inputs), "actuated_nodes": [int(v) for v in plant.actuated_nodes],
                  "open_loop_radius": num(maps.open_loop_radius)},
        "measurement": {"sensors": int(meas.n_sensors), "sensed": meas.sensed or "custom",
                        "sensed_nodes": [int(v) for v in np.unique(meas.sensor_node)],
                        "sigma_w": float(meas.sigma_w), "sigma_v": float(meas.sigma_v), "C_nnz": int(meas.C.nnz)},
        "problem": {"horizon": int(prob.T), "locality": None if prob.locality is None else int(prob.locality),
                    "comm_speed": None, "act_delay": 0, "sense_delay": 0, "fir": True,   # FIR on the plant's taps
                    "parametrization": "iop", "taps": int(maps.taps)},
        "cost": {"h2": num(maps.h2_cost), "reference": None, "normalized": None,
                 "reference_note": "the IOP's objective (SLSpy's IOP_Obj_H2 on the truncated plant)"},
        "synthesis": {"solver": maps.solver, "status": "optimal", "residual": num(maps.residual),
                      "plant_tail": num(maps.tail)},
        "compile": {"tol": float(compiled.tol), "gains_kept": int(compiled.gains_kept),
                    "gains_dropped": int(compiled.gains_dropped), "realization_error": num(compiled.realization_error)},
        "graph": {"blocks": int(graph.n_blocks), "edges": int(graph.n_edges)},
        "pathways": _pathways_dict(an.pathways.allowed, an.pathways.realized, an.classes),
        "edges": {"by_class": {k.lower(): int(v) for k, v in an.classes.counts.items()},
                  "mismatch": int(an.classes.mismatch.size)},
        "memory": _memory_dict(an.memory),
        "causality": {"ok": bool(an.causality.ok), "n_loops": int(an.causality.n_loops),
                      "n_unavailable": int(an.causality.n_unavailable)},
        "realization": {"steps": int(an.realization.steps), "max_error": num(an.realization.max_error),
                        **{f"error_{f}": num(getattr(an.realization, f"error_{f}")) for f in "RMNL"}},
        "health": _health_dict(an.health),
    }
    return json.loads(json.dumps(out, sort_keys=True))


def iop_report(compiled, analysis: IOPAnalysis | None = None, warning: list | None = None) -> str:
    """The text report of a compiled IOP controller; its pathway counts in the state-feedback report's table."""
    graph, maps = compiled.graph, compiled.maps
    meas, prob = maps.measurement, maps.problem
    an = analyze_iop(compiled) if analysis is None else analysis
    real, cls, paths, mem, caus, health = (an.realization, an.classes, an.pathways, an.memory, an.causality,
                                           an.health)
    lines = [
        f"IOP output-feedback controller (input-output parametrization, u = Z^-1 Y y), {maps.plant.n_states} "
        f"states, {maps.plant.n_inputs} actuators, {meas.n_sensors} sensors (sensed {meas.sensed or 'custom'}), "
        f"sigma_w = {meas.sigma_w:g}, sigma_v = {meas.sigma_v:g}",
        f"  plant open-loop stable (rho(A) = {maps.open_loop_radius:.6g}); designed on {maps.taps} taps of "
        f"G = C (zI - A)^-1 B (first dropped tap norm {maps.tail:.3g})",
        f"  constraints: T = {maps.horizon}, locality d = {'none' if prob.locality is None else prob.locality}",
        f"  H2 cost {maps.h2_cost:.6f} (the IOP objective on the truncated plant)",
        f"  solver {maps.solver}, achievability residual {maps.residual:.2g}",
        f"  gains: {compiled.gains_kept} kept, {compiled.gains_dropped} dropped (tol {compiled.tol:g}); "
        f"blocks {graph.n_blocks}, edges {graph.n_edges}",
    ]
    both = (paths.allowed, paths.realized)
    ratio = tuple(num(ifp_ratio(c["forward"], c["predictive"], c["communicative"])) for c in both)
    lines += pathway_table(*(tuple(c[key] for c in both) for key in ("forward", "predictive", "communicative",
                                                                    "sensor_sharing")), ratio)
    lines.append("edges by class (derived from the wiring): " + ", ".join(f"{k.lower()} {v}" for k, v in
                                                                          cls.counts.items())
                 + f"; {cls.mismatch.size} differ from the compiler's intent")
    lines.append(f"  links: {cls.u_links} carry u (communicative IFP), {cls.sensor_sharing} carry y (sensor sharing)")
    lines.append(f"memory: {mem.total_cells} cells at nodes ({int(mem.cells_y.sum())} y, {int(mem.cells_u.sum())} u; "
                 f"max {int((mem.cells_y + mem.cells_u).max(initial=0))} at one node), {mem.link_elements} link "
                 f"delay elements")
    lines.append(f"causality: {'ok' if caus.ok else 'VIOLATED'} ({caus.n_loops} algebraic loops, "
                 f"{caus.n_unavailable} early reads)")
    lines.append(f"realization check (the graph with the real plant against the IOP maps; k <= T): max error "
                 f"{real.max_error:.2g} (R {real.error_R:.2g}, M {real.error_M:.2g}, N {real.error_N:.2g}, "
                 f"L {real.error_L:.2g}); nonzero only through the dropped plant taps")
    rho = radius_text(health.spectral_radius, *health.bounds, health.exact)
    verdict = {True: "internally stable", False: "NOT internally stable", None: "undecided"}[health.stable]
    lines.append(f"health: implemented-loop spectral radius {rho} ({verdict}); {health.note}")
    lines += list(warning or ())
    return "\n".join(lines) + "\n"


def iop_graph_report_dict(graph: SignalGraph) -> dict:
    """The JSON report of an IOP graph on its own (`check`, `view`): what the graph alone decides."""
    plant, prov = graph.plant, graph.provenance
    C, sensor_node = measurement_of_graph(graph)
    g = REALIZATION.read_gains(graph)
    counts = iop_counts(*((g.row[g.matrix == w], g.col[g.matrix == w]) for w in (Y_, Z_)), plant.actuator_node,
                     sensor_node)
    cls, mem, caus, health = classify_iop(graph), iop_memory(graph), check_causality(graph), REALIZATION.health(graph)
    out = {
        "schema": IOP_REPORT_SCHEMA, "method": "iop-output-feedback",
        "plant": {"name": None, "nodes": int(plant.n_nodes), "states": int(plant.n_states),
                  "inputs": int(plant.n_inputs), "actuated_nodes": [int(v) for v in np.unique(plant.actuator_node)]},
        "measurement": {"sensors": int(C.shape[0]), "sensed": "C",
                        "sensed_nodes": [int(v) for v in np.unique(sensor_node)], "C_nnz": int(C.nnz)},
        "problem": {"horizon": prov.horizon, "locality": prov.locality, "parametrization": "iop"},
        "cost": None, "synthesis": None, "realization": None,
        "compile": {"tol": prov.tol, "gains_kept": int(g.size), "gains_dropped": prov.gains_dropped,
                    "realization_error": num(prov.realization_error)},
        "graph": {"blocks": int(graph.n_blocks), "edges": int(graph.n_edges)},
        "pathways": _pathways_dict(None, counts, cls),
        "edges": {"by_class": {k.lower(): int(v) for k, v in cls.counts.items()}, "mismatch": int(cls.mismatch.size)},
        "memory": _memory_dict(mem),
        "causality": {"ok": bool(caus.ok), "n_loops": int(caus.n_loops), "n_unavailable": int(caus.n_unavailable)},
        "health": _health_dict(health),
    }
    return json.loads(json.dumps(out, sort_keys=True))


def iop_check_lines(graph: SignalGraph, data: dict, shown: str) -> list:
    """What `mesocircuit check` prints for an IOP graph JSON, from its iop_graph_report_dict `data`."""
    pw, links, mem, cz, h = (data["pathways"]["realized"], data["pathways"]["links"], data["memory"],
                             data["causality"], data["health"])
    verdict = {True: "internally stable", False: "NOT internally stable", None: "undecided"}[h["stable"]]
    rho = radius_text(h["spectral_radius"], h.get("lower"), h.get("upper"), h.get("exact", True))
    return [f"mesocircuit check: {shown} ({graph.n_blocks} blocks, {graph.n_edges} edges, IOP output feedback, "
            f"{data['measurement']['sensors']} sensors)",
            f"  pathways   forward {pw['forward']}, predictive IFP {pw['predictive']}, communicative IFP "
            f"{pw['communicative']}, sensor sharing {pw['sensor_sharing']} (realized)",
            f"  links      {links['u']} carry u (communicative IFP), {links['y']} carry y (sensor sharing)",
            f"  memory     {mem['cells_total'] + mem['link_elements']} elements ({mem['cells_total']} cells: "
            f"{mem['cells_y']} y, {mem['cells_u']} u; {mem['link_elements']} in links)",
            f"  causality  {'ok' if cz['ok'] else 'VIOLATED'} ({cz['n_loops']} algebraic loops, {cz['n_unavailable']} "
            f"early reads)",
            f"  health     implemented-loop spectral radius {rho} ({verdict})"]


def iop_html_rows(data: dict) -> list:
    """The notebook's table rows of iop_report_dict's JSON report."""
    pw = data["pathways"]
    rows = [("pathways (allowed / realized)",)]
    for key, label in (("forward", "forward"), ("predictive", "predictive IFP (Z on u)"),
                       ("communicative", "communicative IFP (u links)"), ("sensor_sharing", "sensor-sharing links")):
        rows.append((label, f"{pw['allowed'][key]} / {pw['realized'][key]}"))
    mem = data["memory"]
    rows += [("memory",), ("total elements", mem["cells_total"] + mem["link_elements"]),
             ("cells at nodes", mem["cells_total"]), ("per node", short_nodes(mem["per_node"], 16))]
    rows += [("causality",), ("ok", data["causality"]["ok"])]
    rows += [("realization",), ("max error", short_number(data["realization"]["max_error"], ".1e"))]
    return rows


def _register() -> None:
    for consumer, function in (("analysis.analyze", analyze_iop), ("analysis.report_text", iop_report),
                               ("analysis.report_dict", iop_report_dict),
                               ("analysis.graph_report_dict", iop_graph_report_dict),
                               ("analysis.check_lines", iop_check_lines), ("analysis.html_rows", iop_html_rows)):
        register_hook(Realization.IOP, consumer, function)


_register()
