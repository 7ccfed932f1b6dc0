"""A spec's controller: spec -> size check -> synthesize -> compile_maps, with the spec's settings,
realization and compile tolerance. This is the one place that chain is written; `mesocircuit.run`,
the commands (compile, view, codegen, ablate, sweep, figures, demo, compare), ablation, sweeps and
the figures all build their controllers through `compile_spec` (or `synthesize_spec`, its first half,
where only the maps are needed or one synthesis serves several compiles). `output_feedback_measurement`
is the same for output feedback's measurement (the spec's sensed nodes, or a plant file's C)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mesocircuit.core.errors import InputError

if TYPE_CHECKING:  # imported where they are used: this module loads before synthesis/ and compiler/
    from mesocircuit.realizations.compile import CompiledController
    from mesocircuit.realizations.size import SizeEstimate
    from mesocircuit.spec import Spec
    from mesocircuit.synthesis import ClosedLoopMaps

__all__ = ["SpecController", "compile_spec", "synthesize_spec", "output_feedback_measurement", "spec_measurement"]


@dataclass(frozen=True, eq=False)
class SpecController:
    """What `compile_spec` built: the synthesized `maps`, the `compiled` controller (its graph, its
    tolerance and realization) and the `size` estimate the spec was checked against (None when the
    maps were given, so nothing was synthesized)."""

    maps: "ClosedLoopMaps"
    compiled: "CompiledController"
    size: "SizeEstimate | None" = None

    @property
    def graph(self):
        return self.compiled.graph


def synthesize_spec(spec, *, plant=None, problem=None, stages=None):
    """The spec's closed-loop maps: the size guard (which refuses a problem this machine cannot
    solve, before any memory is spent), then `synthesize` with the spec's settings. `plant` and
    `problem` replace the spec's (the figures solve other methods and actuator subsets of one spec);
    `stages` is a progress.Stages whose "size check" and "synthesis" stages this starts."""
    _check_spec(spec, "synthesize_spec")
    maps, _ = _synthesize(spec, plant, problem, stages)
    return maps


def compile_spec(spec, *, plant=None, problem=None, maps=None, tol: float | None = None, stages=None,
                 measurement=None) -> SpecController:
    """Synthesize a spec's problem and compile the maps, as every command does.

    The size guard first (a problem too large for the machine is refused before any memory is
    spent), then `synthesize` with the spec's settings (unless `maps`, already synthesized for it,
    are given), then `compile_maps` with the spec's realization and compile tolerance. The spec's
    realization applies to its own method; another method gets that method's default.

    Parameters
    ----------
    spec : Spec
        From `load_spec` or `spec_from_options`.
    plant : Plant, optional
        Replaces the spec's plant.
    problem : SynthesisProblem, optional
        Replaces the spec's problem.
    maps : ClosedLoopMaps, optional
        Maps already synthesized for this spec: compile them only (not together with `plant` or
        `problem`).
    tol : float, optional
        Replaces the spec's compile tolerance (one synthesis, several tolerances).
    stages : progress.Stages, optional
        Receives the "size check", "synthesis" and "compile" stages.
    measurement : Measurement, optional
        y = C x + v (see `output_feedback_measurement`): output feedback (conventions section 9), the
        four maps compiled by the same `compile_maps` through the output-feedback realization (no size
        estimate: ``size`` is None).

    Returns
    -------
    SpecController
        ``maps`` (ClosedLoopMaps), ``compiled`` (CompiledController), ``graph`` (its SignalGraph)
        and ``size`` (the size estimate; None when `maps` were given).

    Raises
    ------
    TypeError
        `spec` is not a Spec.
    InputError
        Both `maps` and a plant or problem, or a problem that does not fit the plant or the
        machine (`SizeError`).
    InfeasibleError, SolverError
        As `synthesize` raises them.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> built = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> built.graph.n_nodes, built.maps.horizon, built.compiled.gains_kept
    (8, 20, 688)
    >>> coarse = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")), maps=built.maps, tol=1e-4)
    >>> coarse.compiled.gains_kept < built.compiled.gains_kept        # fewer gains kept, same maps
    True
    """
    _check_spec(spec, "compile_spec")
    size = None
    if maps is None and measurement is not None:
        maps = _synthesize_output_feedback(spec, measurement, stages)
    elif maps is None:
        maps, size = _synthesize(spec, plant, problem, stages)
    elif plant is not None or problem is not None:
        raise InputError("compile_spec: give either maps or the plant/problem to synthesize them from, not both")
    from mesocircuit.realizations.compile import compile_maps

    if stages is not None:
        stages.start("compile")
    compiled = compile_maps(maps, tol=spec.compile_tol if tol is None else tol,
                            realization=None if measurement is not None else _realization(spec, maps.method))
    return SpecController(maps=maps, compiled=compiled, size=size)


def _check_spec(spec, what: str) -> None:
    from mesocircuit.spec import Spec

    if not isinstance(spec, Spec):
        raise TypeError(f"{what} needs a Spec (from load_spec or spec_from_options), got "
                        f"{type(spec).__name__}")


def _synthesize(spec, plant, problem, stages):
    from mesocircuit.realizations.size import check_size
    from mesocircuit.synthesis import synthesize

    plant = spec.plant if plant is None else plant
    problem = spec.problem if problem is None else problem
    if stages is not None:
        stages.start("size check")
    size = check_size(plant, problem, settings=spec.settings)
    if stages is not None:
        stages.start("synthesis")
    maps = synthesize(plant, problem, spec.settings)
    if spec.refine is not None and problem.method == spec.problem.method:   # the spec's own design, refined
        from mesocircuit.synthesis.refine import refine_controller

        if stages is not None:
            stages.start("refinement")
        maps = refine_controller(maps, spec.refine)
    return maps, size


def _synthesize_output_feedback(spec, meas, stages):
    """The spec's output-feedback maps for measurement `meas` (synthesize_output_feedback); rfd is refused."""
    from mesocircuit.synthesis.outfb import synthesize_output_feedback

    if spec.problem.rfd is not None:
        raise InputError("rfd chooses actuators for state feedback only; under output feedback rfd_sensors "
                         "(--rfd-sensors) chooses sensors: drop rfd, or use feedback = \"state\"")
    if stages is not None:
        stages.start("synthesis")
    if spec.values.get("synthesis.parametrization") == "iop":   # the IOP, a circuit of its own (realizations/iop.py)
        from mesocircuit.synthesis.outfb.iop import synthesize_iop

        return synthesize_iop(spec.plant, spec.problem, meas)
    return synthesize_output_feedback(spec.plant, spec.problem, meas, quiet=spec.settings.quiet)


