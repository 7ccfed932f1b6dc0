"""The result objects' displays (issue 30): every class shows itself through methods of its own class body,
which no import replaces, so a notebook shows the same thing whatever was imported first; a compiled
controller's notebook page is the interactive viewer (its own page for output feedback) in either import
order; and every one-line repr and HTML table is byte for byte what it was before the displays moved
(tests/data/displays_paper_ring.json, captured from the earlier code)."""

import dataclasses
import html
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import mesocircuit as mc

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = json.loads((ROOT / "tests" / "data" / "displays_paper_ring.json").read_text(encoding="utf-8"))["displays"]

# (module, class) of every class with a display of its own, below the application layer
CLASSES = (("mesocircuit.synthesis.plant", "Plant"), ("mesocircuit.synthesis.problem", "SynthesisProblem"),
           ("mesocircuit.synthesis.maps", "ClosedLoopMaps"), ("mesocircuit.graph.ir", "SignalGraph"),
           ("mesocircuit.realizations.compile", "CompiledController"),
           ("mesocircuit.analysis.report", "AnalysisReport"), ("mesocircuit.realizations.health", "HealthReport"),
           ("mesocircuit.spec.build", "Spec"), ("mesocircuit.experiments.ablation", "AblationResult"),
           ("mesocircuit.experiments.ablation", "Ablation"), ("mesocircuit.experiments.sweeps", "SweepResult"))
DISPLAYS = ("__repr__", "_repr_html_", "_repr_svg_", "view")


def _python(code: str, *args) -> str:
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_display_methods_are_the_classes_own_and_no_import_replaces_them():
    # the classes' modules first, then the application (pipeline) and the package's whole API: nothing may
    # set a display afterwards
    code = f"""
import importlib
classes = [getattr(importlib.import_module(m), c) for m, c in {CLASSES!r}]
before = [(c, a, vars(c).get(a)) for c in classes for a in {DISPLAYS!r}]
import mesocircuit as mc
import mesocircuit.pipeline, mesocircuit.viewer
for name in mc.__all__:
    getattr(mc, name)
changed = [f"{{c.__name__}}.{{a}}" for c, a, f in before if vars(c).get(a) is not f]
classes.append(mesocircuit.pipeline.Result)
tables = ("Plant", "ClosedLoopMaps", "CompiledController", "AnalysisReport", "HealthReport", "AblationResult",
          "SweepResult", "Result")
without = [f"{{c.__name__}}.{{a}}" for c in classes for a in ("__repr__", "_repr_html_")
           if a not in vars(c) and (a == "__repr__" or c.__name__ in tables)]
print("CHANGED", changed, "WITHOUT", without)
"""
    out = _python(code)
    assert "CHANGED [] WITHOUT []" in out, out


_PAGES = """
import hashlib, html, re, sys
if sys.argv[1] == "api-first":   # a notebook that starts with `import mesocircuit as mc` and uses its names
    import mesocircuit as mc
    mc.run, mc.CompiledController, mc.compile_maps
from mesocircuit.examples import example_path
from mesocircuit.spec import load_spec
from mesocircuit.spec.controller import compile_spec, spec_measurement

spec = load_spec(example_path("paper_ring.toml")).with_overrides(quiet=True)
for tag, s in (("sf", spec), ("of", spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))):
    page = compile_spec(s, measurement=spec_measurement(s)).compiled._repr_html_()
    inner = html.unescape(page)
    print(tag, hashlib.sha256(page.encode()).hexdigest(), page.startswith("<iframe srcdoc="),
          re.search("<title>(.*?)</title>", inner).group(1), '"sigma_v"' in inner)
"""


def test_a_compiled_controllers_notebook_page_is_the_same_in_either_import_order():
    submodules_first = _python(_PAGES, "submodules-first").splitlines()
    api_first = _python(_PAGES, "api-first").splitlines()
    assert submodules_first == api_first
    pages = {line.split()[0]: line.split(maxsplit=2)[2] for line in api_first}
    # the interactive viewer, titled by the plant; output feedback's own page shows its measurement noise
    assert pages["sf"] == "True ring8 — mesocircuit False"
    assert pages["of"] == "True ring8 — mesocircuit True"


