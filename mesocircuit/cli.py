"""Command line: `mesocircuit compile | check | figures | demo | view | ablate | sweep | codegen | simulate | examples`.
Every spec argument takes a file or, where no such file exists, a shipped example by name
(`mesocircuit compile paper_ring`; `mesocircuit examples` lists them). Argument
parsing and printing only; the work happens in pipeline.py and the layers below. Exit codes: 0 ok, 2 bad input, 3 infeasible,
4 causality violation, 5 numerical failure (float64 could neither solve the problem to its tolerance nor prove it
infeasible; the message lists relaxations checked to solve), 1 anything else the program could not do (e.g. a renderer that fails); every error is
one message on stderr, with a traceback only under --debug."""

from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path

from mesocircuit.core.display import display_path  # one escaping rule for every name printed
from mesocircuit.core.errors import InfeasibleError, InputError, MesocircuitError, NumericalError, SolverError
from mesocircuit.core.methods import Method
from mesocircuit.io.outputs import check_outputs as _check_outputs, write_all as _write_all

EXIT_OK, EXIT_OTHER, EXIT_INPUT, EXIT_INFEASIBLE, EXIT_CAUSALITY, EXIT_NUMERICAL = 0, 1, 2, 3, 4, 5
EXIT_CODES_HELP = ("exit codes: 0 ok, 1 anything else the program could not do, 2 bad input, 3 infeasible (the message "
                   "names the cause and relaxations checked feasible), 4 causality violation, 5 numerical failure "
                   "(float64 could neither solve the problem to its tolerance nor prove it infeasible; the message "
                   "lists relaxations checked to solve)")
EQUATIONS_ALL_LIMIT = 16  # --equations without --node prints every node up to this many
CAUSALITY_PRINT_LIMIT = 10  # violations printed; the JSON lists all

DEBUG_HELP = "on an error, show the Python traceback instead of the one-line message"
QUIET_HELP = ("no progress output (a bar on a terminal, one line per stage on stderr otherwise); the report "
              "on stdout stays")


class _Parser(argparse.ArgumentParser):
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


