"""The Python API as a user meets it: `import mesocircuit as mc` exposes every layer's entry points
and stays cheap (heavy libraries load only where used, checked through sys.modules in a fresh
interpreter), `mc.run` equals the CLI's JSON, every result object prints as one short line and
shows as a table or drawing in a notebook, and the user guide's Python example (docs/guide/12-python.md) runs as written."""

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import mesocircuit as mc

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "paper_ring.toml"
HEAVY = ("sympy", "cvxpy", "matplotlib", "dask", "networkx")
SVG = "{http://www.w3.org/2000/svg}"


def _modules_after(code: str, cwd=None) -> tuple[set, str]:
    """Run `code` in a fresh interpreter; return the top-level modules it imported and its stdout."""
    probe = code + "\nimport sys\nprint('MODULES', ' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("MODULES ")][-1]
    return set(line.split()[1:]), proc.stdout


def _cli(*args) -> str:
    argv = ", ".join(repr(str(a)) for a in args)
    return ("import contextlib, io\nfrom mesocircuit.cli import main\n"
            f"with contextlib.redirect_stdout(io.StringIO()):\n    code = main([{argv}])\n"
            "assert code == 0, code\n")


# ------------------------------------------------------------------ one import, cheap start

def test_one_import_exposes_each_layers_entry_points():
    from mesocircuit import analysis, graph, pipeline, spec, synthesis
    from mesocircuit.realizations import compile as compiler

    expected = {
        "ring": synthesis.ring, "chain": synthesis.chain, "grid": synthesis.grid, "from_graph": synthesis.from_graph,
        "Plant": synthesis.Plant, "SynthesisProblem": synthesis.SynthesisProblem, "synthesize": synthesis.synthesize,
        "compile_maps": compiler.compile_maps, "analyze": analysis.analyze,
        "numerical_health": analysis.numerical_health, "simulate": graph.simulate, "load_spec": spec.load_spec,
        "run": pipeline.run, "Result": pipeline.Result,
    }
    for name, obj in expected.items():
        assert getattr(mc, name) is obj, name
        assert name in mc.__all__ and name in dir(mc)
    with pytest.raises(AttributeError, match="no attribute 'rung'"):
        mc.rung  # noqa: B018


def test_import_mesocircuit_loads_no_numerical_library():
    mods, _ = _modules_after("import mesocircuit")
    assert not mods & {"numpy", "scipy", *HEAVY}


def test_help_imports_none_of_the_heavy_libraries():
    mods, _ = _modules_after("from mesocircuit.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n"
                             "    pass\n")
    assert "argparse" in mods  # the probe really ran the parser
    assert not mods & set(HEAVY)


def test_paper_ring_compile_loads_no_solver_stack_unless_asked(tmp_path):
    # one fresh interpreter runs three compiles in turn; each step's modules include the earlier ones'
    step = "import sys\nprint('MODULES', ' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    code = (_cli("compile", SPEC, "--quiet", "--json", tmp_path / "r.json") + step
            + _cli("compile", SPEC, "--quiet", "--horizon", 4, "--node", 2, "--equations") + step
            + _cli("compile", SPEC, "--quiet", "--horizon", 4, "--solver", "cvxpy"))  # T = 4: the load is the point
    _, out = _modules_after(code)
    plain, equations, cvxpy = (set(ln.split()[1:]) for ln in out.splitlines() if ln.startswith("MODULES "))
    assert (tmp_path / "r.json").exists()
    assert not plain & {"cvxpy", "dask", "distributed", "matplotlib", "sympy"}
    # asking for them loads them: the equations (and not the solver stack), then the monolithic solver
    assert "sympy" in equations and "cvxpy" not in equations
    assert "cvxpy" in cvxpy


def _loaded(code: str) -> set:
    """The full names of the modules a fresh interpreter holds after running `code`."""
    probe = code + "\nimport sys\nprint('LOADED', ' '.join(sorted(sys.modules)))\n"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return set([ln for ln in proc.stdout.splitlines() if ln.startswith("LOADED ")][-1].split()[1:])


def test_paper_ring_compile_builds_no_topology_graph_and_loads_no_refinement():
    # the ring's hop tables come from its edge array; the refinement only loads for a [refine] table
    loaded = _loaded(_cli("compile", SPEC, "--quiet"))
    assert "mesocircuit.pipeline" in loaded and "scipy.linalg" in loaded  # the probe compiled (and solved)
    assert "networkx" not in loaded
    assert not loaded & {"mesocircuit.synthesis.refine", "mesocircuit.synthesis.refine_equation"}
    # a user who asks for the topology still gets the networkx graph
    assert "networkx" in _loaded("import mesocircuit as mc\nassert mc.ring().topology.number_of_edges() == 8")


