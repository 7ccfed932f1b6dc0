"""The commands of the command line that cli.py runs (compile, check, view, figures, demo, codegen,
examples; the experiments' commands are in experiments/): argument handling, the output files and
printing only; the work happens in pipeline.py and the layers below."""

from __future__ import annotations

from pathlib import Path

from mesocircuit.cli_parser import CODEGEN_FLAGS, EXIT_CAUSALITY, EXIT_OK
from mesocircuit.cli_report import causality_lines, fmt_number, format_report
from mesocircuit.core.display import display_path  # one escaping rule for every name printed
from mesocircuit.core.errors import InputError
from mesocircuit.io.outputs import check_outputs as _check_outputs, write_all as _write_all

__all__ = ["commands_by_name"]

EQUATIONS_ALL_LIMIT = 16  # --equations without --node prints every node up to this many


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


def _spec_from_args(args):
    from mesocircuit.spec.flags import spec_from_args

    return spec_from_args(args, args.command, args.spec)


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
    report = analyze(graph, realization_check=False, check=False)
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
            analysis = analyze(graph, realization_check=False, check=False)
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
    from mesocircuit.experiments.paper_figures import write_figures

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
        print(f"  {method:<8} H2 {maps.h2_cost:9.4f}   normalized {fmt_number(maps.normalized_cost)}")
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
    from mesocircuit.experiments.paper_figures import write_figures

    with _stages(["figures"], spec.settings.quiet, "demo") as st:
        st.start("figures")
        figs = write_figures(spec, out / "figures")
    for path in figs.paths:
        print(f"  wrote      {display_path(path)}")
    return EXIT_OK


def _cmd_codegen(args) -> int:
    from mesocircuit.ccode.api import check_out_dir, codegen
    from mesocircuit.spec.controller import compile_spec, spec_measurement
    from mesocircuit.spec.flags import spec_from_args

    if args.graph:   # a sharded graph folder: mesocircuit/partition/
        from mesocircuit.partition.command import cmd_codegen_dir

        return cmd_codegen_dir(args)
    spec = spec_from_args(args, CODEGEN_FLAGS, args.spec)
    check_out_dir(args.out)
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
    from mesocircuit.core.methods import OUTFB_REALIZATIONS, REALIZATIONS, plugin_realization_names

    plugins = plugin_realization_names()   # from the package metadata: no plugin is imported
    print(f"realizations (--realization NAME, spec key synthesis.realization): "
          f"{', '.join(r for r in REALIZATIONS if r not in OUTFB_REALIZATIONS)}"
          + (f"; from installed plugins: {', '.join(f'{n} ({d})' for n, d in plugins.items())}" if plugins else ""))
    return EXIT_OK


def commands_by_name() -> dict:
    """Each command's name -> the function that runs it on the parsed arguments (returning the exit code)."""
    from mesocircuit.experiments.commands import COMMANDS as _EXPERIMENTS
    from mesocircuit.experiments.compare_command import cmd_compare as _cmd_compare
    from mesocircuit.experiments.simulate_command import cmd_simulate as _cmd_simulate

    return {"compile": _cmd_compile, "check": _cmd_check, "figures": _cmd_figures, "demo": _cmd_demo,
            "view": _cmd_view, "codegen": _cmd_codegen, "examples": _cmd_examples, "compare": _cmd_compare,
            "simulate": _cmd_simulate, **_EXPERIMENTS}
