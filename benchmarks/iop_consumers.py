"""The IOP circuit through the viewer and the C backend, on the README's ring (8 nodes, rho 0.8, actuated even,
T = 30, sensed all): the page's size and time and its counts against the IOP analysis, the generated code's time,
resources and, built with cc, its trajectory against the graph executor's on an impulse at every state.
Usage: python benchmarks/iop_consumers.py [--steps 90] [--variant per-node|table]
"""

import argparse
import json
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from mesocircuit.analysis.iop import analyze_iop
from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import make, parse_states
from mesocircuit.graph.execute import simulate
from mesocircuit.pipeline import run
from mesocircuit.spec.build import spec_from_options


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=90)
    ap.add_argument("--variant", default="per-node", choices=("per-node", "table"))
    args = ap.parse_args()
    result = run(spec_from_options(kind="ring", nodes=8, spectral_radius=0.8, actuated="even", horizon=30,
                                   feedback="output", parametrization="iop", quiet=True))
    compiled, graph = result.compiled, result.compiled.graph
    start = time.perf_counter()
    page = result.html()
    t_page = time.perf_counter() - start
    data = json.loads(re.search(r'<script id="mc-data" type="application/json">(.*?)</script>', page, re.S).group(1))
    an = analyze_iop(compiled)
    nodes, realized = data["nodes"], an.pathways.realized
    shown = {"forward": sum(nodes["forward"]), "predictive": sum(nodes["predictive"]),
             "communicative": sum(nodes["communicative_in"]), "sensor_sharing": sum(nodes["sharing_in"])}
    print(f"viewer: {len(page) / 1e6:.2f} MB in {t_page:.3f} s; page counts {shown}; analysis {realized}; "
          f"cells per node equal: {nodes['cells'] == (an.memory.cells_y + an.memory.cells_u).tolist()}")
    with tempfile.TemporaryDirectory(prefix="iop-codegen-") as tmp:
        start = time.perf_counter()
        code = codegen(compiled, Path(tmp) / "c", variant=args.variant)
        t_gen = time.perf_counter() - start
        start = time.perf_counter()
        make(Path(tmp) / "c")
        t_make = time.perf_counter() - start
        n, worst = graph.n_states, 0.0
        for j in range(n):
            out = subprocess.run([str(Path(tmp) / "c" / "closed_loop"), str(j), str(args.steps)], capture_output=True,
                                 text=True, check=True).stdout
            w = np.zeros((args.steps + 1, n))
            w[0, j] = 1.0
            want = simulate(graph, w).x
            worst = max(worst, float(np.abs(parse_states(out, n) - want).max() / np.abs(want).max()))
    total = code.resources.to_dict()
    print(f"codegen ({code.variant}): {t_gen:.3f} s, make {t_make:.2f} s; {compiled.gains_kept} gains; "
          f"resources {json.dumps({k: total[k] for k in total if k in ('totals', 'total')}, sort_keys=True)}")
    print(f"C harness vs graph executor: {n} impulses x {args.steps} steps, max error / peak {worst:.2e}")


if __name__ == "__main__":
    main()