def test_checking_a_graph_file_loads_no_dense_linear_algebra(tmp_path):
    # `mesocircuit check` reads a graph: neither the solvers' scipy.linalg nor networkx is loaded for it
    path = tmp_path / "ring.json"
    _modules_after(_cli("compile", SPEC, "--quiet", "--graph-json", path))
    loaded = _loaded(_cli("check", path))
    assert "mesocircuit.analysis.causality" in loaded
    assert not loaded & {"scipy.linalg", "scipy.sparse.linalg", "scipy.sparse.csgraph", "networkx"}


# ------------------------------------------------------------------ run(spec) is the CLI's report

@pytest.fixture(scope="module")
def result():
    return mc.run(mc.load_spec(SPEC))


def test_run_equals_the_cli_json(result, tmp_path):
    out = tmp_path / "report.json"
    proc = subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", str(SPEC), "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert result.to_dict() == json.loads(out.read_text())
    assert result.to_json().encode() == out.read_bytes()
    # to_dict is a copy: changing it leaves the result alone
    result.to_dict()["cost"]["h2"] = -1.0
    assert result.to_dict()["cost"]["h2"] == result.maps.h2_cost


def test_run_accepts_a_path_and_refuses_other_things(result):
    assert mc.run(str(SPEC)).to_dict() == result.to_dict()
    with pytest.raises(TypeError, match="Spec"):
        mc.run({"plant": "ring"})
    with pytest.raises(mc.InputError, match="no example spec named 'nope.toml'"):
        mc.example_path("nope.toml")


# ------------------------------------------------------------------ reprs, tables, drawings

def _objects(result):
    return {"Plant": result.spec.plant, "SynthesisProblem": result.spec.problem, "ClosedLoopMaps": result.maps,
            "CompiledController": result.compiled, "AnalysisReport": result.analysis,
            "HealthReport": result.health, "Result": result}


def test_each_result_object_prints_as_one_short_line(result):
    for name, obj in _objects(result).items():
        text = repr(obj)
        assert "\n" not in text and len(text) <= 200, (name, len(text), text)
        assert text.startswith(name + "("), text
    r = result.to_dict()
    assert repr(result.spec.plant).count(result.spec.plant.name) == 1
    assert f"T={result.maps.horizon}" in repr(result.maps) and result.maps.method in repr(result.maps)
    assert f"{result.compiled.graph.n_blocks} blocks" in repr(result.compiled)
    assert f"memory {r['memory']['total']}" in repr(result.analysis) and f"memory {r['memory']['total']}" in repr(result)
    assert f"{r['cost']['normalized']:.4g}" in repr(result)


def test_reprs_stay_short_on_a_large_heterogeneous_problem():
    # 100 nodes: any list of them (actuators, weights) would run far past the 200 characters
    plant = mc.ring(100, spectral_radius=0.9, actuated="all")
    problem = mc.SynthesisProblem(method="sls", locality=1, comm_speed=1, horizon=3, fir=True,
                                  state_weight=np.diag(np.linspace(1, 2, 100)), input_weight=2.0)
    maps = mc.synthesize(plant, problem)
    for obj in (plant, problem, maps, mc.compile_maps(maps)):
        text = repr(obj)
        assert "\n" not in text and len(text) <= 200, text
    assert "<100x100 matrix>" in repr(problem) and "fir=True" in repr(problem)


def test_reports_show_as_html_tables_with_their_numbers(result):
    for obj in (result, result.analysis):
        table = ET.fromstring(obj._repr_html_())  # well-formed
        assert table.tag == "table"
        cells = [td.text for td in table.iter("td")]
        realized = result.to_dict()["pathways"]["realized"]
        allowed = result.to_dict()["pathways"]["allowed"]
        assert f"{allowed['communicative_ifp']} / {realized['communicative_ifp']}" in cells
        assert str(result.to_dict()["memory"]["total"]) in cells


def _clusters(svg_text):
    root = ET.fromstring(svg_text)
    return sorted(g.get("id") for g in root.iter(f"{SVG}g")
                  if g.get("class") == "cluster" and g.get("id").startswith("cluster_node_"))


def test_a_compiled_controller_shows_its_network_and_node_views_as_svg(result, tmp_path):
    nodes = result.spec.plant.n_nodes
    assert _clusters(result.compiled._repr_svg_()) == sorted(f"cluster_node_{i}" for i in range(nodes))
    assert _clusters(result.compiled.view(3)._repr_svg_()) == ["cluster_node_3"]
    assert _clusters(result.view(3)._repr_svg_()) == ["cluster_node_3"]
    saved = result.view().save(tmp_path / "ring.svg")
    assert _clusters(saved.read_text()) == _clusters(result.compiled._repr_svg_())


