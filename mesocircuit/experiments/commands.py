"""Command line of the experiments: `mesocircuit ablate` and `mesocircuit sweep` (argument parsing
and printing only; the work is in ablation.py and sweep.py). cli_parser.py registers these subcommands,
cli_commands.py runs them."""

from __future__ import annotations

import json
from pathlib import Path

from mesocircuit.core.display import display_path
from mesocircuit.core.errors import InputError
from mesocircuit.io.outputs import check_outputs

__all__ = ["add_parsers", "COMMANDS"]


def add_parsers(sub, add_problem_flags) -> None:
    a = sub.add_parser("ablate", help="remove pathways one at a time: stability and H2 cost of each ablation")
    add_problem_flags(a, "ablate")  # the plant, problem and compile keys, and --realization
    a.add_argument("--json", help="write the ablation results as JSON here")
    a.add_argument("--figure", help="draw the ablation figure (PNG and SVG) into this folder")
    a.add_argument("--groups", default="classes,nodes,links",
                   help="which ablations: a comma list of classes, nodes, links (default: all three)")
    s = sub.add_parser("sweep", help="run the spec over a grid of values; one row per point")
    add_problem_flags(s, "figures")
    s.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a spec key and its values (repeat for a cartesian product); lists in brackets, "
                        "e.g. actuated=[0,4],even")
    s.add_argument("--csv", help="write the rows as CSV here")
    s.add_argument("--json", help="write the rows as JSON here")
    s.add_argument("--figure", help="draw plots into this folder (see --plot)")
    s.add_argument("--plot", action="append", default=[], metavar="X:Y",
                   help="columns to plot against each other (default: the first varied key against "
                        "communicative_ifp and normalized)")
    s.add_argument("--workers", type=int, default=None, help="parallel points (joblib; default: all cores)")
    s.add_argument("--max-points", dest="max_points", type=int, default=None, metavar="N",
                   help="run up to N points (default: refuse a sweep of more than 1000; each point is a whole "
                        "synthesis and compile)")


def _spec_from_args(args):
    from mesocircuit.spec.flags import spec_from_args

    return spec_from_args(args, "ablate" if args.command == "ablate" else "figures", args.spec)


def _figure_payloads(figures: dict, folder, dpi: int = 150) -> dict:
    """name -> Figure as {folder/name.png, folder/name.svg: bytes}, rendered in memory, so that they
    are written with the run's other outputs as one unit."""
    from mesocircuit.figures.render import render as _render

    folder = Path(folder)
    return {folder / f"{name}.{fmt}": _render(fig, fmt, dpi) for name, fig in figures.items() for fmt in ("png", "svg")}


