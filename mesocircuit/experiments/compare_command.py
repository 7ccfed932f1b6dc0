"""Command line of `mesocircuit compare` (argument parsing, the output files and printing only; the
work is in compare.py). cli_parser.py registers it, cli_commands.py runs it."""

from __future__ import annotations

from pathlib import Path

from mesocircuit.core.errors import InputError

__all__ = ["add_parser", "cmd_compare"]


def add_parser(sub, add_problem_flags) -> None:
    """Add `compare` to the subcommands `sub`, with the problem flags `add_problem_flags` adds."""
    c = sub.add_parser("compare", help="every realization of one design side by side: pathways, memory, "
                                       "communication, stability and cost (--feedback output adds the "
                                       "output-feedback circuit of the same plant)")
    add_problem_flags(c, "compare")
    c.add_argument("--json", help="write the comparison as JSON here (schema mesocircuit.compare/1)")
    c.add_argument("--csv", help="write the rows as CSV here")
    c.add_argument("--figure", help="draw grouped bars (memory and communication per realization) to this "
                                    "file (.png, .svg or .pdf)")


def cmd_compare(args) -> int:
    """Run `mesocircuit compare`: check the outputs, compare, write them as one set, print the table."""
    from mesocircuit.io.atomic import atomic_write_all
    from mesocircuit.io.output_paths import check_output_path, refuse_inputs
    from mesocircuit.core.display import display_path
    from mesocircuit.io.outputs import run_inputs
    from mesocircuit.spec.flags import spec_from_args

    spec = spec_from_args(args, "compare", args.spec)
    outputs = {flag: Path(getattr(args, flag)) for flag in ("json", "csv", "figure") if getattr(args, flag)}
    for flag, path in outputs.items():
        check_output_path(path, what=f"--{flag}")
    if "figure" in outputs and outputs["figure"].suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"--figure {display_path(outputs['figure'])}: give a .png, .svg or .pdf file")
    if len({p.resolve() for p in outputs.values()}) != len(outputs):
        raise InputError("--json, --csv and --figure must name different files")
    refuse_inputs({f"--{k}": p for k, p in outputs.items()}, run_inputs(spec))
    from mesocircuit.experiments.compare import compare

    result = compare(spec)
    payloads = {}
    if "json" in outputs:
        payloads[outputs["json"]] = result.to_json().encode()
    if "csv" in outputs:
        payloads[outputs["csv"]] = result.to_csv().encode()
    if "figure" in outputs:
        from mesocircuit.figures.render import render as _render

        payloads[outputs["figure"]] = _render(result.figure(), outputs["figure"].suffix.lower()[1:], 150)
    atomic_write_all(payloads)
    print(result.table())
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    return 0
