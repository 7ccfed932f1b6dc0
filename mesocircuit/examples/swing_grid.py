"""Bring your own plant: a power grid's swing equation, two states (angle, frequency) per bus.

Builds a seeded 30-bus perturbed-lattice grid (a 5 x 6 lattice with a few random lines removed and
a few short chords added, kept connected), draws each bus's inertia and damping and each line's
susceptance from a seeded RNG, discretizes the swing equation with dt = 0.25 s (mesocircuit's
`swing_plant`, semi-implicit Euler, so A stays as sparse as the grid) and puts generators at the
buses listed in GENERATORS (all but the five LOADS). It saves the plant as swing_grid.npz (A, B sparse;
state_node, actuator_node, edges, node_labels, dt) with its spec swing_grid.toml beside it, in the
current folder (or --out DIR; never inside the installed package), and runs them through the command
line, as a user with their own matrices would.

Run:  python -m mesocircuit.examples.swing_grid [--out DIR] [--no-run]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np

from mesocircuit.io.plant_files import save_plant_npz
from mesocircuit.synthesis.swing import swing_plant

HERE = Path(__file__).resolve().parent
SPEC = HERE / "swing_grid.toml"   # the shipped spec; main() writes a copy beside the .npz it writes
SEED = 2026
ROWS, COLS = 5, 6
DT = 0.25
# pure loads (no generator) at these buses; every other bus has a generator (0-based bus indices)
LOADS = [7, 10, 19, 22, 26]
GENERATORS = [b for b in range(ROWS * COLS) if b not in LOADS]


def grid_topology(seed: int = SEED) -> nx.Graph:
    """A rows x cols lattice (bus r * cols + c) with 4 random lines removed (only where the grid stays
    connected) and 4 random diagonal chords added."""
    rng = np.random.default_rng(seed)
    graph = nx.convert_node_labels_to_integers(nx.grid_2d_graph(ROWS, COLS), ordering="sorted")
    lines = sorted(graph.edges)
    removed = 0
    for idx in rng.permutation(len(lines)):
        u, v = lines[idx]
        graph.remove_edge(u, v)
        if nx.is_connected(graph):
            removed += 1
            if removed == 4:
                break
        else:
            graph.add_edge(u, v)
    added = 0
    while added < 4:
        r, c = int(rng.integers(ROWS - 1)), int(rng.integers(COLS - 1))
        u, v = r * COLS + c, (r + 1) * COLS + c + 1
        if not graph.has_edge(u, v):
            graph.add_edge(u, v)
            added += 1
    return graph


def build(seed: int = SEED):
    rng = np.random.default_rng(seed + 1)
    graph = grid_topology(seed)
    n = graph.number_of_nodes()
    for u, v in sorted(graph.edges):
        graph.edges[u, v]["susceptance"] = float(rng.uniform(0.5, 1.5))
    inertia = rng.uniform(2.0, 8.0, n)     # m_i, heterogeneous
    damping = rng.uniform(0.5, 2.0, n)     # d_i, heterogeneous
    return swing_plant(graph, inertia=inertia, damping=damping, dt=DT, generators=GENERATORS, name="swing_grid")


def save(plant, path: Path) -> None:
    edges = np.array(sorted(plant.topology.edges), dtype=np.int64)
    labels = np.array([f"bus{b}" for b in range(plant.n_nodes)])
    save_plant_npz(path, plant.A, plant.B, state_node=plant.state_node, actuator_node=plant.actuator_node,
                   edges=edges, node_labels=labels, dt=DT)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m mesocircuit.examples.swing_grid",
                                     description="write swing_grid.npz and swing_grid.toml, then compile them")
    parser.add_argument("--out", default=".", help="folder to write into (default: the current folder)")
    parser.add_argument("--no-run", dest="no_run", action="store_true", help="write the files only")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    npz, spec = out / "swing_grid.npz", out / "swing_grid.toml"
    plant = build()
    save(plant, npz)
    spec.write_text(SPEC.read_text(encoding="utf-8"), encoding="utf-8")  # file = "swing_grid.npz", beside it
    print(f"wrote {npz} and {spec}: {plant.n_nodes} buses, {plant.n_states} states "
          f"(angle, frequency per bus), {plant.n_inputs} generators at buses {GENERATORS}, "
          f"{plant.topology.number_of_edges()} lines, A with {plant.A.nnz} nonzeros")
    if args.no_run:
        return 0
    cmd = [sys.executable, "-m", "mesocircuit", "compile", str(spec), "--quiet"]
    print("running: mesocircuit " + " ".join(cmd[3:]), flush=True)
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
