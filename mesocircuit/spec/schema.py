"""Every spec key, declared once: its table, value type, default, meaning, command-line flag, the Python
field it sets and where it shows up in the report JSON. The spec parser, the CLI's flags, `with_values`
and the README's parameter table are all read from `SCHEMA`; adding a key is one `Key(...)` entry here
(plus, for a plant key, the code in plants.py that uses it). Standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

from mesocircuit.core.methods import LOCALITY_GRAPHS, METHODS, OUTFB_REALIZATIONS, REALIZATIONS, SOLVERS
from mesocircuit.spec.values import (Actuated, Address, AutoBoolean, Boolean, Edges, FilePath, Hops, Integer,
                                     Number, Speed, ValueType, Weight, Word)

__all__ = ["Key", "SCHEMA", "TABLES", "PLANT_KINDS", "DEFAULT_COMPILE_TOL",
           "REQUIRED", "default_text", "key", "lookup", "keys_of", "applies", "default_for", "parameter_table"]


class _Required:
    def __repr__(self):
        return "REQUIRED"


REQUIRED = _Required()  # the key must be given (for the kinds it applies to)

TABLES = ("plant", "synthesis", "refine", "compile", "output")
PLANT_KINDS = ("ring", "chain", "grid", "graph", "matrices")
# synthesis.problem.SCHEDULER_ENV (a test holds them equal), written here so that --help imports no NumPy
SCHEDULER_ENV = "MESOCIRCUIT_SCHEDULER"
# compiler.DEFAULT_TOL (a test holds them equal), written here so that `mesocircuit --help` does not
# import the compiler
DEFAULT_COMPILE_TOL = 1e-10
# synthesis.objectives.OBJECTIVES (a test holds them equal), written here for the same reason
OBJECTIVES = ("h2", "hinf", "l1", "eps1", "one-to-one")
# synthesis.refine.REFINE_OBJECTIVES (a test holds them equal)
REFINE_OBJECTIVES = ("l1", "eps1", "group")


@dataclass(frozen=True)
class Key:
    """One spec key. `field` is where the value goes: "SynthesisProblem.<name>", "RunSettings.<name>",
    "plant" (read by the kind's builder in plants.py), "Spec.compile_tol" or "Spec.outputs".
    `default` may be a mapping kind -> default for plant keys; REQUIRED means it must be given.
    `cli_default` is the value the command line uses when the flag is absent (None: the spec's).
    `report` is the dotted path in the report JSON where the value shows, `report_note` how.
    `example` is a valid value other than the default (tests give it as a flag and as a spec key).
    `commands`: the subcommands that take it as a flag (None: every one that takes the spec's flags).
    `instead_of` names a REQUIRED key that this one, when given, stands in for (one or the other)."""

    table: str
    name: str
    type: ValueType
    help: str
    default: Any = None
    flag: str | None = None
    field: str = "plant"
    kinds: tuple[str, ...] | None = None
    report: str | None = None
    report_note: str = ""
    default_note: str = ""
    python: str = ""
    cli_default: Any = None
    commands: tuple[str, ...] | None = None
    example: Any = None
    instead_of: str | None = None  # a REQUIRED key of the same table this one may replace (edges_file: edges)
    # False: the value may come only from the command line (`flag`), the environment (`env`) or Python, never
    # from a spec file: a key that picks a network endpoint (a file is data, and must not choose a host)
    in_files: bool = True
    env: str | None = None
    # False: the name is also another table's key (refine.objective, refine.locality), so it is reached by
    # its dotted name only, and its flag's argparse dest is table_name
    short: bool = True

    @property
    def dotted(self) -> str:
        return f"{self.table}.{self.name}"

    @property
    def dest(self) -> str:
        """The name the command line parses the flag into (argparse's dest) and the short name it is
        given by in route/with_overrides: `name`, or `table_name` for a key that shares its name."""
        return self.name if self.short else f"{self.table}_{self.name}"

    @property
    def python_name(self) -> str:
        return self.python or self.field


_SINGLE = ("ring", "chain", "grid", "graph")
_GENERATED = ("ring", "chain", "grid")
_RADIUS_DEFAULT = MappingProxyType({"ring": 1.8, "chain": 1.8, "grid": 1.8, "graph": None})
_ACTUATED_DEFAULT = MappingProxyType({"ring": "even", "chain": "even", "grid": "even", "graph": "all"})

SCHEMA: tuple[Key, ...] = (
    # ------------------------------------------------------------------ [plant]
    Key("plant", "kind", Word(PLANT_KINDS, checked=True), "network shape", REQUIRED, "--plant",
        report="plant.name", report_note="e.g. ring8, grid3x4, torus8x8", python="ring / chain / grid / from_graph",
        example="chain"),
    Key("plant", "nodes", Integer(), "number of nodes, one scalar state each (ring >= 3, chain >= 2)",
        MappingProxyType({"ring": 8, "chain": 8, "graph": None}), "--nodes", kinds=("ring", "chain", "graph"),
        default_note="8; graph: the nodes the edges name", report="plant.nodes", python="ring(n), chain(n)", example=6),
    Key("plant", "rows", Integer(), "grid rows", REQUIRED, "--rows", kinds=("grid",), report="plant.nodes",
        report_note="rows x cols", python="grid(rows)", example=3),
    Key("plant", "cols", Integer(), "grid columns", None, "--cols", kinds=("grid",), default_note="= rows",
        report="plant.nodes", report_note="rows x cols", python="grid(cols)", example=4),
    Key("plant", "periodic", Boolean(), "wrap-around edges in both directions: a torus (rows, cols >= 3)", False,
        "--periodic", kinds=("grid",), report="plant.name", report_note="torus<rows>x<cols>",
        python="grid(periodic=)", example=True),
    Key("plant", "spectral_radius", Number(), "spectral radius a of A (A is rescaled to it)", _RADIUS_DEFAULT,
        "--spectral-radius", kinds=_SINGLE, default_note="1.8; graph: A as the weights give it",
        python="spectral_radius=", example=1.2),
    Key("plant", "actuated", Actuated(), "nodes with an actuator (0-based)", _ACTUATED_DEFAULT, "--actuated",
        kinds=_SINGLE, default_note='"even"; graph: "all"', report="plant.actuated_nodes", python="actuated=",
        example=[0, 2]),
    Key("plant", "jitter", Number(finite=True), "relative random perturbation of every entry of A, each on its "
        "own (0.1: up to +-10 %), so no two nodes are alike", 0.0, "--jitter", kinds=_GENERATED,
        report="plant.name", report_note="the name ends -jitter<j>-seed<s>", python="jitter=", example=0.1),
    Key("plant", "seed", Integer("integer >= 0"), "seed of the jitter (same seed, same plant)", 0, "--seed",
        kinds=_GENERATED, report="plant.name", report_note="when jitter > 0, the name ends -seed<s>", python="seed=",
        example=7),
    Key("plant", "edges", Edges(), "graph edges, 0-based (weight defaults to 1); flag: 0-1,1-2:0.5, or the path "
        "of an edge file (as edges_file)", REQUIRED, "--edges", kinds=("graph",),
        default_note="required (or edges_file)", python="from_graph(graph)", example=[[0, 1], [1, 2, 0.5]]),
    Key("plant", "edges_file", FilePath(), "graph file: CSV/TSV edge list (source, target[, weight]), GraphML "
        "or GML; relative to the spec file", None, "--edges-file", kinds=("graph",), default_note="none (edges)",
        python="load_edge_graph(path)", example="examples/paper_ring_edges.csv", instead_of="edges"),
    Key("plant", "file", FilePath(), "plant file (.npz or .mat) holding A, B and optionally state_node, "
        "actuator_node, edges, node_labels, dt; relative to the spec file", REQUIRED, "--matrices",
        kinds=("matrices",), report="plant.name", report_note="the file's stem", python="load_plant_file(path)",
        example="examples/swing_grid.npz"),
    Key("plant", "dt", Number("number > 0", finite=True), "sampling time for a plant file that declares continuous "
        "time (dt = 0 in it): A, B are discretized by zero-order hold (scipy.signal.cont2discrete)", None, "--dt",
        kinds=("matrices",), default_note="none (the file must be discrete-time)", report="plant.discretization",
        report_note="method, dt and source, only when discretized", python="load_plant_file(path, dt=)",
        example=0.25),   # the example plant file's own dt (a dt that agrees with a discrete file is accepted)
    Key("plant", "self_weight", Number(finite=True), "diagonal of A where no self-loop is given", None,
        "--self-weight", kinds=("graph",), default_note="0", python="from_graph(self_weight=)", example=0.25),
    # ------------------------------------------------------------------ [synthesis]: the mathematics
    Key("synthesis", "method", Word(METHODS), "controller: state feedback (SLS), disturbance feedback "
        "(M-Design) or static gain (LQR)", "sls", "--method", "SynthesisProblem.method", report="problem.method",
        example="mdesign"),
    Key("synthesis", "horizon", Integer("integer >= 1"), "horizon T: R(k), M(k) for k = 0..T", 20, "--horizon",
        "SynthesisProblem.horizon", report="problem.horizon", example=7),
    Key("synthesis", "locality", Hops(), "locality d in hops", None, "--locality", "SynthesisProblem.locality",
        default_note='"none"', report="problem.locality", report_note='null for "none"', example=1),
    Key("synthesis", "locality_graph", Word(LOCALITY_GRAPHS, checked=True), "how locality counts hops: on the "
        "plant's undirected topology, or along its couplings j -> i (A[i, j] != 0) as SLSpy's d-localization "
        "does; for every support (R, M, output feedback's N, L) and every link latency", "undirected",
        "--locality-graph", "SynthesisProblem.locality_graph", report="problem.locality_graph", example="directed"),
    Key("synthesis", "comm_speed", Speed(), "communication speed c in hops per step", None, "--comm-speed",
        "SynthesisProblem.comm_speed", default_note='"inf"', report="problem.comm_speed",
        report_note='null for "inf"', example=2),
    Key("synthesis", "act_delay", Integer("integer >= 0"), "actuation delay a in steps (the toolboxes')", 0,
        "--act-delay", "SynthesisProblem.act_delay", report="problem.act_delay", example=1),
    Key("synthesis", "fir", Boolean(), "demand a finite (deadbeat) response by T", False, "--fir",
        "SynthesisProblem.fir", report="problem.fir", report_note="null for LQR", example=True),
    Key("synthesis", "state_weight", Weight(), "state weight Q (a number q means q I)", 1.0, "--state-weight",
        "SynthesisProblem.state_weight", report="cost.h2", report_note="through the cost",
        example=[1, 2, 3, 4, 5, 6, 7, 8]),
    Key("synthesis", "input_weight", Weight(), "input weight R_u, positive definite", 1e-6, "--input-weight",
        "SynthesisProblem.input_weight", report="cost.h2", report_note="through the cost", example=0.5),
    Key("synthesis", "sense_delay", Integer("integer >= 0"), "sensing delay s in steps: a node's own states "
        "reach its controller s steps late (M(k) waits for them)", 0, "--sense-delay", "SynthesisProblem.sense_delay",
        report="problem.sense_delay", example=1),
    Key("synthesis", "objective", Word(OBJECTIVES), "what synthesis minimizes: H2, or SLSpy's H-inf surrogate "
        "(largest singular value of [Q^1/2 R(k); R_u^1/2 M(k)] over k side by side), L1 (its largest absolute "
        "row sum), eps1 (the sum of its absolute entries) or one-to-one (its largest absolute column sum); all but plain H2 are solved as one cvxpy/Clarabel problem", "h2", "--objective",
        "SynthesisProblem.objective", report="cost.objective", report_note='only when not "h2"', example="l1"),
    Key("synthesis", "l1_weight", Number("number >= 0", finite=True), "mu of the mixed objective H2 + mu L1 "
        "(with objective \"h2\"; 0: plain H2)", 0.0, "--l1-weight", "SynthesisProblem.l1_weight",
        report="cost.objective", report_note='"h2+l1" when > 0', example=0.5),
    Key("synthesis", "approx_locality", Number("number > 0", finite=True), "approximate localization: rob_coeff of "
        "SLSpy's SLS_Cons_ApproxdLocalized; R(k+1) = A R(k) + B M(k) + Delta(k), cost + rob_coeff ||Delta||_inf "
        "(SLS, up to 20000 unknowns)", None, "--approx-locality", "SynthesisProblem.approx_locality",
        default_note="none (off)", report="approx.gamma", report_note="and problem.approx_locality, only when on",
        example=1000.0),
    Key("synthesis", "robust", Number("number > 0", finite=True), "robust SLS (SLSpy's SLS_Cons_Robust): "
        "[zI - A, -B][R; M] = I + Delta, ||Delta||_inf <= gamma, cost + robust * gamma; the same coefficient as "
        "approx_locality (which is robust SLS under the locality): give one of the two", None, "--robust",
        "SynthesisProblem.robust", default_note="none (off)", report="problem.robust", example=100.0),
    Key("synthesis", "rfd", Number("number >= 0", finite=True), "regularization for design: lambda of the group "
        "lasso lambda sum_p ||row p of M|| that chooses the actuators; the design is re-solved with the survivors",
        None, "--rfd", "SynthesisProblem.rfd", default_note="none (every actuator)", report="rfd.lambda",
        report_note="the rfd section: kept actuators, both costs", example=0.1),
    Key("synthesis", "rfd_sensors", Number("number >= 0", finite=True), "output feedback: regularization for design "
        "of the sensors: lambda of the group lasso lambda sum_q ||column q of N and L|| (every k); the design is "
        "re-solved with the sensors that survive", None, "--rfd-sensors", "SynthesisProblem.rfd_sensors",
        default_note="none (every sensor)", report="rfd.kept_sensors",
        report_note="output feedback: the rfd section (kept_sensors, group_norms, both costs)",
        commands=("compile", "view", "codegen", "compare", "simulate"), example=0.1),
    Key("synthesis", "rfd_variant", Word(("all-k", "m1"), checked=True), "rfd: which actuators survive: row of M "
        "over every k above 1e-4 of the largest, or SLSpy's rule (row of M(1) above 1e-4); the report's rfd.variant "
        "when rfd is set", "all-k", "--rfd-variant", "SynthesisProblem.rfd_variant", example="m1"),
    Key("synthesis", "causal", Boolean(), "M-Design: M(0) acts on the disturbance as it is sensed", True,
        "--causal", "SynthesisProblem.causal", report="problem.causal", report_note="null unless M-Design",
        example=False),
    Key("synthesis", "realization", Word(tuple(r.value for r in REALIZATIONS if r not in OUTFB_REALIZATIONS)), "how the design is built as a "
        "graph (conventions section 8): SLS memory patch, delayed wires, broadcast histories or plant model; LQR and "
        "M-Design have one realization each", None, "--realization", "Spec.realization", report="problem.realization",
        report_note="only when not the method's default", default_note='"patch" (SLS; LQR, M-Design: their own)',
        python="compile_maps(realization=)", commands=("compile", "view", "codegen", "ablate", "compare", "simulate"),
        example="wires"),
    Key("synthesis", "feedback", Word(("state", "output"), checked=True), "state feedback (every node measures "
        "its states exactly) or output feedback y = C x + v (conventions section 9)", "state", "--feedback",
        "Spec.feedback", python="synthesize_output_feedback(plant, problem, measurement(...))",
        commands=("compile", "view", "codegen", "compare", "simulate"), example="output"),
    Key("synthesis", "parametrization", Word(("sls", "iop"), checked=True), "output feedback: SLS (the four maps "
        "R, N, M, L) or the input-output parametrization (SLSpy's IOP: Y, U, W, Z of the plant's truncated transfer; "
        "open-loop stable plants only), each compiled as its own circuit", "sls", "--parametrization",
        "Spec.parametrization", python="synthesize_iop(plant, problem, measurement(...))",
        commands=("compile", "view", "codegen", "compare", "simulate"), example="iop"),
    Key("synthesis", "sensed", Actuated(), "output feedback: nodes that measure their states (C selects them)",
        None, "--sensed", "Spec.sensed", default_note='"all" (a plant file\'s C when it has one)',
        python="measurement(plant, sensed=)", commands=("compile", "view", "codegen", "compare", "simulate"), example="even"),
    Key("synthesis", "measurement_noise", Number("number >= 0", finite=True), "output feedback: sigma_v, the "
        "standard deviation of the measurement noise v", 0.1, "--measurement-noise", "Spec.measurement_noise",
        python="measurement(sigma_v=)", commands=("compile", "view", "codegen", "compare", "simulate"), example=0.05),
    Key("synthesis", "process_noise", Number("number > 0", finite=True), "output feedback: sigma_w, the standard "
        "deviation of the process noise w", 1.0, "--process-noise", "Spec.process_noise",
        python="measurement(sigma_w=)", commands=("compile", "view", "codegen", "compare", "simulate"), example=2.0),
    # ------------------------------------------------------------------ [synthesis]: how to run it
    Key("synthesis", "solver", Word(SOLVERS), "column-wise KKT solves or one cvxpy/Clarabel problem",
        "auto", "--solver", "RunSettings.solver", report="synthesis.solver",
        report_note='"columnwise", "cvxpy-clarabel" or "dare"', example="cvxpy"),
    Key("synthesis", "n_jobs", Integer("integer, -1 = all cores"), "worker processes for column-wise synthesis",
        None, "--jobs", "RunSettings.n_jobs", default_note="automatic", example=2),
    Key("synthesis", "scheduler", Address(), "Dask scheduler to spread the columns over; only from the command "
        "line or the environment variable MESOCIRCUIT_SCHEDULER, never from a spec file (the client unpickles "
        "what that cluster returns)", None, "--scheduler", "RunSettings.scheduler",
        default_note="none (local)", example="tcp://127.0.0.1:8786", in_files=False, env=SCHEDULER_ENV),
    Key("synthesis", "lqr_reference", AutoBoolean(), "compute the LQR cost that normalizes the H2 cost", None,
        "--lqr-reference", "RunSettings.lqr_reference", default_note='"auto" (up to 1100 states)',
        report="cost.lqr", report_note="null when skipped", example=False),
    Key("synthesis", "quiet", Boolean(), "no progress output (a bar on a terminal, one line per stage on stderr "
        "otherwise)", True, "--quiet", "RunSettings.quiet",
        cli_default=False, default_note="true; command line: false", example=True),
    # ------------------------------------------------------------------ [refine]
    Key("refine", "order", Integer("integer >= 1"), "controller refinement (two-step SLS): find a controller "
        "(Rc, Mc) of this order Tc that implements the synthesized closed loop, minimizing a sparsity objective + "
        "the equation error + a stability term; the refined controller is what is compiled (state-feedback SLS)",
        None, "--refine-order", "RefineProblem.order", default_note="none (off)", report="refine.order",
        report_note="the refine block, only when on", example=2),
    Key("refine", "objective", Word(REFINE_OBJECTIVES), "refinement's sparsity objective: l1 (the SLS L1 norm), "
        "eps1 (sum of |entries|) or group (a group norm per link and lag: removes whole links and delay cells)",
        "l1", "--refine-objective", "RefineProblem.objective", report="refine.objective", example="group",
        short=False),
    Key("refine", "equation_weight", Number("number > 0", finite=True), "refinement's weight on the equation error "
        "||F [Rc; Mc] - G||_F (how far the controller's closed loop may be from the synthesized one)", 1.0,
        "--refine-equation-weight", "RefineProblem.equation_weight", report="refine.equation_weight", example=10.0),
    Key("refine", "stability_weight", Number("number >= 0", finite=True), "refinement's weight on the stability term "
        "||[Delta_c(1) .. Delta_c(Tc)]||_inf of the controller's own achievability residual", 1.0,
        "--refine-stability-weight", "RefineProblem.stability_weight", report="refine.stability_weight",
        example=0.5),
    Key("refine", "locality", Hops(), "the refined controller's locality d in hops", None, "--refine-locality",
        "RefineProblem.locality", default_note='"none"', report="refine.locality", example=2, short=False),
    Key("refine", "comm_speed", Speed(), "the refined controller's communication speed c in hops per step", None,
        "--refine-comm-speed", "RefineProblem.comm_speed", default_note='"inf"', report="refine.comm_speed",
        example=1, short=False),
    # ------------------------------------------------------------------ [compile]
    Key("compile", "tol", Number("number in [0, 1)"), "drop gains with |g| <= tol * max|g|", DEFAULT_COMPILE_TOL,
        "--tol", "Spec.compile_tol", report="compile.tol", python="compile_maps(tol=)", example=1e-6),
    # the partitioned compile (mesocircuit/partition/, issue 32): parts on Dask, a sharded graph folder
    Key("compile", "partitions", Integer("integer >= 1"), "compile in this many parts, each synthesized, compiled "
        "and analysed as a Dask task with its halo (mesocircuit/partition/)", None, "--partitions", "Spec.values",
        default_note="none (one process)", python="partitioned_compile(partitions=)", commands=("compile",), example=2),
    Key("compile", "workers", Integer("integer >= 1"), "with --partitions: worker processes of the local Dask "
        "cluster (ignored with --scheduler)", None, "--workers", "Spec.values", default_note="2",
        python="partitioned_compile(workers=)", commands=("compile",), example=2),
    Key("compile", "graph_dir", FilePath(), "with --partitions: write the graph IR here as a sharded folder "
        "(one Parquet file pair per part, manifest.json; re-check it with 'mesocircuit check DIR')", None,
        "--graph-dir", "Spec.values", python="partitioned_compile(graph_dir=)", commands=("compile",),
        example="out/graph"),
    # ------------------------------------------------------------------ [output]
    Key("output", "json", FilePath(), "write the report as JSON here", None, "--json", "Spec.outputs",
        commands=("compile",), example="out/r.json"),
    Key("output", "dot", FilePath(), "write the DOT source here", None, "--dot", "Spec.outputs",
        commands=("compile",), example="out/r.dot"),
    Key("output", "svg", FilePath(), "render the graph to SVG here", None, "--svg", "Spec.outputs",
        commands=("compile",), example="out/r.svg"),
    Key("output", "maps", FilePath(), "write the maps to this .npz: R (T+1,n,n) and M (T+1,m,n); with output "
        "feedback also N (T+1,n,p), L (T+1,m,p) and C (p,n)", None, "--maps",
        "Spec.outputs", commands=("compile",), example="out/r.npz"),
    Key("output", "html", FilePath(), "write the interactive viewer (one self-contained, offline HTML file) here",
        None, "--html", "Spec.outputs", commands=("compile",), example="out/r.html"),
)

_BY_DOTTED = MappingProxyType({k.dotted: k for k in SCHEMA})
_BY_NAME = MappingProxyType({k.dest: k for k in SCHEMA})
_ALIASES = MappingProxyType({"compile_tol": "compile.tol"})


def key(dotted: str) -> Key:
    """The Key for "table.name"."""
    return _BY_DOTTED[dotted]


def lookup(name: str) -> Key | None:
    """The Key for a short name ("locality"), a dotted one ("synthesis.locality") or an alias."""
    name = _ALIASES.get(name, name)
    return _BY_DOTTED.get(name) or _BY_NAME.get(name)


def keys_of(table: str) -> tuple[Key, ...]:
    return tuple(k for k in SCHEMA if k.table == table)


def applies(k: Key, kind: str) -> bool:
    """Whether a plant kind understands this key (kind itself always applies)."""
    return k.kinds is None or kind in k.kinds


def default_for(k: Key, kind: str | None = None):
    """The key's default (for `kind`, when it differs by kind); REQUIRED when it must be given."""
    if isinstance(k.default, Mapping):
        return k.default.get(kind)
    return k.default


# ---------------------------------------------------------------- the README's table

def default_text(k: Key) -> str:
    """How the default reads in the table and in --help."""
    if k.default_note:
        return k.default_note
    value = k.default
    if value is REQUIRED:
        return "required"
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:g}" if isinstance(value, float) else str(value)


def parameter_table() -> str:
    """The spec keys as a Markdown table (what README.md shows between its spec-table markers)."""
    rows = ["| spec key | meaning | value | default | CLI flag | Python | in the report JSON |",
            "|---|---|---|---|---|---|---|"]
    for k in SCHEMA:
        kinds = f" ({', '.join(k.kinds)})" if k.kinds and k.table == "plant" and len(k.kinds) < 4 else ""
        flag = f"`{k.flag}`" if k.flag else ""
        if isinstance(k.type, Boolean) and k.flag:
            flag = f"`{k.flag}` / `--no-{k.flag[2:]}`"
        report = f"`{k.report}`" if k.report else "not in the report"
        if k.report_note:
            report += f" ({k.report_note})"
        if k.table == "output":
            report = "a file"
        if k.env:
            flag += f" or `${k.env}`"
        key_cell = f"`{k.dotted}`" if k.in_files else f"`{k.dotted}` (not in files)"
        cells = [key_cell, f"{k.help}{kinds}", k.type.doc, default_text(k), flag, f"`{k.python_name}`", report]
        rows.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(rows) + "\n"
