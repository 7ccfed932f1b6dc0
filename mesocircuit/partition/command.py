"""`mesocircuit compile SPEC --partitions P [--workers N | --scheduler ADDR] [--graph-dir DIR]` and
`mesocircuit check DIR`: the command-line ends of the partitioned compile (printing only)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from mesocircuit.core.errors import InputError

__all__ = ["wants_partitions", "cmd_partitioned", "cmd_check_dir", "cmd_view_partitioned", "cmd_codegen_dir"]

# what the partitioned compile does not do (yet): refused with this message rather than done wrongly
_NOT_PARTITIONED = {
    "synthesis.feedback": ("output", "output feedback"),
}


def wants_partitions(spec) -> bool:
    """--partitions given (or compile.partitions in the spec); --workers / --graph-dir without it are refused."""
    values = spec.values
    if values.get("compile.partitions") is not None:
        return True
    for name in ("workers", "graph_dir"):
        if values.get(f"compile.{name}") is not None:
            raise InputError(f"--{name.replace('_', '-')} (compile.{name}) needs --partitions P (compile.partitions)")
    return False


def cmd_partitioned(args, spec) -> int:
    from mesocircuit.partition.run import partitioned_compile

    values = spec.values
    if values.get("synthesis.feedback") == "output":
        raise InputError("the partitioned compile covers state feedback only; drop --partitions for output feedback")
    if spec.refine is not None:
        raise InputError("the partitioned compile does not refine controllers; drop --partitions or [refine]")
    from mesocircuit.spec.schema import SCHEDULER_ENV

    scheduler = spec.settings.scheduler or os.environ.get(SCHEDULER_ENV) or None
    start = time.perf_counter()
    res = partitioned_compile(spec.plant, spec.problem, int(values["compile.partitions"]), tol=spec.compile_tol,
                              realization=spec.realization, scheduler=scheduler,
                              workers=values.get("compile.workers"), graph_dir=values.get("compile.graph_dir"))
    wall = time.perf_counter() - start
    c = res.counts
    print(f"mesocircuit compile (partitioned): {spec.plant.name}, {spec.plant.n_nodes} nodes in "
          f"{res.partition.n_parts} parts ({'scheduler ' + scheduler if scheduler else 'local cluster'}), "
          f"{wall:.1f} s")
    norm = res.normalized_cost
    print(f"  cost       H2 {res.h2_cost:.6f}" + (f", normalized {norm:.6f}" if norm is not None else ""))
    print(f"  graph      {c['blocks']} blocks (+ the plant), {c['edges']} edges, gains kept {c['gains_kept']}, "
          f"dropped {c['gains_dropped']} (tolerance's price {c['tolerance_price']:.3g})")
    for which in ("allowed", "realized"):
        pw = c[which]
        print(f"  pathways   forward {pw['forward']}, predictive IFP {pw['predictive_ifp']}, "
              f"communicative IFP {pw['communicative_ifp']} ({which})")
    print(f"  memory     {c['memory_total']} elements ({c['cells_total']} cells at nodes, {c['link_elements']} in links)")
    ok = not (c["n_loops"] or c["n_unavailable"] or c["n_lag_mismatch"])
    print(f"  causality  " + ("ok" if ok else f"VIOLATED ({c['n_loops']} algebraic loop(s), {c['n_unavailable']} "
                                             f"unavailable read(s), {c['n_lag_mismatch']} lag mismatch(es))"))
    print(f"  health     {res.health}")
    if res.graph_dir:
        print(f"  wrote      {res.graph_dir}/ (sharded graph IR; 'mesocircuit check {res.graph_dir}')")
    return 0 if ok else 3


def cmd_check_dir(args) -> int:
    from mesocircuit.partition.shards import check_graph_dir

    if getattr(args, "json", None):
        raise InputError("check --json is for a graph JSON file; a sharded folder is checked and summarized only")
    summary = check_graph_dir(Path(args.graph))
    print(f"mesocircuit check: {args.graph} (sharded graph, {summary['parts']} parts, {summary['blocks']} blocks, "
          f"{summary['edges']} edges, {summary['boundary']} boundary links matched on both sides; checksums ok)")
    return 0


def cmd_view_partitioned(args) -> int:
    """`view DIR` (the summary page), `view DIR --node I` and, for the same drawing of a whole graph,
    `view GRAPH.json --node I` / `view SPEC --node I` (partition/view.py)."""
    from mesocircuit.io.atomic import atomic_write
    from mesocircuit.partition import view
    from mesocircuit.partition.neighbourhood import folder_neighbourhood, graph_neighbourhood

    out = Path(args.out)
    source = Path(args.spec) if args.spec else None
    sharded = source is not None and (source / "manifest.json").is_file()
    if args.node is None:
        summary = view.folder_summary(source)
        if out.suffix.lower() != ".html":
            raise InputError(f"view {args.spec} writes the summary page as HTML; name --out FILE.html")
        atomic_write(out, view.summary_html(summary, f"sharded graph {source.name}").encode())
        print(view.summary_text(summary, str(args.spec)))
        print(f"  wrote      {out}")
        return 0
    suffix = out.suffix.lower()
    if suffix not in view.NODE_FORMATS:
        raise InputError(f"view --node writes {', '.join(view.NODE_FORMATS)}; name --out FILE.html, .svg or .dot")
    if sharded:
        graph = folder_neighbourhood(source, args.node)
    elif source is not None and source.suffix.lower() == ".json":
        from mesocircuit.graph.export_json import read_graph_json

        graph = graph_neighbourhood(read_graph_json(source), args.node)
    else:
        from mesocircuit.spec.controller import compile_spec
        from mesocircuit.spec.flags import spec_from_args

        graph = graph_neighbourhood(compile_spec(spec_from_args(args, "view", args.spec)).compiled.graph, args.node)
    payload = view.node_drawing(graph, int(args.node), suffix)
    atomic_write(out, payload)
    print(f"wrote {out} (the mesocircuit of node {args.node}: {graph.n_blocks} blocks and {graph.n_edges} edges "
          f"around it{', read from its shards' if sharded else ''})")
    return 0


def cmd_codegen_dir(args) -> int:
    """`codegen --graph DIR --out OUT`: the table variant per part (partition/codegen.py)."""
    from mesocircuit.partition.codegen import write_part_codegen

    if args.spec:
        raise InputError("codegen --graph DIR takes no spec: the folder is the compiled controller")
    if args.variant == "per-node":
        raise InputError("codegen --graph DIR writes the table variant per part; drop --variant per-node")
    if not (Path(args.graph) / "manifest.json").is_file():
        raise InputError(f"--graph {args.graph} is not a sharded graph folder (write one with "
                         f"'compile --partitions P --graph-dir DIR')")
    done = write_part_codegen(args.graph, args.out, float32=args.float32)
    print(f"mesocircuit codegen: {args.graph} -> {args.out}/ (table variant, {done['parts']} parts, "
          f"{done['nodes']} nodes, {done['files']} files; part p's tables in part-NNNNN/, its nodes in parts.json)")
    return 0
