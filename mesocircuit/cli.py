"""Command line: `mesocircuit compile | check | figures | demo | view | ablate | sweep | codegen | simulate | examples`.
Every spec argument takes a file or, where no such file exists, a shipped example by name
(`mesocircuit compile paper_ring`; `mesocircuit examples` lists them). Argument
parsing and printing only; the work happens in pipeline.py and the layers below. Exit codes: 0 ok, 2 bad input, 3 infeasible,
4 causality violation, 5 numerical failure (float64 could neither solve the problem to its tolerance nor prove it
infeasible; the message lists relaxations checked to solve), 1 anything else the program could not do (e.g. a renderer that fails); every error is
one message on stderr, with a traceback only under --debug. The parser is cli_parser.py's, the commands
cli_commands.py's, the text report cli_report.py's; this module runs them (main)."""

from __future__ import annotations

import errno
import sys

from mesocircuit.cli_parser import EXIT_INFEASIBLE, EXIT_INPUT, EXIT_NUMERICAL, EXIT_OK, EXIT_OTHER, build_parser
from mesocircuit.cli_report import printable
from mesocircuit.core.display import display_path  # one escaping rule for every name printed
from mesocircuit.core.errors import InfeasibleError, InputError, MesocircuitError, NumericalError, SolverError

__all__ = ["main"]


def _too_long(exc: OSError) -> str:
    name = display_path(str(exc.filename)) if exc.filename is not None else "a path"
    name = name if len(name) <= 120 else f"{name[:60]}...{name[-50:]}"
    return (f"cannot use {name}: the name or path is longer than the system takes ({exc.strerror}); give a "
            f"shorter path (fewer or shorter folder names, a file name under 255 bytes)")


def main(argv=None) -> int:
    """Run `mesocircuit` with `argv` (default: sys.argv[1:]); returns the exit code (module docstring)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: a bad flag (2) or --help (0); an exit code like every other path
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_INPUT)
    from mesocircuit.cli_commands import commands_by_name

    commands = commands_by_name()
    try:
        return commands[args.command](args)
    except KeyboardInterrupt:
        print("mesocircuit: interrupted; no output file was left half-written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, as other command-line tools do
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except (InputError, InfeasibleError, SolverError, MesocircuitError) as exc:
        if getattr(args, "debug", False):
            raise
        code = (EXIT_INPUT if isinstance(exc, InputError) else EXIT_NUMERICAL if isinstance(exc, NumericalError) else
                EXIT_INFEASIBLE if isinstance(exc, (InfeasibleError, SolverError)) else EXIT_OTHER)
        print(f"mesocircuit: error: {printable(exc)}", file=sys.stderr)
        return code
    except Exception as exc:  # noqa: BLE001 - a bug or an unguarded limit: still one message, no traceback
        if getattr(args, "debug", False):
            raise
        if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:   # a path the user gave (any command)
            print(f"mesocircuit: error: {_too_long(exc)}", file=sys.stderr)
            return EXIT_INPUT
        print(f"mesocircuit: internal error: {type(exc).__name__}: {printable(exc)}; this is a bug in mesocircuit, not in "
              f"your input as far as it can tell; rerun with --debug for the traceback and report it", file=sys.stderr)
        return EXIT_OTHER


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
