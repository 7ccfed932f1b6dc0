"""The command line's parser: every subcommand and its flags, the exit codes its help lists, and
--version (the commands themselves: cli_commands.py; main: cli.py). Building it imports no
numerical library, so `mesocircuit --help` stays cheap."""

from __future__ import annotations

import argparse

__all__ = ["build_parser", "add_problem_flags", "add_codegen_parser", "package_version", "CommandParser",
           "CODEGEN_FLAGS", "EXIT_OK", "EXIT_OTHER", "EXIT_INPUT", "EXIT_INFEASIBLE", "EXIT_CAUSALITY",
           "EXIT_NUMERICAL", "EXIT_CODES_HELP", "DEBUG_HELP", "QUIET_HELP"]

EXIT_OK, EXIT_OTHER, EXIT_INPUT, EXIT_INFEASIBLE, EXIT_CAUSALITY, EXIT_NUMERICAL = 0, 1, 2, 3, 4, 5
EXIT_CODES_HELP = ("exit codes: 0 ok, 1 anything else the program could not do, 2 bad input, 3 infeasible (the message "
                   "names the cause and relaxations checked feasible), 4 causality violation, 5 numerical failure "
                   "(float64 could neither solve the problem to its tolerance nor prove it infeasible; the message "
                   "lists relaxations checked to solve)")

DEBUG_HELP = "on an error, show the Python traceback instead of the one-line message"
QUIET_HELP = ("no progress output (a bar on a terminal, one line per stage on stderr otherwise); the report "
              "on stdout stays")


class CommandParser(argparse.ArgumentParser):
    """argparse's parser, with one-line errors (exit 2) and a did-you-mean for a subcommand's unknown flag."""

    def error(self, message):  # argparse's own exit code for bad flags is already 2
        # one line, like every other error (the full usage block is 15 lines; --help shows it)
        self.exit(EXIT_INPUT, f"mesocircuit: error: {message}; see '{self.prog} --help'\n")

    def parse_known_args(self, args=None, namespace=None):
        """As argparse's, but an unknown flag of a subcommand gets a did-you-mean from that
        subcommand's own flags (as the spec keys get one), e.g. --locallity -> --locality."""
        namespace, extras = super().parse_known_args(args, namespace)
        if extras and self._subparsers is not None and getattr(namespace, "command", None):
            choices = self._subparsers._group_actions[0].choices
            sub = choices.get(namespace.command)
            flags = [] if sub is None else [o for a in sub._actions for o in a.option_strings]
            hints = []
            for extra in extras:
                name = extra.split("=", 1)[0]
                if name.startswith("--"):
                    from difflib import get_close_matches

                    close = get_close_matches(name, flags, n=1, cutoff=0.75)
                    hints.append(f"{name} (did you mean {close[0]}?)" if close else name)
                else:
                    hints.append(extra)
            if any("did you mean" in h for h in hints):
                self.error(f"unrecognized arguments: {' '.join(hints)}")
        return namespace, extras


