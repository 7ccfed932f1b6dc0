"""The command line's text report of a run (`mesocircuit compile`, `demo`) and the lines other commands
print from it (problem, health, causality); messages made safe for a terminal (printable)."""

from __future__ import annotations

from mesocircuit.core.display import display_path  # one escaping rule for every name printed
from mesocircuit.core.methods import Method

__all__ = ["format_report", "refine_line", "implemented_line", "problem_line", "health_lines", "causality_lines",
           "printable", "fmt_number", "CAUSALITY_PRINT_LIMIT"]

CAUSALITY_PRINT_LIMIT = 10  # violations printed; the JSON lists all


def printable(text: str) -> str:
    """A message for the terminal: every non-printable character but the newlines the message's own
    lines are joined by (a terminal escape from a file name inside it) escaped as display_path escapes
    names; names themselves are escaped where a message quotes them."""
    return "".join(c if c.isprintable() or c == "\n" else display_path(c) for c in str(text))


def fmt_number(v, spec=".4f"):
    """`v` formatted by `spec`, "n/a" for None."""
    return "n/a" if v is None else format(v, spec)


def refine_line(ref: dict) -> str:
    """The report's line for a refined controller (synthesis/refine.py)."""
    rho = "n/a" if ref["internal_radius"] is None else f"{ref['internal_radius']:.4f}"
    return (f"  refine     controller of order Tc = {ref['order']} for the synthesized loop (T = {ref['target_horizon']}, "
            f"normalized {fmt_number(ref['target_normalized'])}): {ref['objective']} {ref['objective_value']:.6g}, "
            f"equation error {ref['equation_error']:.2e}, largest miss {ref['max_miss']:.2e} over "
            f"{ref['steps_compared']} steps, loop rho {rho}")


def format_report(result) -> str:
    """The text report of a run (a realization that writes its own, output feedback, gives Result.text)."""
    if getattr(result, "text", None) is not None:
        return result.text
    from mesocircuit.analysis.pathways import PATHWAYS
    from mesocircuit.analysis.report import pathway_table, realization_reference

    r = result.report
    pl, pr, syn, cmp_ = r["plant"], r["problem"], r["synthesis"], r["compile"]
    lines = [
        f"mesocircuit report: {printable(pl['name'])} ({pl['nodes']} nodes, {pl['states']} states, {pl['inputs']} actuators "
        f"at nodes {_short(pl['actuated_nodes'])}; 0-based)",
        *([f"  plant      discretized: {printable(pl['discretization']['note'])}"] if pl.get("discretization") else []),
        f"  problem    {problem_line(pr)}",
        f"  cost       {_objective_cost(r['cost'])}H2 {fmt_number(r['cost']['h2'])}   LQR {fmt_number(r['cost']['lqr'])}   "
        f"normalized {fmt_number(r['cost']['normalized'])}"
        + ("   (NOT MEANINGFUL: the implemented loop is unstable; see the WARNING below)"
           if r["cost"].get("normalized_meaningful") is False else "   (designed maps R, M over k = 0..T)"
           if "refine" not in r else "   (the refined controller's loop with the plant, infinite horizon)"),
        implemented_line(r["cost"]),
        f"  synthesis  {result.maps.solver} ({result.maps.backend}) in {result.maps.solve_time:.2f} s; feasibility residual "
        f"{fmt_number(syn['feasibility_residual'], '.1e')}"
        + ("" if syn["truncation_residual"] is None else f"; truncation residual ||Delta_T||_F = "
                                                        f"{syn['truncation_residual']:.2e}"),
    ]
    if "refine" in r:
        lines.append(refine_line(r["refine"]))
    status = syn.get("status")
    if status not in (None, "optimal") and not any(str(status) in note for note in syn["notes"]):
        lines.append(f"             note: solver status {status}: the solver stopped short of its accuracy "
                     f"targets; the residuals above say how far the maps are from feasible")
    for note in syn["notes"]:
        lines.append(f"             note: {printable(note)}")
    pw = r["pathways"]
    allowed = pw["allowed"] or {}
    sharing, ra = pw.get("sensor_sharing", {}), pw["ratio"]
    lines += pathway_table(*((allowed.get(key), pw["realized"][key]) for key in PATHWAYS),
                           (sharing.get("allowed"), sharing.get("realized")), (ra.get("allowed"), ra.get("realized")))
    mem = r["memory"]
    lines.append(f"  memory     {mem['total']} elements: {mem['cells_total']} cells at nodes + "
                 f"{mem['link_elements']} in links; per node {_short(mem['per_node'])}")
    lines += causality_lines(r["causality"])
    re_ = r["realization"]
    lines.append(f"  realization  executing the graph reproduces {realization_reference('approx' in r)} up to T: "
                 f"max error "
                 f"{fmt_number(re_['max_error'], '.1e')}; tolerance {cmp_['tol']:g} dropped {cmp_['gains_dropped']} of "
                 f"{cmp_['gains_kept'] + cmp_['gains_dropped']} gains (their price, the maps' change computed without "
                 f"executing: {fmt_number(cmp_['realization_error'], '.1e')})")
    if re_.get("warning"):
        lines.append(f"  WARNING    {re_['warning']}")
    lines += health_lines(r["health"])
    g = r["graph"]
    lines.append("  graph      blocks " + ", ".join(f"{k.lower()} {v}" for k, v in g["blocks"].items() if v))
    lines.append("             edges  " + ", ".join(f"{k.lower()} {v}" for k, v in g["edges"].items()))
    return "\n".join(lines)