def _add_problem_flags(p: argparse.ArgumentParser, command: str) -> None:
    from mesocircuit.spec.flags import add_spec_flags

    p.add_argument("spec", nargs="?", help="plant/problem spec file (TOML), or a shipped example's name such as "
                                           "paper_ring ('mesocircuit examples' lists them); flags override its values")
    add_spec_flags(p, command)  # one flag per spec key (mesocircuit/spec/schema.py)
    p.add_argument("--debug", action="store_true", help=DEBUG_HELP)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mesocircuit", description="Synthesize SLS controllers, compile them to signal-flow "
                                                     "graphs and report their internal feedback pathways.",
                     epilog=EXIT_CODES_HELP)
    parser.add_argument("--version", action=_VersionAction, help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    e = sub.add_parser("examples", help="list the example specs shipped with the package (every command takes "
                                        "them by name: 'mesocircuit compile paper_ring')")
    e.add_argument("--path", metavar="NAME", help="print the file path of this example (or shipped data file, "
                                                  "e.g. paper_ring_edges.csv) instead")
    c = sub.add_parser("compile", help="synthesize, compile, analyse and report one controller")
    _add_problem_flags(c, "compile")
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
    _add_problem_flags(v, "view")
    v.add_argument("--out", required=True, help="the HTML file to write")
    v.add_argument("--node", type=int, help="write only this node's mesocircuit (.html, .svg or .dot; also of a sharded graph folder)")
    f = sub.add_parser("figures", help="draw the paper's figures from this program's own results")
    _add_problem_flags(f, "figures")
    f.add_argument("--out", default="out/figures", help="output folder")
    f.add_argument("--impulse-node", dest="impulse_node", type=int, default=3,
                   help="node hit by the impulse (0-based)")
    _add_codegen_parser(sub)
    from mesocircuit.experiments.commands import add_parsers as _add_experiment_parsers

    _add_experiment_parsers(sub, _add_problem_flags)  # ablate, sweep (mesocircuit/experiments/commands.py)
    from mesocircuit.experiments.compare import add_parser as _add_compare_parser

    _add_compare_parser(sub, _add_problem_flags)  # compare (mesocircuit/experiments/compare.py)
    from mesocircuit.experiments.simulate_command import add_parser as _add_simulate_parser

    _add_simulate_parser(sub, _add_problem_flags)  # simulate (mesocircuit/experiments/simulate_command.py)
    d = sub.add_parser("demo", help="the paper's ring end to end: costs, report, drawings, figures")
    d.add_argument("--spec", help="spec file or a shipped example's name (default: paper_ring, the paper's ring, "
                                   "shipped in the package as mesocircuit/examples/paper_ring.toml)")
    d.add_argument("--out", default="out", help="output folder")
    d.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    d.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    return parser


def _compile_outputs(args, spec, keys: tuple) -> tuple[dict, dict]:
    """The outputs a compile writes (the spec's [output] paths among `keys`, each overridden by its flag),
    checked before any work (none is an input of the run, none a device or link, the spec's own inside
    its real folder), and --node in range; with the folder each spec path must stay in, by path."""
    from mesocircuit.io.outputs import run_inputs, spec_folder_outputs

    outputs = {key: Path(v) for key, v in spec.outputs.items() if key in keys}
    labels = {key: f"output.{key} in the spec" for key in outputs}
    inside = spec_folder_outputs(spec, keys)
    for key in keys:
        if getattr(args, key, None):
            outputs[key] = Path(getattr(args, key))
            labels.pop(key, None)
            inside.pop(key, None)
    _check_outputs(outputs, labels, run_inputs(spec), inside)
    if args.node is not None and not 0 <= args.node < spec.plant.n_nodes:
        raise InputError(f"--node {args.node} is out of range: the plant has nodes 0..{spec.plant.n_nodes - 1} "
                         f"(0-based)")
    return outputs, {outputs[key]: folder for key, folder in inside.items()}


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


def _spec_from_args(args):
    from mesocircuit.spec.flags import spec_from_args

    return spec_from_args(args, args.command, args.spec)


# ------------------------------------------------------------------ output

def _printable(text: str) -> str:
    """A message for the terminal: every non-printable character but the newlines the message's own
    lines are joined by (a terminal escape from a file name inside it) escaped as display_path escapes
    names; names themselves are escaped where a message quotes them."""
    return "".join(c if c.isprintable() or c == "\n" else display_path(c) for c in str(text))


def _drawing_payloads(outputs: dict, dot) -> dict:
    """The bytes of the --dot and --svg outputs asked for, from one drawing."""
    out = {}
    if "dot" in outputs:
        out[outputs["dot"]] = dot.source.encode()
    if "svg" in outputs:
        out[outputs["svg"]] = _svg_bytes(dot)
    return out


def _svg_bytes(dot) -> bytes:
    from mesocircuit.graph.export_dot import svg_bytes

    return svg_bytes(dot)


def _dot_for(result, node):
    from mesocircuit.graph.export_dot import to_dot

    return to_dot(result.compiled.graph, node=node, edge_class=result.analysis.classification.edge_class)


# ------------------------------------------------------------------ printing

def _fmt(v, spec=".4f"):
    return "n/a" if v is None else format(v, spec)


def refine_line(ref: dict) -> str:
    """The report's line for a refined controller (synthesis/refine.py)."""
    rho = "n/a" if ref["internal_radius"] is None else f"{ref['internal_radius']:.4f}"
    return (f"  refine     controller of order Tc = {ref['order']} for the synthesized loop (T = {ref['target_horizon']}, "
            f"normalized {_fmt(ref['target_normalized'])}): {ref['objective']} {ref['objective_value']:.6g}, "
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
        f"mesocircuit report: {_printable(pl['name'])} ({pl['nodes']} nodes, {pl['states']} states, {pl['inputs']} actuators "
        f"at nodes {_short(pl['actuated_nodes'])}; 0-based)",
        *([f"  plant      discretized: {_printable(pl['discretization']['note'])}"] if pl.get("discretization") else []),
        f"  problem    {problem_line(pr)}",
        f"  cost       {_objective_cost(r['cost'])}H2 {_fmt(r['cost']['h2'])}   LQR {_fmt(r['cost']['lqr'])}   "
        f"normalized {_fmt(r['cost']['normalized'])}"
        + ("   (NOT MEANINGFUL: the implemented loop is unstable; see the WARNING below)"
           if r["cost"].get("normalized_meaningful") is False else "   (designed maps R, M over k = 0..T)"
           if "refine" not in r else "   (the refined controller's loop with the plant, infinite horizon)"),
        implemented_line(r["cost"]),
        f"  synthesis  {result.maps.solver} ({result.maps.backend}) in {result.maps.solve_time:.2f} s; feasibility residual "
        f"{_fmt(syn['feasibility_residual'], '.1e')}"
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
        lines.append(f"             note: {_printable(note)}")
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
                 f"{_fmt(re_['max_error'], '.1e')}; tolerance {cmp_['tol']:g} dropped {cmp_['gains_dropped']} of "
                 f"{cmp_['gains_kept'] + cmp_['gains_dropped']} gains (their price, the maps' change computed without "
                 f"executing: {_fmt(cmp_['realization_error'], '.1e')})")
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

    return f"{OBJECTIVE_TITLES[cost['objective']]} {_fmt(cost['value'])}   " if cost.get("objective") else ""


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


# ------------------------------------------------------------------ commands

def _cmd_compile(args) -> int:
    from mesocircuit.pipeline import maps_npz, report_json, run

    spec = _spec_from_args(args)
    if spec.values.get("compile.partitions") is not None:   # --partitions P: on Dask (mesocircuit/partition/)
        from mesocircuit.partition.command import cmd_partitioned, wants_partitions

        if wants_partitions(spec):
            return cmd_partitioned(args, spec)
    outputs, inside = _compile_outputs(args, spec, ("json", "dot", "svg", "maps", "graph_json", "html"))
    if args.equations and args.node is None and spec.plant.n_nodes > EQUATIONS_ALL_LIMIT:
        raise InputError(f"--equations for all {spec.plant.n_nodes} nodes would flood the terminal; "
                         f"pick one with --node I")
    result = run(spec)
    payloads = {}
    if "json" in outputs:
        payloads[outputs["json"]] = report_json(result)
    if "dot" in outputs or "svg" in outputs:
        dot = _dot_for(result, args.node)
        payloads.update(_drawing_payloads(outputs, dot))
    if "maps" in outputs:
        payloads[outputs["maps"]] = maps_npz(result.maps)
    if "graph_json" in outputs:
        from mesocircuit.graph.export_json import graph_to_json

        payloads[outputs["graph_json"]] = _json_bytes(graph_to_json(result.compiled.graph))
    if "html" in outputs:
        payloads[outputs["html"]] = _viewer_bytes(result)
    _write_all(payloads, inside)
    print(format_report(result), end="" if result.text is not None else "\n")
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    if args.equations:
        from mesocircuit.analysis import controller_equations

        graph = result.compiled.graph
        nodes = [args.node] if args.node is not None else range(graph.n_nodes)
        for node in nodes:
            eq = controller_equations(graph, node)
            print()
            print(eq.latex if args.latex else eq.text)
    return EXIT_OK if result.causality_ok else EXIT_CAUSALITY


def _json_bytes(obj) -> bytes:
    import json

    return (json.dumps(obj, sort_keys=True, indent=1) + "\n").encode()


def _cmd_check(args) -> int:
    from mesocircuit.analysis import analyze
    from mesocircuit.graph.export_json import read_graph_json
    from mesocircuit.realizations.base import hook_for

    if (Path(args.graph) / "manifest.json").is_file():   # a sharded graph folder (compile --partitions P --graph-dir DIR)
        from mesocircuit.partition.command import cmd_check_dir

        return cmd_check_dir(args)
    if args.json:
        _check_outputs({"json": Path(args.json)}, inputs={"graph JSON": Path(args.graph)})
    from mesocircuit.io.filekind import not_a_graph

    what = not_a_graph(Path(args.graph))
    if what:
        todo = ("compile it first ('mesocircuit compile SPEC --graph-json g.json') and check g.json"
                if what.startswith("a spec") else "pass the graph JSON that 'mesocircuit compile ... --graph-json "
                                                  "FILE' writes")
        raise InputError(f"{display_path(args.graph)} is {what}, not a graph; {todo}")
    graph = read_graph_json(args.graph)
    own = hook_for(graph, "analysis.graph_report_dict")
    if own is not None:   # a realization with its own passes (output feedback): what the graph alone decides
        data = own(graph)
        if args.json:
            _write_all({Path(args.json): _json_bytes(data)})
        print("\n".join(hook_for(graph, "analysis.check_lines")(graph, data, display_path(args.graph))))
        return EXIT_OK if data["causality"]["ok"] else EXIT_CAUSALITY
    report = analyze(graph, realization=False, check=False)
    data = report.to_dict()
    if args.json:
        _write_all({Path(args.json): _json_bytes(data)})
    cz = data["causality"]
    pw = data["pathways"]["realized"]
    print(f"mesocircuit check: {display_path(args.graph)} ({graph.n_blocks} blocks, {graph.n_edges} edges, "
          f"method {data['method']})")
    print(f"  pathways   forward {pw['forward']}, predictive IFP {pw['predictive_ifp']}, "
          f"communicative IFP {pw['communicative_ifp']} (realized)")
    print(f"  memory     {data['memory']['total']} elements")
    print("\n".join(causality_lines(cz)))
    return EXIT_OK if cz["ok"] else EXIT_CAUSALITY


def _viewer_bytes(result) -> bytes:
    return result.html(result.spec.plant.name).encode()


def _cmd_view(args) -> int:
    """A spec (TOML, flags override it) runs the whole pipeline; a graph JSON from 'compile --graph-json'
    is analysed as it is (costs, realization and health need the maps, so the page says n/a)."""
    if args.node is not None or (args.spec and (Path(args.spec) / "manifest.json").is_file()):   # mesocircuit/partition/
        from mesocircuit.partition.command import cmd_view_partitioned

        return cmd_view_partitioned(args)
    out = Path(args.out)
    _check_outputs({"html": out}, {"html": "--out"})
    if args.spec and Path(args.spec).suffix.lower() == ".json":
        from mesocircuit.analysis import analyze
        from mesocircuit.graph.export_json import read_graph_json
        from mesocircuit.viewer import html_for_graph

        _check_outputs({"html": out}, {"html": "--out"}, {"graph JSON": Path(args.spec)})
        graph = read_graph_json(args.spec)
        from mesocircuit.realizations.base import hook_for

        own = hook_for(graph, "analysis.graph_report_dict")
        if own is not None:   # a realization with its own passes (output feedback), on the graph alone
            payload = html_for_graph(graph, own(graph), Path(args.spec).stem).encode()
        else:
            analysis = analyze(graph, realization=False, check=False)
            payload = html_for_graph(graph, analysis.to_dict(), Path(args.spec).stem, analysis=analysis).encode()
    else:
        from mesocircuit.pipeline import run, run_inputs

        spec = _spec_from_args(args)
        _check_outputs({"html": out}, {"html": "--out"}, run_inputs(spec))
        payload = _viewer_bytes(run(spec))
    _write_all({out: payload})
    print(f"wrote {display_path(out)} ({len(payload) / 1e6:.2f} MB; open it in a browser, it needs no network)")
    return EXIT_OK


def _stages(names, quiet: bool, prefix: str):
    from mesocircuit.core.progress import Stages

    return Stages(names, quiet=quiet, prefix=prefix)


def _cmd_figures(args) -> int:
    from mesocircuit.figures import write_figures

    spec = _spec_from_args(args)
    out = Path(args.out)
    with _stages(["figures"], spec.settings.quiet, "figures") as st:
        st.start("drawing every figure (impulse, sparsity, memory patch, IFP ratio, tolerance price)")
        written = write_figures(spec, out, impulse_node=args.impulse_node)
    for path in written.paths:
        print(f"wrote {display_path(path)}")
    return EXIT_OK


def _cmd_demo(args) -> int:
    from mesocircuit.spec.controller import synthesize_spec
    from mesocircuit.core.methods import METHODS
    from mesocircuit.pipeline import report_json, run
    from mesocircuit.spec import load_spec

    from mesocircuit.examples import example_path, resolve_spec_path

    args.spec = example_path("paper_ring") if args.spec is None else resolve_spec_path(args.spec)
    spec = load_spec(args.spec).with_overrides(quiet=bool(args.quiet))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"The paper's ring ({display_path(spec.source)}): costs of the three methods (normalized by LQR)")
    for method in METHODS:
        maps = synthesize_spec(spec, problem=spec.problem.replace(method=method))
        print(f"  {method:<8} H2 {maps.h2_cost:9.4f}   normalized {_fmt(maps.normalized_cost)}")
    print()
    result = run(spec)
    payloads = {out / "report.json": report_json(result),
                out / "ring.svg": _svg_bytes(_dot_for(result, None)),
                out / "node3.svg": _svg_bytes(_dot_for(result, 3)),
                out / "ring.html": _viewer_bytes(result)}
    _write_all(payloads)
    print(format_report(result))
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    from mesocircuit.figures import write_figures

    with _stages(["figures"], spec.settings.quiet, "demo") as st:
        st.start("figures")
        figs = write_figures(spec, out / "figures")
    for path in figs.paths:
        print(f"  wrote      {display_path(path)}")
    return EXIT_OK