def _check_figure_folder(folder, flag: str) -> None:
    """Refuse, before any work, a figure folder that is a file or cannot be created."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{flag} {display_path(folder)} is a file, not a folder; give a folder for the figures")
    parent = next((p for p in (folder, *folder.parents) if p.exists()), Path("."))
    if not parent.is_dir():
        raise InputError(f"{flag} {display_path(folder)}: {display_path(parent)} is not a folder")


def _write_unit(payloads: dict, folders) -> None:
    """Create the figure folders, write every payload as one unit; on failure remove the folders this
    call created (nothing is left behind)."""
    from mesocircuit.io.outputs import write_all

    created = []
    for folder in folders:
        folder = Path(folder)
        missing = [p for p in (folder, *folder.parents) if not p.exists()]
        folder.mkdir(parents=True, exist_ok=True)
        created += missing  # deepest first
    try:
        write_all(payloads)
    except BaseException:
        for folder in created:
            try:
                folder.rmdir()
            except OSError:
                break
        raise


def _cmd_ablate(args) -> int:
    from mesocircuit.experiments.ablation import ablate
    from mesocircuit.experiments.ablation_size import check_ablation_size
    from mesocircuit.io.outputs import run_inputs

    spec = _spec_from_args(args)
    if args.json:
        check_outputs({"json": Path(args.json)}, inputs=run_inputs(spec))
    if args.figure:
        _check_figure_folder(args.figure, "--figure")
    groups = tuple(g.strip() for g in args.groups.split(",") if g.strip())
    from mesocircuit.spec.controller import compile_spec
    from mesocircuit.core.methods import Method
    from mesocircuit.core.progress import Stages

    if spec.problem.method != Method.SLS:
        ablate(spec, groups=groups)  # refuses it, with the reason (only SLS has internal feedback pathways)
    # the ablation's own memory (dense frequency samples), refused before any synthesis
    check_ablation_size(spec.plant.n_states, spec.plant.n_inputs, spec.problem.T)
    names = ["size check", "synthesis", "compile", "ablations"] + (["figure"] if args.figure else [])
    with Stages(names, quiet=spec.settings.quiet, prefix="ablate") as stages:
        built = compile_spec(spec, stages=stages)
        stages.start(f"ablations ({', '.join(groups)})")
        result = ablate(built.compiled, groups=groups, maps=built.maps, spec=spec)
        payloads = {}
        if args.json:
            payloads[Path(args.json)] = (json.dumps(result.to_dict(), indent=1, sort_keys=True) + "\n").encode()
        if args.figure:
            from mesocircuit.experiments.plots import draw_ablation  # matplotlib: only when a figure is asked for

            stages.start("figure")
            payloads.update(_figure_payloads({"ablation": draw_ablation(result)}, args.figure))
    _write_unit(payloads, [args.figure] if args.figure else [])
    print(format_ablation(result))
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    return 0


def format_ablation(result) -> str:
    designed = getattr(result.maps, "h2_cost", None)
    lines = [f"mesocircuit ablate: intact implementation H2 {result.intact_h2:.4f} (plant + graph in closed loop, "
             f"{result.horizon} steps: the infinite horizon to 1e-10), spectral radius "
             f"{result.intact_radius_text} ({result.seconds:.2f} s)"]
    if designed is not None:
        lines.append(f"  designed maps H2 {designed:.4f} (R, M over k = 0..T, what 'compile' reports as H2; the "
                     f"implemented loop also runs the truncated tail after T)")
    lines.append(f"  spectral radius by {result.radius_method}")
    for name, entries in (("classes", result.classes), ("nodes", result.nodes), ("links", result.links)):
        if not entries:
            continue
        unstable = [e for e in entries if not e.stable]
        lines.append(f"  {name}: {len(entries)} ablations, {len(unstable)} unstable")
        shown = entries if len(entries) <= 12 else sorted(entries, key=_severity)[:8]
        for e in shown:
            lines.append(f"    {_verdict(e):<28} {e.removed}")
        if len(shown) < len(entries):
            lines.append(f"    ... {len(entries) - len(shown)} more (the costliest are shown; --json has all)")
    return "\n".join(lines)


def _severity(e):
    return (e.stable, -(e.cost_ratio or 0.0))


def _verdict(e) -> str:
    if not e.stable:
        return f"UNSTABLE (rho {e.spectral_radius:.4f})"
    return f"cost x{e.cost_ratio:.6f} (rho {e.spectral_radius:.3f})"


def _cmd_sweep(args) -> int:
    from mesocircuit.experiments.sweeps import parse_vary, rows_to_csv, rows_to_json, sweep
    from mesocircuit.io.outputs import run_inputs

    spec = _spec_from_args(args)
    if not args.vary:
        raise InputError("sweep needs at least one --vary KEY=V1,V2,... (e.g. --vary actuated=all,even)")
    grid = parse_vary(args.vary)
    outputs = {k: Path(getattr(args, k)) for k in ("csv", "json") if getattr(args, k)}
    check_outputs(outputs, inputs=run_inputs(spec))
    if args.figure:
        _check_figure_folder(args.figure, "--figure")
    plots = [_plot_pair(p) for p in args.plot]
    from mesocircuit.experiments.sweeps import MAX_SWEEP_POINTS

    result = sweep(spec, grid, workers=args.workers, progress=not spec.settings.quiet,
                   max_points=MAX_SWEEP_POINTS if args.max_points is None else args.max_points)
    payloads = {}
    if "csv" in outputs:
        payloads[outputs["csv"]] = rows_to_csv(result.rows, result.keys)
    if "json" in outputs:
        payloads[outputs["json"]] = rows_to_json(result.rows)
    if args.figure:
        from mesocircuit.experiments.plots import draw_sweep  # matplotlib: only when figures are asked for

        figures = {}
        first = result.keys[0]
        for x, y in plots or [(first, "communicative_ifp"), (first, "normalized")]:
            for col in (x, y):
                if col not in result.rows[0]:
                    raise InputError(f"--plot column '{col}' is not a sweep column; columns: "
                                     f"{', '.join(result.rows[0])}")
            figures[f"sweep_{y}_vs_{x}"] = draw_sweep(result.rows, x, y)
        payloads.update(_figure_payloads(figures, args.figure))
    _write_unit(payloads, [args.figure] if args.figure else [])
    print(format_sweep(result))
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    return 0


def _plot_pair(text: str) -> tuple[str, str]:
    parts = text.split(":")
    if len(parts) != 2 or not all(p.strip() for p in parts):
        raise InputError(f"--plot '{text}' must name two columns as X:Y, e.g. --plot actuated:communicative_ifp")
    return parts[0].strip(), parts[1].strip()


def format_sweep(result) -> str:
    cols = list(result.keys) + ["feasible", "h2", "normalized", "forward", "predictive_ifp",
                                "communicative_ifp", "allowed_communicative_ifp", "memory_total"]
    # per-point seconds are in the CSV/JSON; the table holds only what the same spec always gives
    table = [[_cell(row.get(c)) + ("*" if c == "normalized" and row.get("normalized_meaningful") is False else "")
              for c in cols] for row in result.rows]
    widths = [max(len(c), *(len(r[i]) for r in table)) for i, c in enumerate(cols)]
    lines = [f"mesocircuit sweep: {len(result.rows)} points, {sum(not r['feasible'] for r in result.rows)} "
             f"infeasible ({result.seconds:.1f} s)",
             "  " + "  ".join(c.rjust(w) for c, w in zip(cols, widths))]
    lines += ["  " + "  ".join(v.rjust(w) for v, w in zip(r, widths)) for r in table]
    for row in result.rows:
        if not row["feasible"]:
            point = ", ".join(f"{k}={row[k]}" for k in result.keys)
            reason = f": {row['reason']}" if row.get("reason") else ""
            lines.append(f"  infeasible at {point}: [{row['cause']}]{reason}")
    unstable = [row for row in result.rows if row.get("stable") is False]
    if unstable:
        from mesocircuit.experiments.stability import warning_block

        points = "; ".join(", ".join(f"{k}={row[k]}" for k in result.keys) for row in unstable[:8])
        more = f" and {len(unstable) - 8} more" if len(unstable) > 8 else ""
        lines.append(f"  WARNING    {len(unstable)} point(s) have an unstable implemented loop ({points}{more}): "
                     f"their normalized cost (marked *) is not meaningful (column normalized_meaningful)")
        if result.advice is not None:
            at = ", ".join(f"{k}={v}" for k, v in result.advice["point"].items())
            lines += warning_block(result.advice, head=f"             at {at}: ", indent="             ")
    return "\n".join(lines)


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


COMMANDS = {"ablate": _cmd_ablate, "sweep": _cmd_sweep}