def _objective_cost(cost: dict) -> str:
    """An H-inf / L1 / mixed design's own cost, ahead of its H2 (empty for an H2 design)."""
    from mesocircuit.synthesis.objectives import OBJECTIVE_TITLES

    return f"{OBJECTIVE_TITLES[cost['objective']]} {fmt_number(cost['value'])}   " if cost.get("objective") else ""


def implemented_line(cost: dict) -> str:
    """The implemented loop's H2 (plant + compiled graph, infinite horizon: what `ablate` calls the
    intact cost), beside the designed maps' H2 over k = 0..T; or why it was not computed."""
    value = cost.get("implemented_h2")
    if value is None:
        return f"             implemented loop H2 n/a ({cost.get('implemented_note') or 'not computed'})"
    ratio = f", {value / cost['h2']:.6f} x designed" if cost.get("h2") else ""
    return f"             implemented loop H2 {value:.4f} (plant + graph, infinite horizon{ratio})"


def problem_line(pr: dict) -> str:
    """The problem's parameters, only those its method uses (LQR: none of d, c, a, FIR)."""
    if pr["method"] == Method.LQR:
        return f"lqr (infinite horizon; R, M listed up to T = {pr['horizon']})"
    loc = "none" if pr["locality"] is None else pr["locality"]
    c = "inf" if pr["comm_speed"] is None else f"{pr['comm_speed']:g}"
    parts = [pr["method"], f"T = {pr['horizon']}", f"d = {loc}", f"c = {c}", f"a = {pr['act_delay']}"]
    if pr.get("locality_graph") == "directed":   # hops along the plant's couplings (default: the topology)
        parts[2] += " (directed)"
    if pr.get("sense_delay"):
        parts.append(f"s = {pr['sense_delay']}")
    parts.append("FIR" if pr["fir"] else "truncated")
    if pr.get("realization"):   # shown only when not the method's default (patch)
        parts.append(f"realization {pr['realization']}")
    if pr["method"] == Method.MDESIGN:
        parts.append("causal" if pr.get("causal") else "strictly causal")
    return ", ".join(parts)


def health_lines(h: dict) -> list:
    """Spectral radius of the implemented loop, the verdict and how it was computed."""
    if h["spectral_radius"] is None:
        return [f"  health     implementation closed-loop spectral radius not computed ({h['note']})"]
    from mesocircuit.analysis.health import radius_text

    value = radius_text(h["spectral_radius"], h.get("lower"), h.get("upper"), h.get("exact", True))
    verdict = {True: "internally stable", False: "UNSTABLE", None: "undecided"}[h["stable"]]
    lines = [f"  health     implementation closed-loop spectral radius {value} ({verdict})",
             f"             method: {h['note']}"]
    if h["warning"]:
        from mesocircuit.experiments.stability import warning_block

        lines += warning_block(h)
    return lines


def causality_lines(cz: dict, limit: int = CAUSALITY_PRINT_LIMIT) -> list:
    """The causality header (every kind of violation counted) and at most `limit` violations; the
    JSON report lists all of them."""
    if cz["ok"]:
        return ["  causality  ok: no algebraic loop, every gain reads a lag its link delivers"]
    lines = [f"  causality  VIOLATED ({cz['n_loops']} algebraic loop(s), {cz['n_unavailable']} unavailable "
             f"read(s), {cz['n_lag_mismatch']} lag mismatch(es))"]
    lines += [f"    - {v}" for v in cz["violations"][:limit]]
    more = cz["n_loops"] + cz["n_unavailable"] + cz["n_lag_mismatch"] - min(limit, len(cz["violations"]))
    if more > 0:
        lines.append(f"    ... and {more} more (all of them in the JSON report: --json)")
    return lines


def _short(values, limit=12) -> str:
    from mesocircuit.analysis.report import short_list

    return f"[{short_list(values, limit)}]"