def spec_measurement(spec):
    """What an output-feedback run of `spec` measures (its `synthesis.sensed` nodes or its plant file's C, with its
    measurement and process noise), or None when the spec asks for state feedback (`synthesis.feedback`)."""
    if spec.values.get("synthesis.feedback") != "output":
        return None
    return output_feedback_measurement(spec, spec.values.get("synthesis.sensed"),
                                       sigma_v=spec.values["synthesis.measurement_noise"],
                                       sigma_w=spec.values["synthesis.process_noise"])


def _realization(spec, method):
    """The spec's realization where it realizes `method` (the spec's own), else the method's default."""
    from mesocircuit.core.methods import Method

    return spec.realization if Method(method) == Method(spec.problem.method) else None


def output_feedback_measurement(spec: "Spec", sensed=None, sigma_v: float = 0.1, sigma_w: float = 1.0):
    """What the run measures: the plant file's C (and sensor_node) when the spec's plant is a file holding C,
    else `sensed` nodes (default "all") measuring their states. A file's C and `sensed` together are refused."""
    from mesocircuit.synthesis.outfb import measurement

    if spec.values.get("plant.kind") == "matrices" and spec.values.get("plant.file") is not None:
        from mesocircuit.core.display import display_path
        from mesocircuit.io.plant_files import load_output_plant_file

        path = spec.values["plant.file"]
        _, meas = load_output_plant_file(path, sigma_v=sigma_v, sigma_w=sigma_w, dt=spec.values.get("plant.dt"))
        if meas is not None:
            if sensed is not None:
                raise InputError(f"--sensed and the C in {display_path(path)} both say what is measured; drop "
                                 f"--sensed to use the file's C, or store the file without C")
            return meas
    return measurement(spec.plant, "all" if sensed is None else sensed, sigma_v=sigma_v, sigma_w=sigma_w)
