"""The main job: spec -> synthesis -> compile -> analysis -> one Result (its report dict is
deterministic and equals the CLI's JSON), plus the payloads of the requested output files, produced
in memory so that nothing is written when any step fails. The CLI only parses flags, calls `run`,
prints and writes; `mesocircuit.run` is this function."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mesocircuit.analysis import analyze
from mesocircuit.analysis.health import numerical_health
from mesocircuit.realizations.health import HealthReport
from mesocircuit.analysis.report import (AnalysisReport, approx_health_note, deprecated_realization_flag,
                                         realization_warning)
from mesocircuit.core.display import json_number as _num
from mesocircuit.realizations.compile import CompiledController
from mesocircuit.realizations.size import SizeEstimate
from mesocircuit.result_display import result_html, result_repr
from mesocircuit.spec.controller import compile_spec
from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.experiments.impulse_h2 import implemented_h2_of
from mesocircuit.graph.drawing import drawing
from mesocircuit.io.outputs import run_inputs  # noqa: F401 - public here too (the files a run reads)
from mesocircuit.spec import Spec
from mesocircuit.synthesis import ClosedLoopMaps
from mesocircuit.synthesis.objectives import couples_columns, objective_name, objective_value
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["Result", "PipelineResult", "run", "run_inputs", "report_json", "maps_npz"]

# a dense --maps export larger than this is refused (it is (T+1) n^2 doubles)
MAPS_EXPORT_LIMIT = 2 * 2**30


@dataclass(frozen=True, eq=False)
class Result:
    """Everything `mesocircuit compile` reports about one spec, as `run` returns it.

    Frozen. ``to_dict()`` is the command line's JSON report (``to_json()`` its text),
    ``simulate(...)`` a time response of the compiled controller with its plant, ``view(node)`` a
    drawing coloured by the edge classes; in a notebook it shows as a table.

    Attributes
    ----------
    spec : Spec
        The spec it ran.
    maps : ClosedLoopMaps or OutputFeedbackMaps
        The synthesized maps.
    compiled : CompiledController
        The compiled controller (``compiled.graph`` its signal-flow graph).
    analysis : AnalysisReport
        Pathways, memory, causality and the realization check (output feedback: its own passes'
        OutfbAnalysis).
    health : HealthReport
        The numerical health of the implemented loop (spectral radius, stability).
    size : SizeEstimate or None
        The size estimate the spec was checked against before synthesis (None for output feedback).
    report : dict
        The JSON report as plain data (what ``to_dict()`` copies).
    text : str or None
        The text report a realization writes itself (output feedback); None: the command line builds
        it from `report`.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> result = mc.run(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> sorted(result.to_dict())[:6]
    ['causality', 'compile', 'cost', 'graph', 'health', 'memory']
    >>> result.simulate("impulse", at=3).x.shape           # T + 1 steps by default
    (21, 8)
    """

    spec: Spec
    maps: ClosedLoopMaps
    compiled: CompiledController
    analysis: AnalysisReport
    health: HealthReport
    size: SizeEstimate | None
    report: dict = field(repr=False)
    # the realization's own text report, where it writes one (its "analysis.report_text" hook); None: the
    # command line's format_report prints it
    text: str | None = field(default=None, repr=False)

    @property
    def causality_ok(self) -> bool:
        """Is the compiled graph causal (no algebraic loop, no early read)?"""
        return bool(self.analysis.causality.ok)

    def report_json(self) -> bytes:
        """The JSON report as `compile --json` writes it (sorted keys, no timings)."""
        return report_json(self)

    def maps_npz(self) -> bytes:
        """The maps as `--maps` writes them (maps_npz)."""
        return maps_npz(self.maps)

    def html(self, title: str | None = None) -> str:
        """The viewer page of the controller with this run's report (`--html`, `mesocircuit view`)."""
        from mesocircuit.viewer import html_for_graph

        title = self.spec.plant.name if title is None else title
        return html_for_graph(self.compiled.graph, self.report, str(title), analysis=self.analysis)

    def to_dict(self) -> dict:
        """The report as plain JSON data, equal to what `mesocircuit compile --json` writes (a copy)."""
        return json.loads(json.dumps(self.report))

    def to_json(self) -> str:
        """The report as the CLI writes it (sorted keys, no timings: same spec, same text)."""
        return report_json(self).decode()

    def simulate(self, disturbance: str = "impulse", at=0, steps: int | None = None, seed: int | None = None,
                 measurement: bool = False):
        """A time response of the compiled graph with its plant from rest (experiments/time_response.py):
        `disturbance` "impulse", "step" or "noise" (seeded) in w at the nodes `at`, for `steps` steps
        (default T + 1); an impulse w(0) = e_j gives x(k) = R(k) e_j, u(k) = M(k) e_j. For output feedback
        `measurement` puts it in v at the sensors of the nodes `at` (v(0) = e_q gives x(k) = N(k) e_q,
        u(k) = L(k) e_q) and the TimeResponse also holds y(t) = C x(t) + v(t). Returns a TimeResponse
        (`.x`, `.u`, `.to_csv()`, `.figure()`), as `mesocircuit simulate` writes it."""
        from mesocircuit.experiments.time_response import time_response

        steps = self.maps.horizon + 1 if steps is None else steps
        return time_response(self.compiled.graph, disturbance, at, steps, seed, name=self.spec.plant.name,
                             **({"measurement": True} if measurement else {}))

    def view(self, node: int | None = None):
        """A Drawing of the controller coloured by the analysis' edge classes, as `--svg` draws it:
        the network view, or `node`'s full mesocircuit."""
        return drawing(self.compiled.graph, node=node, edge_class=self.analysis.classification.edge_class)

    def __repr__(self) -> str:  # one line (result_display.py)
        return result_repr(self)

    def _repr_html_(self) -> str:
        return result_html(self)


PipelineResult = Result  # the name it had before it became public


def run(spec: Spec | str | Path, realization_check: bool | None = None, *, realization=None) -> Result:
    """Run the whole job on a spec: synthesis, compile, analysis and health, as `mesocircuit compile`.

    The size check, the synthesis, the compile, every analysis pass and the numerical health (and,
    for small plants, the implemented loop's H2 cost), in that order; nothing is written. Unless the
    spec's settings say quiet (a spec's default; the command line's is not), a progress bar on a
    terminal names the stage, elsewhere one line per finished stage with its time goes to stderr.

    A spec with ``synthesis.feedback = "output"`` runs the same chain through the output-feedback
    realization (its maps, passes and report: ``Result.text``).

    Parameters
    ----------
    spec : Spec or str or pathlib.Path
        A Spec (from `load_spec` or `spec_from_options`), or a spec file's path.
    realization_check : bool, optional
        Run the realization check (None: when the graph is causal; False: never).
    realization : bool, optional
        Deprecated name of `realization_check` (a DeprecationWarning; the circuit is the spec's
        ``synthesis.realization``).

    Returns
    -------
    Result

    Raises
    ------
    TypeError
        `spec` is neither a Spec nor a path.
    InputError
        A malformed spec (`SpecError`) or a problem too large for the machine (`SizeError`).
    InfeasibleError
        No controller satisfies the constraints; the message names the cause and the remedy.
    SolverError
        The solver returned no usable solution.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> result = mc.run(mc.example_path("paper_ring.toml"))
    >>> round(result.maps.normalized_cost, 3)          # the paper's 1.037
    1.037
    >>> result.analysis.pathways.realized
    {'forward': 4, 'predictive_ifp': 8, 'communicative_ifp': 32}
    >>> result.health.stable
    True
    """
    realization_check = deprecated_realization_flag("run", realization, realization_check)
    if isinstance(spec, (str, Path)):
        from mesocircuit.spec import load_spec

        spec = load_spec(spec)
    if not isinstance(spec, Spec):
        raise TypeError(f"run needs a Spec (from load_spec or spec_from_options) or a spec file path, "
                         f"got {type(spec).__name__}")

    from mesocircuit.spec.controller import spec_measurement

    meas = spec_measurement(spec)
    if meas is not None:   # a measured plant (y = C x + v, conventions section 9): one more realization, same chain
        return _run_measured(spec, meas)
    from mesocircuit.core.progress import Stages

    names = ["size check", "synthesis", "compile", "analysis", "health"]
    implemented = _implemented_applies(spec)
    if implemented:
        names.append("implemented H2")
    with Stages(names, quiet=spec.settings.quiet) as stages:
        built = compile_spec(spec, stages=stages)   # size check, synthesis, compile
        maps, compiled, size = built.maps, built.compiled, built.size
        stages.start("analysis")
        analysis = analyze(compiled.graph, compiled.maps, realization_check=realization_check)
        stages.start("health")
        health = numerical_health(compiled.graph, compiled.maps)
        implemented_h2 = None
        if implemented:
            stages.start("implemented H2")
            implemented_h2 = implemented_h2_of(compiled, health)
    report = _report(spec, maps, compiled, analysis, health, implemented_h2)
    return Result(spec=spec, maps=maps, compiled=compiled, analysis=analysis, health=health, size=size,
                  report=report)


# the implemented loop's infinite-horizon H2 (dense spectral elements) is computed up to this many states
IMPLEMENTED_H2_MAX_STATES = 400


def _implemented_applies(spec: Spec) -> bool:
    return spec.problem.method == Method.SLS and spec.plant.n_states <= IMPLEMENTED_H2_MAX_STATES


def _implemented_note(spec: Spec, h2: float | None, health: HealthReport) -> str:
    if spec.problem.method != Method.SLS:
        return f"not computed: {spec.problem.method} is realized as designed (no truncated SLS tail)"
    if spec.plant.n_states > IMPLEMENTED_H2_MAX_STATES:
        return (f"not computed: {spec.plant.n_states} states is above the {IMPLEMENTED_H2_MAX_STATES} up to "
                f"which the dense implemented-loop cost is computed")
    if h2 is None:
        return "not computed: the implemented loop is not internally stable (infinite cost)"
    return ("plant + compiled graph in closed loop, infinite horizon (the cost 'mesocircuit ablate' calls "
            "intact); H2 above is the designed maps R, M summed over k = 0..T")


def _report(spec: Spec, maps: ClosedLoopMaps, compiled: CompiledController, analysis: AnalysisReport,
            health: HealthReport, implemented_h2: float | None = None) -> dict:
    plant, problem = spec.plant, spec.problem
    out = analysis.to_dict()
    out["cost"] = {"h2": _num(maps.h2_cost), "lqr": _num(maps.lqr_cost), "normalized": _num(maps.normalized_cost),
                   # how J_LQR was computed ("dense", "fourier", "dare" for LQR itself; null: skipped) and why
                   "lqr_method": maps.lqr_method, "lqr_note": maps.lqr_note,
                   # the implemented loop (plant + graph) over an infinite horizon, beside the designed
                   # maps' H2 over k = 0..T (the two differ by the truncated tail A R(T) + B M(T))
                   "implemented_h2": _num(implemented_h2),
                   "implemented_note": _implemented_note(spec, implemented_h2, health)}
    if couples_columns(problem):  # an H-inf / L1 / mixed design: its own cost beside its H2 (normalized: null)
        out["cost"].update(objective=objective_name(problem), l1_weight=float(problem.l1_weight) or None,
                           # the maps' own plant and weights (rfd's final design keeps fewer actuators)
                           value=_num(objective_value(problem, maps.R, maps.M,
                                                      *weight_matrices(maps.plant, maps.problem), maps.h2_cost)))
    out["plant"] = {
        "name": plant.name, "nodes": int(plant.n_nodes), "states": int(plant.n_states),
        "inputs": int(plant.n_inputs), "actuated_nodes": [int(v) for v in plant.actuated_nodes],
    }
    if plant.discretization is not None:   # a continuous-time plant sampled here: say how (only then)
        from mesocircuit.synthesis.discretize import discretization_record

        out["plant"]["discretization"] = discretization_record(plant)
    out["problem"] = {
        "method": problem.method, "horizon": int(problem.T),
        "locality": None if problem.locality is None else int(problem.locality),
        "comm_speed": None if problem.comm_speed is None else float(problem.comm_speed),
        # LQR has no horizon constraint: its response is infinite whatever fir says
        "act_delay": int(problem.act_delay), "fir": None if problem.method == Method.LQR else bool(problem.fir),
        "causal": bool(problem.causal) if problem.method == Method.MDESIGN else None,
        "sense_delay": int(problem.sense_delay),
        "locality_graph": problem.locality_graph,
    }
    if maps.approx is not None:   # approximate localization (only when on: every other report stays as it was)
        out["problem"]["approx_locality"] = float(problem.approx_locality)
        out["problem"]["robust"] = float(problem.approx_locality)   # the same coefficient (synthesis.robust)
        out["approx"] = {k: (_num(v) if isinstance(v, float) else v) for k, v in maps.approx.to_dict().items()}
    if compiled.graph.provenance.realization is not None:   # not the method's default (patch): say which
        out["problem"]["realization"] = compiled.graph.provenance.realization
    out["synthesis"] = {
        "solver": maps.solver,
        "status": maps.status,
        "feasibility_residual": _num(float(np.max(maps.feasibility_residual, initial=0.0))),
        "truncation_residual": None if problem.fir or problem.method == Method.LQR else _num(maps.residual_norm),
        "notes": list(maps.notes),
    }
    out["compile"] = {
        "tol": float(compiled.tol), "gains_kept": int(compiled.gains_kept),
        "gains_dropped": int(compiled.gains_dropped), "realization_error": _num(compiled.realization_error),
    }
    out["realization"]["warning"] = realization_warning(out["realization"]["max_error"], compiled.realization_error,
                                                        compiled.max_gain)
    out["health"] = {k: (_num(v) if isinstance(v, float) else v) for k, v in health.to_dict().items()}
    out["health"]["warning"] = health.warning
    if maps.approx is not None:   # its D_k carry the designed Delta (analysis/report.py)
        out["health"]["note"] = approx_health_note(out["health"]["note"])
    if maps.approx is not None and health.stable is False:   # the Delta that feeds back is approximate localization's
        out["health"]["warning"] += ("; here it is the Delta of approximate localization (gamma = "
                                     f"{maps.approx.gamma:.3g}): a larger approx_locality (rob_coeff) shrinks it")
    # the designed cost says nothing of a loop that does not run stably: marked, with checked advice
    out["cost"]["normalized_meaningful"] = None if out["cost"]["normalized"] is None else health.stable is not False
    if health.stable is False:
        _mark_unstable(out, spec, health)
    if maps.rfd is not None:   # actuators chosen by rfd (synthesis/rfd.py): what survived, both costs
        out["rfd"] = maps.rfd.to_dict()
    if maps.refine is not None:   # a refined controller (synthesis/refine.py): what it is and how close
        out["refine"] = {k: (_num(v) if isinstance(v, float) else v) for k, v in maps.refine.to_dict().items()}
    out["schema"] = "mesocircuit.report/1"
    return json.loads(json.dumps(out, sort_keys=True))


def _mark_unstable(out: dict, spec: Spec, health: HealthReport, meas=None) -> None:
    """An unstable implemented loop in a report `out`: its normalized cost marked as not meaningful, and, for
    a loop of the SLS recursion (a truncation or approximate localization's Delta feeds back), the warning's
    unchecked hint replaced by remedies re-solved and checked (experiments/stability.py)."""
    from mesocircuit.experiments.stability import NOT_MEANINGFUL, checked_warning

    out["cost"]["normalized_meaningful"] = False
    out["cost"]["normalized_note"] = NOT_MEANINGFUL
    if spec.problem.method != Method.SLS or (health.delta_radius is None and meas is None):
        return    # LQR, M-Design, plant-model: the warning's advice (use method sls, realization patch) is structural
    out["health"].update(checked_warning(spec, health, out["health"].get("warning") or health.finding, meas=meas))


def report_json(result: Result) -> bytes:
    """The report as JSON bytes: sorted keys, no timings, so the same spec gives the same bytes."""
    return (json.dumps(result.report, sort_keys=True, indent=2) + "\n").encode()


def maps_npz(maps: ClosedLoopMaps) -> bytes:
    """R (T+1, n, n) and M (T+1, m, n), index k first, plus K for LQR, as .npz bytes (maps a realization exports
    its own way: its "pipeline.maps_npz" hook)."""
    from mesocircuit.realizations.base import hook_for, realization_for_maps

    own = hook_for(realization_for_maps(maps).name, "pipeline.maps_npz")
    if own is not None:   # maps a realization exports its own way
        return own(maps, MAPS_EXPORT_LIMIT)
    T, n, m = maps.horizon, maps.n_states, maps.n_inputs
    size = (T + 1) * (n * n + m * n) * 8
    if size > MAPS_EXPORT_LIMIT:
        raise InputError(f"--maps would write dense arrays of {size / 2**30:.1f} GiB ((T+1) x n x n with n = {n}); "
                         f"export a smaller instance, or use the JSON graph export instead")
    arrays = {"R": maps.dense_R(), "M": maps.dense_M(), "k": np.arange(T + 1),
              "state_node": maps.plant.state_node, "actuator_node": maps.plant.actuator_node}
    if maps.K is not None:
        arrays["K"] = maps.K
    if maps.refine is not None:   # R, M are the refined controller's (order Tc); the synthesized closed loop beside
        arrays["R_target"], arrays["M_target"] = maps.refine.target.dense_R(), maps.refine.target.dense_M()
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


# ------------------------------------------------------------------ output feedback (conventions section 9)

def _run_measured(spec: Spec, meas) -> Result:
    """Synthesize the maps for measurement `meas` (y = C x + v), compile them (compile_spec -> compile_maps, through
    the realization the registry finds for them) and run that realization's passes and reports (its registered
    analysis hooks: realizations/base.hook_for). Raises InfeasibleError (with the checked diagnosis) when no
    design exists."""
    from mesocircuit.realizations.base import hook_for

    from mesocircuit.core.progress import Stages

    with Stages(["synthesis", "compile", "analysis"], quiet=spec.settings.quiet) as stages:   # as run's stages
        built = compile_spec(spec, measurement=meas, stages=stages)
        compiled = built.compiled
        graph = compiled.graph
        stages.start("analysis")
        analysis = hook_for(graph, "analysis.analyze")(compiled)
    report = hook_for(graph, "analysis.report_dict")(compiled, analysis)
    if getattr(built.maps, "rfd", None) is not None:   # sensors chosen by rfd_sensors: which survived, both costs
        report["rfd"] = built.maps.rfd.to_dict()
    report["cost"]["normalized_meaningful"] = (None if report["cost"].get("normalized") is None
                                               else analysis.health.stable is not False)
    warning = None
    if analysis.health.stable is False:   # as state feedback: a WARNING with checked advice, the cost marked
        from mesocircuit.experiments.stability import outfb_finding, warning_block

        report["health"]["warning"] = outfb_finding(analysis.health)
        _mark_unstable(report, spec, analysis.health, meas=meas)
        warning = warning_block(report["health"], head="WARNING: ", indent="  ")
    text = hook_for(graph, "analysis.report_text")(compiled, analysis, warning)
    if spec.plant.discretization is not None:   # a continuous-time plant sampled here: say how (only then)
        from mesocircuit.synthesis.discretize import discretization_record

        head, _, rest = text.partition("\n")
        text = f"{head}\n  plant discretized: {spec.plant.discretization}\n{rest}"
        report = dict(report, discretization=discretization_record(spec.plant))
    return Result(spec=spec, maps=built.maps, compiled=compiled, analysis=analysis, health=analysis.health,
                  size=None, report=report, text=text)
