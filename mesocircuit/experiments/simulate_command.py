"""Command line of `mesocircuit simulate` (argument parsing and printing only; the run is
experiments/time_response.py, the figure figures/time_response.py). cli.py registers the subcommand;
it takes the plant, synthesis and compile flags `compile` takes."""

from __future__ import annotations

from pathlib import Path

from mesocircuit.core.errors import InputError

__all__ = ["add_parser", "cmd_simulate", "FIGURE_SUFFIXES"]

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def add_parser(sub, add_problem_flags) -> None:
    s = sub.add_parser("simulate", help="time response of the compiled controller with its plant (impulse, step or "
                                        "noise at chosen nodes): a CSV of x(t), u(t) and a figure")
    add_problem_flags(s, "simulate")  # the plant, synthesis (feedback, realization, ...) and compile keys
    g = s.add_argument_group("time response")
    g.add_argument("--disturbance", choices=("impulse", "step", "noise"), default="impulse",
                   help="unit impulse at t = 0, unit step from t = 0, or standard normal noise (default impulse)")
    g.add_argument("--at", required=True, metavar="NODES",
                   help="nodes where the disturbance enters, 0-based: 3, 0,2,5 or all (every state of each node; "
                        "with --measurement every sensor)")
    g.add_argument("--steps", type=_whole, default=None, metavar="K",
                   help="steps recorded, t = 0..K-1 (default: horizon + 1)")
    g.add_argument("--noise-seed", dest="noise_seed", type=_whole, default=None, metavar="S",
                   help="seed of --disturbance noise (default 0; same seed, same run). --seed is the plant's "
                        "jitter seed")
    g.add_argument("--measurement", action="store_true",
                   help="output feedback: disturb the measurement noise v instead of the process noise w")
    g.add_argument("--csv", help="write one row per step here: t, x0..x{n-1}, u0..u{m-1} (then y0..y{p-1} for "
                                 "output feedback)")
    g.add_argument("--figure", help="draw states and inputs over time and nodes x time heat maps of |x|, |u| "
                                    "to this file (.png, .svg or .pdf)")


def _whole(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative; give a whole number >= 0")
    return value


def cmd_simulate(args) -> int:
    from mesocircuit.core.display import display_path
    from mesocircuit.io.outputs import check_outputs, run_inputs, write_all
    from mesocircuit.core.progress import Stages
    from mesocircuit.spec.flags import spec_from_args

    spec = spec_from_args(args, "simulate", args.spec)
    outputs = {key: Path(getattr(args, key)) for key in ("csv", "figure") if getattr(args, key)}
    check_outputs(outputs, inputs=run_inputs(spec))
    if "figure" in outputs and outputs["figure"].suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"--figure {display_path(outputs['figure'])}: give a .png, .svg or .pdf file")
    if args.noise_seed is not None and args.disturbance != "noise":
        raise InputError(f"--noise-seed sets the noise sequence, but --disturbance is {args.disturbance}; drop "
                         f"--noise-seed, or use --disturbance noise")
    outfb = spec.values.get("synthesis.feedback") == "output"
    if args.measurement and not outfb:
        raise InputError("--measurement disturbs the measurement noise v of output feedback; add --feedback output, "
                         "or drop --measurement")
    from mesocircuit.experiments.time_response import parse_nodes, time_response

    parse_nodes(args.at, spec.plant.n_nodes)   # a wrong node is refused before any synthesis
    steps = spec.problem.T + 1 if args.steps is None else args.steps
    seed = args.noise_seed if args.disturbance == "noise" else None
    if seed is None and args.disturbance == "noise":
        seed = 0
    names = ["size check", "synthesis", "compile", "simulation"]
    with Stages(names, quiet=spec.settings.quiet, prefix="simulate") as st:
        graph = _output_feedback_graph(spec, st) if outfb else _state_feedback_graph(spec, st)
        st.start("simulation")
        run = time_response(graph, args.disturbance, args.at, steps, seed, measurement=args.measurement,
                            name=spec.plant.name)
        payloads = {}
        if "csv" in outputs:
            payloads[outputs["csv"]] = run.to_csv()
        if "figure" in outputs:
            from mesocircuit.figures.render import render

            payloads[outputs["figure"]] = render(run.figure(), outputs["figure"].suffix.lower()[1:], 150)
    write_all(payloads)
    print(f"mesocircuit simulate: {display_path(spec.plant.name)} ({spec.plant.n_nodes} nodes, "
          f"{spec.plant.n_states} states, {spec.plant.n_inputs} actuators; "
          f"{'output' if outfb else 'state'} feedback, {spec.problem.method}); 0-based")
    if spec.plant.discretization is not None:   # a continuous-time plant sampled here: say how
        print(f"  plant discretized: {spec.plant.discretization}")
    print(f"  {run.summary()}")
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    return 0


def _state_feedback_graph(spec, stages):
    from mesocircuit.spec.controller import compile_spec

    return compile_spec(spec, stages=stages).graph


def _output_feedback_graph(spec, stages):
    """The output-feedback controller of `spec` (its sensed nodes or its plant file's C, its noises)."""
    from mesocircuit.spec.controller import output_feedback_measurement
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis.outfb import synthesize_output_feedback

    meas = output_feedback_measurement(spec, spec.values.get("synthesis.sensed"),
                                       sigma_v=spec.values["synthesis.measurement_noise"],
                                       sigma_w=spec.values["synthesis.process_noise"])
    stages.start("synthesis")
    maps = synthesize_output_feedback(spec.plant, spec.problem, meas, quiet=spec.settings.quiet)
    stages.start("compile")
    return compile_maps(maps, tol=spec.compile_tol).graph