# ------------------------------------------------------------------ codegen (C backend)

_CODEGEN_FLAGS = "codegen"   # codegen takes the plant/synthesis/compile flags (and --realization)


def _add_codegen_parser(sub) -> None:
    g = sub.add_parser("codegen", help="generate per-node C99 controllers, a closed-loop harness and a Makefile")
    _add_problem_flags(g, _CODEGEN_FLAGS)
    g.add_argument("--out", required=True, help="folder for the generated code (created if missing)")
    g.add_argument("--variant", choices=["auto", "per-node", "table"], default="auto",
                   help="one file per node, or one generic step over tables (auto: per-node up to 256 nodes)")
    g.add_argument("--float32", action="store_true",
                   help="single-precision controllers; builds and runs the harness to report the error it costs")
    g.add_argument("--graph", help="a sharded graph folder (compile --partitions P --graph-dir DIR): the table variant per part")


def _cmd_codegen(args) -> int:
    from mesocircuit.codegen.api import _check_out_dir, codegen
    from mesocircuit.spec.controller import compile_spec, spec_measurement
    from mesocircuit.spec.flags import spec_from_args

    if args.graph:   # a sharded graph folder: mesocircuit/partition/
        from mesocircuit.partition.command import cmd_codegen_dir

        return cmd_codegen_dir(args)
    spec = spec_from_args(args, _CODEGEN_FLAGS, args.spec)
    _check_out_dir(args.out)
    meas = spec_measurement(spec)
    if meas is not None:   # a measured plant (y = C x + v): its realization's maps, the same codegen entry
        generated = codegen(compile_spec(spec, measurement=meas).compiled, args.out, variant=args.variant,
                            float32=args.float32)
    else:
        with _stages(["size check", "synthesis", "compile", "code generation"], spec.settings.quiet, "codegen") as st:
            compiled = compile_spec(spec, stages=st).compiled
            st.start("code generation")
            generated = codegen(compiled, args.out, variant=args.variant, float32=args.float32)
    print(generated.summary_for(display_path(args.out)))
    return EXIT_OK


