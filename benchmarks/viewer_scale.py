"""Time and size of `mesocircuit view` on the paper's problem over rings of 10^2, 10^3 and 10^4 nodes.

    python benchmarks/viewer_scale.py [--nodes 100,1000,10000] [--profile]

For each size it prints the pipeline's time (synthesis, compile, passes: what `compile` also pays), the
page's time (page data + HTML: what `view` adds), the page size and how it splits between the summary
(parsed at load), the detail (parsed when a node is first opened) and the inlined scripts, and the bytes
per node, so that growth reads off the last column (linear growth keeps it flat). --profile prints the
page step's ten costliest functions at the largest size. Wall clock on whatever else the machine runs.

Measured on the shared 2-core machine (paper problem: d = 2, c = 1, T = 20, every 2nd node actuated):

      nodes pipeline s  page s  view s  page MB  summary   detail  scripts  B/node
        100       0.45    0.02    0.47     0.67    0.02M    0.17M    0.47M    6653
       1000       0.80    0.20    1.00     2.38    0.18M    1.73M    0.47M    2379
      10000       7.02    1.71    8.74    19.77    1.89M   17.41M    0.47M    1977

The page grows linearly past the 0.47 MB of inlined scripts (about 2 kB a node, nine tenths of it the
gain table of the detail block); before the gain table wrote rows and sources as steps and the lag as
k minus a constant it was 26.80 MB at 10^4 nodes (detail 24.44 MB), 2.91 MB at 10^3. `mesocircuit
view paper_ring --nodes 10000 --actuated even` end to end: 8.7 s before, 9.5 s after on the same
machine minutes apart (noise: the pipeline, not the page, is most of it; 17 s under heavy load).
"""

from __future__ import annotations

import argparse
import time


def measure(n_nodes: int, profile: bool = False) -> dict:
    from mesocircuit.examples import example_path
    from mesocircuit.pipeline import run
    from mesocircuit.spec import load_spec
    from mesocircuit.viewer import html_for_graph
    from mesocircuit.viewer.data import page_data
    from mesocircuit.viewer.page import _json_for_script

    spec = load_spec(example_path("paper_ring.toml")).with_overrides(quiet=True, nodes=n_nodes,
                                                                     actuated="even")
    t0 = time.perf_counter()
    result = run(spec)
    t1 = time.perf_counter()
    if profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
    page = html_for_graph(result.compiled.graph, result.report, spec.plant.name, analysis=result.analysis)
    t2 = time.perf_counter()
    if profile:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(12)
    data = page_data(result.compiled.graph, result.report, spec.plant.name,
                     classification=result.analysis.classification, mem=result.analysis.memory)
    size = len(page.encode())
    summary = len(_json_for_script(data["summary"]).encode())
    detail = len(_json_for_script(data["detail"]).encode())
    return {"nodes": n_nodes, "pipeline_s": t1 - t0, "page_s": t2 - t1, "bytes": size, "summary": summary,
            "detail": detail, "scripts": size - summary - detail}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="100,1000,10000")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    sizes = [int(v) for v in args.nodes.split(",")]
    print(f"{'nodes':>7} {'pipeline s':>10} {'page s':>7} {'view s':>7} {'page MB':>8} {'summary':>8} "
          f"{'detail':>8} {'scripts':>8} {'B/node':>7}")
    for n in sizes:
        r = measure(n, profile=args.profile and n == max(sizes))
        print(f"{r['nodes']:>7} {r['pipeline_s']:>10.2f} {r['page_s']:>7.2f} {r['pipeline_s'] + r['page_s']:>7.2f} "
              f"{r['bytes'] / 1e6:>8.2f} {r['summary'] / 1e6:>7.2f}M {r['detail'] / 1e6:>7.2f}M "
              f"{r['scripts'] / 1e6:>7.2f}M {r['bytes'] / n:>7.0f}", flush=True)


if __name__ == "__main__":
    main()
