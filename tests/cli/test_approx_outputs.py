"""Every output and pass on an approximately localized design (the paper's ring at d = 1, infeasible exactly):
compile as a user runs it with every output file, the passes again on the graph JSON it wrote (what `check`
runs, from the file alone), and every realization of the design (`compare`)."""

import json
import subprocess
import sys

import numpy as np

FLAGS = ["--locality", "1", "--approx-locality", "100", "--quiet"]


def test_compile_writes_every_output_and_the_graph_file_analyses_the_same(tmp_path):
    from mesocircuit.analysis import analyze
    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.graph.export_json import read_graph_json

    files = {"json": "r.json", "dot": "r.dot", "svg": "r.svg", "maps": "r.npz", "graph-json": "g.json",
             "html": "r.html"}
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "compile", "paper_ring", *FLAGS,
                           *[x for k, v in files.items() for x in (f"--{k}", v)]], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert all((tmp_path / v).stat().st_size > 0 for v in files.values())
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["causality"]["ok"] and report["realization"]["warning"] is None and report["health"]["stable"]
    graph = read_graph_json(tmp_path / "g.json")
    again = analyze(graph).to_dict()
    assert again["pathways"]["realized"] == report["pathways"]["realized"]
    assert again["memory"]["total"] == report["memory"]["total"] and again["causality"]["ok"]
    assert numerical_health(graph).spectral_radius == report["health"]["spectral_radius"]
    assert np.load(tmp_path / "r.npz")["R"].shape == (21, 8, 8)


def test_every_realization_of_the_design_is_built():
    from mesocircuit.experiments.compare import compare
    from mesocircuit.spec import load_spec
    from mesocircuit import example_path

    spec = load_spec(example_path("paper_ring")).with_values({"locality": "1", "approx_locality": "100"})
    rows = {r["realization"]: r for r in compare(spec).rows}
    assert set(rows) == {"patch", "wires", "broadcast", "plant-model"}
    radii = {name: r["spectral_radius"] for name, r in rows.items()}
    assert radii["patch"] == radii["wires"] == radii["broadcast"] < 1 < radii["plant-model"]   # it keeps A's modes
