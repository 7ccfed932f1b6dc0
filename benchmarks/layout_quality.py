"""Layout quality and time of the SVG renderer(s) on the paper's ring and a 64-node ring.

    python benchmarks/layout_quality.py [--system-dot PATH]

For each drawing (network view and node-3 view) and each renderer (graphviz-pure, found the way
mesocircuit finds it; and a system `dot` when one is given or on PATH) it prints the layout time,
the drawing's size, the total edge length and the number of edge crossings, all measured on
Graphviz's `-Tplain` output (edges as sampled Bézier curves), so the renderers are compared on
the same DOT source by the same yardstick. Timings are wall clock on whatever else this machine is
running; compare rows of one run only.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import time

import numpy as np

from mesocircuit.examples import example_path
from mesocircuit.graph.export_dot import graphviz_pure_executable, to_dot
from mesocircuit.spec import load_spec
from mesocircuit.pipeline import run


def _bezier_points(ctrl: np.ndarray, samples: int = 8) -> np.ndarray:
    """Sample a piecewise cubic Bézier curve (3k + 1 control points) into a polyline."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    pieces = []
    for s in range(0, len(ctrl) - 3, 3):
        p0, p1, p2, p3 = ctrl[s:s + 4]
        pieces.append((1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3)
    return np.vstack(pieces) if pieces else ctrl


def _plain_layout(exe: str, source: str):
    t0 = time.perf_counter()
    out = subprocess.run([exe, "-Tplain"], input=source.encode(), capture_output=True, check=True).stdout
    return time.perf_counter() - t0, out.decode("utf-8", "replace")


def _metrics(plain: str) -> dict:
    width = height = 0.0
    edges = []
    for line in plain.splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "graph":
            width, height = float(tok[2]), float(tok[3])
        elif tok[0] == "edge":
            n = int(tok[3])
            ctrl = np.array([float(v) for v in tok[4:4 + 2 * n]]).reshape(n, 2)
            edges.append((tok[1], tok[2], _bezier_points(ctrl)))
    length = sum(float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) for _, _, p in edges)
    segs = [np.stack([p[:-1], p[1:]], axis=1) for _, _, p in edges]
    crossings = 0
    for i in range(len(edges)):
        for j in range(i + 1, len(edges)):
            if set(edges[i][:2]) & set(edges[j][:2]):
                continue  # edges that share an endpoint meet there; that is not a crossing
            crossings += int(_segments_cross(segs[i], segs[j]))
    return {"width_in": width, "height_in": height, "edge_length_in": length, "crossings": crossings,
            "edges": len(edges)}


def _segments_cross(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether any segment of polyline a properly crosses any segment of polyline b."""
    p, r = a[:, None, 0], a[:, None, 1] - a[:, None, 0]
    q, s = b[None, :, 0], b[None, :, 1] - b[None, :, 0]
    cross = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / cross
        u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / cross
    return bool(np.any((np.abs(cross) > 1e-12) & (t > 1e-6) & (t < 1 - 1e-6) & (u > 1e-6) & (u < 1 - 1e-6)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system-dot", help="a Graphviz `dot` to compare against (default: `dot` on PATH, if any)")
    args = ap.parse_args()
    renderers = {"graphviz-pure": graphviz_pure_executable()}
    system = args.system_dot or shutil.which("dot")
    if system:
        renderers["system dot"] = system
    base = load_spec(example_path("paper_ring.toml")).with_overrides(quiet=True)
    print(f"{'drawing':<22}{'renderer':<15}{'time s':>8}{'size in':>14}{'edge len in':>13}{'crossings':>11}"
          f"{'edges':>7}")
    for nodes in (8, 64):
        spec = base if nodes == 8 else base.with_overrides(nodes=nodes)
        result = run(spec)
        classes = result.analysis.classification.edge_class
        for label, node in (("network", None), ("node 3", 3)):
            source = to_dot(result.compiled.graph, node=node, edge_class=classes).source
            for name, exe in renderers.items():
                elapsed, plain = _plain_layout(exe, source)
                m = _metrics(plain)
                print(f"{f'ring({nodes}) {label}':<22}{name:<15}{elapsed:>8.2f}"
                      f"{m['width_in']:>7.1f}x{m['height_in']:<6.1f}{m['edge_length_in']:>13.0f}"
                      f"{m['crossings']:>11}{m['edges']:>7}")


if __name__ == "__main__":
    main()