def test_without_a_registered_viewer_a_compiled_controller_shows_a_plain_table(monkeypatch):
    from mesocircuit.core import presenters
    from mesocircuit.realizations.compile import CompiledController

    maps = mc.synthesize(mc.ring(), mc.SynthesisProblem(locality=2, comm_speed=1))
    compiled = mc.compile_maps(maps)
    assert compiled._repr_html_().startswith("<iframe srcdoc=")
    monkeypatch.setattr(presenters, "_PRESENTERS", {})
    table = compiled._repr_html_()
    assert isinstance(compiled, CompiledController) and table.startswith('<table class="mesocircuit">')
    assert f"<td style=\"text-align:left\">{compiled.gains_kept} / {compiled.gains_dropped}</td>" in table


# ------------------------------------------------------------------ byte for byte what they were

def _same_as_before(text: str, spec_path) -> str:
    text = text.replace(repr(str(spec_path)), "<spec path>")
    return re.sub(r"\b\d+\.\d s\b", "#.# s", text)


@pytest.fixture(scope="module")
def shown():
    path = mc.example_path("paper_ring.toml")
    spec = mc.load_spec(path).with_overrides(quiet=True)
    out = {}
    for tag, s in (("sf", spec), ("of", spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))):
        r = mc.run(s)
        out.update({f"{tag}.result.repr": repr(r), f"{tag}.result.html": r._repr_html_(),
                    f"{tag}.health.repr": repr(r.health), f"{tag}.health.html": r.health._repr_html_(),
                    f"{tag}.spec.repr": repr(s), f"{tag}.plant.repr": repr(s.plant),
                    f"{tag}.plant.html": s.plant._repr_html_(), f"{tag}.problem.repr": repr(s.problem),
                    f"{tag}.compiled.repr": repr(r.compiled), f"{tag}.compiled.view.repr": repr(r.compiled.view()),
                    f"{tag}.graph.repr": repr(r.compiled.graph)})
        if tag == "sf":
            ablation = mc.ablate(r, groups=("classes", "nodes", "links"))
            swept = mc.sweep(r.spec, {"locality": ["1", "2"]}, workers=1, progress=False)
            out.update({"sf.analysis.repr": repr(r.analysis), "sf.analysis.html": r.analysis._repr_html_(),
                        "sf.maps.repr": repr(r.maps), "sf.maps.html": r.maps._repr_html_(),
                        "sf.ablation.repr": repr(ablation), "sf.ablation.html": ablation._repr_html_(),
                        "sf.ablation.entry.repr": repr(ablation.links[0]),
                        "sf.sweep.repr": repr(swept), "sf.sweep.html": swept._repr_html_()})
    return {key: _same_as_before(text, path) for key, text in out.items()}


def test_every_repr_and_table_is_byte_for_byte_what_it_was(shown):
    assert sorted(shown) == sorted(GOLDEN)
    changed = [key for key in GOLDEN if shown[key] != GOLDEN[key]]
    assert not changed, {key: (GOLDEN[key], shown[key]) for key in changed}


def test_the_tables_are_well_formed_and_the_reprs_one_short_line(shown):
    import xml.etree.ElementTree as ET

    for key, text in shown.items():
        if key.endswith(".html"):
            assert ET.fromstring(text).tag == "table", key
        else:
            assert "\n" not in text and len(text) <= 200, key


def test_a_frozen_result_class_keeps_its_own_repr_over_the_dataclass_one():
    import numpy as np

    from mesocircuit.experiments.ablation import Ablation

    # dataclass(repr=True) leaves a __repr__ of the class body alone: the arrays are never printed
    entry = Ablation(group="links", removed="link 0 -> 1", gains=np.arange(3), stable=False, spectral_radius=1.5)
    assert repr(entry) == "Ablation(links, 'link 0 -> 1', UNSTABLE (spectral radius 1.5), 3 gains removed)"
    assert dataclasses.is_dataclass(entry)


def test_every_display_imports_run_down_the_layers():
    import importlib.util

    spec = importlib.util.spec_from_file_location("layers", ROOT / "tests" / "architecture" / "layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    edges, _, _ = layers.imports()
    displays = {m for m in layers.modules() if m.endswith("display") or m.endswith(".drawing")
                or m == "mesocircuit.core.presenters"}
    # the viewer is reached from below only through the presenter registry, never by an import
    up = [(a, b, line) for a, b, line in layers.upward(edges)
          if b in displays or a in displays or b.startswith("mesocircuit.viewer") or b == "mesocircuit.notebook"]
    assert not up, up
    assert {"mesocircuit.synthesis.display", "mesocircuit.realizations.display", "mesocircuit.graph.drawing"} <= displays
    assert not [c for c in layers.cycles(edges) if displays & set(c)]