def add_problem_flags(p: argparse.ArgumentParser, command: str) -> None:
    """Add the spec argument, one flag per spec key `command` takes, and --debug to `p`."""
    from mesocircuit.spec.flags import add_spec_flags

    p.add_argument("spec", nargs="?", help="plant/problem spec file (TOML), or a shipped example's name such as "
                                           "paper_ring ('mesocircuit examples' lists them); flags override its values")
    add_spec_flags(p, command)  # one flag per spec key (mesocircuit/spec/schema.py)
    p.add_argument("--debug", action="store_true", help=DEBUG_HELP)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `mesocircuit`, every subcommand with its flags."""
    parser = CommandParser(prog="mesocircuit", description="Synthesize SLS controllers, compile them to signal-flow "
                                                     "graphs and report their internal feedback pathways.",
                     epilog=EXIT_CODES_HELP)
    parser.add_argument("--version", action=_VersionAction, help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=CommandParser)
    e = sub.add_parser("examples", help="list the example specs shipped with the package (every command takes "
                                        "them by name: 'mesocircuit compile paper_ring')")
    e.add_argument("--path", metavar="NAME", help="print the file path of this example (or shipped data file, "
                                                  "e.g. paper_ring_edges.csv) instead")
    c = sub.add_parser("compile", help="synthesize, compile, analyse and report one controller")
    add_problem_flags(c, "compile")
    c.add_argument("--node", type=int, help="draw only this node's mesocircuit (0-based)")
    c.add_argument("--equations", action="store_true",
                   help="print the controller equations of --node (or of every node, up to 16 nodes)")
    c.add_argument("--latex", action="store_true", help="with --equations: LaTeX instead of plain text")
    c.add_argument("--graph-json", dest="graph_json", help="write the compiled graph IR as JSON here "
                                                           "(re-check it later with 'mesocircuit check')")
    k = sub.add_parser("check", help="analyse a graph IR JSON file (e.g. one edited by hand)")
    k.add_argument("graph", help="graph JSON written by 'compile --graph-json', or a sharded graph folder written "
                                 "by 'compile --partitions P --graph-dir DIR'")
    k.add_argument("--json", help="write the analysis report as JSON here")
    k.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    v = sub.add_parser("view", help="write the interactive viewer (one offline HTML file) for a spec or a graph JSON")
    add_problem_flags(v, "view")
    v.add_argument("--out", required=True, help="the HTML file to write")
    v.add_argument("--node", type=int, help="write only this node's mesocircuit (.html, .svg or .dot; also of a sharded graph folder)")
    f = sub.add_parser("figures", help="draw the paper's figures from this program's own results")
    add_problem_flags(f, "figures")
    f.add_argument("--out", default="out/figures", help="output folder")
    f.add_argument("--impulse-node", dest="impulse_node", type=int, default=3,
                   help="node hit by the impulse (0-based)")
    add_codegen_parser(sub)
    from mesocircuit.experiments.commands import add_parsers as _add_experiment_parsers

    _add_experiment_parsers(sub, add_problem_flags)  # ablate, sweep (mesocircuit/experiments/commands.py)
    from mesocircuit.experiments.compare_command import add_parser as _add_compare_parser

    _add_compare_parser(sub, add_problem_flags)  # compare (mesocircuit/experiments/compare_command.py)
    from mesocircuit.experiments.simulate_command import add_parser as _add_simulate_parser

    _add_simulate_parser(sub, add_problem_flags)  # simulate (mesocircuit/experiments/simulate_command.py)
    d = sub.add_parser("demo", help="the paper's ring end to end: costs, report, drawings, figures")
    d.add_argument("--spec", help="spec file or a shipped example's name (default: paper_ring, the paper's ring, "
                                   "shipped in the package as mesocircuit/examples/paper_ring.toml)")
    d.add_argument("--out", default="out", help="output folder")
    d.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    d.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    return parser


class _VersionAction(argparse.Action):
    """--version: the installed distribution's version (importlib.metadata), else the package's own
    __version__ (a checkout on PYTHONPATH); looked up only when asked, so --help stays light."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"mesocircuit {package_version()}")
        parser.exit(EXIT_OK)


def package_version() -> str:
    """The version pip installed (importlib.metadata), falling back to mesocircuit.__version__."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("mesocircuit")
        except PackageNotFoundError:
            pass
    except ImportError:  # pragma: no cover
        pass
    import mesocircuit

    return mesocircuit.__version__


# codegen takes the plant/synthesis/compile flags (and --realization)
CODEGEN_FLAGS = "codegen"


def add_codegen_parser(sub) -> None:
    """Add `codegen` and its flags to the subcommands `sub`."""
    g = sub.add_parser("codegen", help="generate per-node C99 controllers, a closed-loop harness and a Makefile")
    add_problem_flags(g, CODEGEN_FLAGS)
    g.add_argument("--out", required=True, help="folder for the generated code (created if missing)")
    g.add_argument("--variant", choices=["auto", "per-node", "table"], default="auto",
                   help="one file per node, or one generic step over tables (auto: per-node up to 256 nodes)")
    g.add_argument("--float32", action="store_true",
                   help="single-precision controllers; builds and runs the harness to report the error it costs")
    g.add_argument("--graph", help="a sharded graph folder (compile --partitions P --graph-dir DIR): the table variant per part")