def test_too_large_a_network_shows_as_text_not_a_drawing():
    maps = mc.synthesize(mc.ring(201, actuated="all"),
                         mc.SynthesisProblem(method="sls", locality=1, comm_speed=1, horizon=3))
    compiled = mc.compile_maps(maps)
    assert compiled._repr_svg_() is None  # the notebook falls back to the one-line repr
    assert _clusters(compiled.view(5)._repr_svg_()) == ["cluster_node_5"]


# ------------------------------------------------------------------ the user guide's example

def test_readme_python_example_runs_as_written(tmp_path):
    # the example moved from the README to the user guide's Python API page
    readme = (ROOT / "docs" / "guide" / "12-python.md").read_text(encoding="utf-8")
    section = readme[readme.index("# The Python API"):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    assert "w = " in code  # complete: every name it uses is defined
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("Result(")
    assert "u_1(t) = " in proc.stdout
    assert _clusters((tmp_path / "node3.svg").read_text()) == ["cluster_node_3"]


# ------------------------------------------------------------------ issue 24: more results, one line each

@pytest.fixture(scope="module")
def experiments(result):
    ablation = mc.ablate(result, groups=("classes", "nodes", "links"))
    swept = mc.sweep(result.spec, {"locality": ["1", "2"]}, workers=1, progress=False)
    return ablation, swept


def test_experiment_results_graphs_and_specs_print_as_one_short_line(result, experiments):
    ablation, swept = experiments
    objects = {"AblationResult": ablation, "Ablation": ablation.links[0], "SweepResult": swept,
               "SignalGraph": result.compiled.graph, "Spec": result.spec}
    for name, obj in objects.items():
        text = repr(obj)
        assert "\n" not in text and len(text) <= 200, (name, len(text), text)
        assert text.startswith(name + "("), text
    assert f"links {len(ablation.links)}" in repr(ablation) and "2 points, 1 infeasible" in repr(swept)
    assert "array(" not in repr(result.compiled.graph)


def test_maps_health_plant_ablation_and_sweep_show_as_html_tables(result, experiments):
    ablation, swept = experiments
    for obj in (result.maps, result.health, result.spec.plant, ablation, swept):
        table = ET.fromstring(obj._repr_html_())
        assert table.tag == "table", type(obj).__name__
    cells = [td.text for td in ET.fromstring(result.maps._repr_html_()).iter("td")]
    assert f"{result.maps.h2_cost:.4g}" in cells
    sweep_cells = [td.text for td in ET.fromstring(swept._repr_html_()).iter("td")]
    assert "locality" in sweep_cells  # the infeasible point's cause code


def test_a_compiled_controllers_notebook_view_shows_the_costs_of_its_maps(result):
    import html

    page = html.unescape(result.compiled._repr_html_())
    assert f"normalized <b>{result.maps.normalized_cost:.4f}</b>" in page
    assert "H2 n/a" not in page


def test_the_report_holds_the_implemented_loop_h2_beside_the_designed_one(result, experiments):
    ablation, _ = experiments
    cost = result.to_dict()["cost"]
    assert cost["h2"] == pytest.approx(result.maps.h2_cost)
    # what ablate calls the intact cost: the same number, computed by the same frequency-domain sum
    assert cost["implemented_h2"] == pytest.approx(ablation.intact_h2, rel=1e-8)
    assert "infinite horizon" in cost["implemented_note"]


def test_plant_from_matrices_follows_the_plant_file_rules():
    A = np.array([[-1.0, 0.5], [0.5, -1.0]])  # a continuous-time generator's look
    B = np.array([[1.0], [0.0]])
    with pytest.raises(mc.InputError, match="looks continuous-time.*dt="):
        mc.plant_from_matrices(A, B)
    assert mc.plant_from_matrices(A, B, dt=0.1).n_states == 2  # dt says it is discrete-time
    with pytest.raises(mc.InputError, match=r"looks transposed.*B\.T"):
        mc.plant_from_matrices(0.9 * np.eye(3), np.ones((1, 3)))


def test_spec_from_options_infers_the_plant_kind_from_a_file(tmp_path):
    plant = mc.chain(5, spectral_radius=1.2, actuated="all")
    mc.save_plant_npz(tmp_path / "c5.npz", plant.A, plant.B)
    spec = mc.spec_from_options(file=str(tmp_path / "c5.npz"), locality=2, horizon=6)
    assert spec.plant.n_nodes == 5 and spec.values["plant.kind"] == "matrices"
    with pytest.raises(mc.InputError, match="did you mean 'locality'"):
        mc.spec_from_options(locallity=2)
    with pytest.raises(mc.InputError, match="did you mean 'sls'"):
        mc.spec_from_options(method="slss")