def _cmd_examples(args) -> int:
    from mesocircuit.examples import example_descriptions, example_path

    if args.path:
        print(example_path(args.path))
        return EXIT_OK
    described = example_descriptions()
    width = max(len(name) for name in described)
    print("example specs shipped with mesocircuit (every command takes them by name, e.g. "
          "'mesocircuit compile paper_ring'; a file of that name in the current folder wins):")
    for name, text in described.items():
        print(f"  {name:<{width}}  {text}")
    from mesocircuit.examples import example_data_names

    print(f"data files beside them (their paths: 'mesocircuit examples --path NAME'): "
          f"{', '.join(example_data_names())}")
    return EXIT_OK


def _too_long(exc: OSError) -> str:
    name = display_path(str(exc.filename)) if exc.filename is not None else "a path"
    name = name if len(name) <= 120 else f"{name[:60]}...{name[-50:]}"
    return (f"cannot use {name}: the name or path is longer than the system takes ({exc.strerror}); give a "
            f"shorter path (fewer or shorter folder names, a file name under 255 bytes)")


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: a bad flag (2) or --help (0); an exit code like every other path
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_INPUT)
    from mesocircuit.experiments.commands import COMMANDS as _EXPERIMENTS

    from mesocircuit.experiments.compare import cmd_compare as _cmd_compare
    from mesocircuit.experiments.simulate_command import cmd_simulate as _cmd_simulate

    commands = {"compile": _cmd_compile, "check": _cmd_check, "figures": _cmd_figures, "demo": _cmd_demo,
                "view": _cmd_view, "codegen": _cmd_codegen, "examples": _cmd_examples, "compare": _cmd_compare,
                "simulate": _cmd_simulate, **_EXPERIMENTS}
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
        print(f"mesocircuit: error: {_printable(exc)}", file=sys.stderr)
        return code
    except Exception as exc:  # noqa: BLE001 - a bug or an unguarded limit: still one message, no traceback
        if getattr(args, "debug", False):
            raise
        if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:   # a path the user gave (any command)
            print(f"mesocircuit: error: {_too_long(exc)}", file=sys.stderr)
            return EXIT_INPUT
        print(f"mesocircuit: internal error: {type(exc).__name__}: {_printable(exc)}; this is a bug in mesocircuit, not in "
              f"your input as far as it can tell; rerun with --debug for the traceback and report it", file=sys.stderr)
        return EXIT_OTHER


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
