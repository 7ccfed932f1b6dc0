"""Realizations from other packages (entry point group `mesocircuit.realizations`): an installed
distribution's realization is found by its name, everywhere a realization is chosen (compile_maps,
the spec key, the flag, the listing), without editing mesocircuit; a broken plugin is named with its
cause. The plugin used is a real one (tests/data/split_lines_plugin: the patch re-wired with separate
lines for prediction and actuation), installed with pip."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.realizations.base import realization_for

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "tests" / "data" / "split_lines_plugin"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The plugin distribution, installed by pip into a folder of its own (as a user's environment holds it)."""
    work = tmp_path_factory.mktemp("plugin")
    source = shutil.copytree(PLUGIN, work / "src")   # pip builds in the source tree: build there, not in tests/
    target = work / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", "--no-build-isolation",
                    "--target", str(target), str(source)], check=True, capture_output=True, text=True, timeout=300)
    assert list(target.glob("mesocircuit_split_lines-1.0.dist-info/entry_points.txt"))
    return target


def _python(site, code: str, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=600)


def test_an_installed_plugin_compiles_through_every_pass_with_the_same_closed_loop(site):
    proc = _python(site, """
        import json, sys
        import mesocircuit as mc
        from mesocircuit.analysis.health import numerical_health
        from mesocircuit.experiments.loop import implemented_h2
        maps = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml"))).maps
        assert "mesocircuit_split_lines" not in sys.modules   # nothing of the plugin runs before it is asked for
        out = {}
        for name in ("patch", "split-lines"):
            c = mc.compile_maps(maps, realization=name)
            r = mc.analyze(c.graph, c.maps)
            out[name] = dict(realization=c.realization, recorded=c.graph.provenance.realization,
                             pathways=r.pathways.realized, memory=int(r.memory.total), links=r.blocks["LINK"],
                             causal=bool(r.causality.ok), max_error=r.realization.max_error,
                             h2=implemented_h2(c.graph, c.maps), radius=numerical_health(c.graph).spectral_radius,
                             designed=float(maps.h2_cost))
        print(json.dumps(out))
    """)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    patch, split = got["patch"], got["split-lines"]
    assert split["realization"] == split["recorded"] == "split-lines"
    # every pass ran on the plugin's graph: causal, and executing it reproduces the designed maps
    assert split["causal"] and split["max_error"] <= 1e-9 * max(1.0, split["designed"])
    # the same closed loop (its implemented cost and radius are the patch's) in a different circuit
    assert split["h2"] == pytest.approx(patch["h2"], rel=1e-9)
    assert split["radius"] == pytest.approx(patch["radius"], rel=1e-9, abs=1e-12)
    assert split["pathways"] == patch["pathways"]
    assert split["memory"] > patch["memory"] and split["links"] > patch["links"]


def test_the_spec_key_the_flag_and_the_listing_see_the_plugin(site, tmp_path):
    spec = tmp_path / "ring.toml"
    text = (ROOT / "mesocircuit" / "examples" / "paper_ring.toml").read_text()
    spec.write_text(text.replace("[synthesis]", '[synthesis]\nrealization = "split-lines"', 1))
    proc = _python(site, f"""
        import contextlib, io, json
        import mesocircuit as mc
        from mesocircuit.cli import main
        print(json.dumps(mc.compile_spec(mc.load_spec({str(spec)!r})).graph.provenance.realization))
        listing = io.StringIO()
        with contextlib.redirect_stdout(listing):
            assert main(["examples"]) == 0
        print(json.dumps(listing.getvalue().splitlines()[-1]))
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["compile", "paper_ring", "--realization", "split-lines", "--quiet",
                         "--json", "r.json", "--graph-json", "g.json"]) == 0
    """, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    from_spec, listing = (json.loads(line) for line in proc.stdout.splitlines()[-2:])
    assert from_spec == "split-lines"
    assert "from installed plugins: split-lines (mesocircuit-split-lines 1.0)" in listing
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["problem"]["realization"] == "split-lines" and report["causality"]["ok"]
    # its graph file is read back and checked in a fresh process (the plugin is found by the name it records)
    check = _python(site, """
        from mesocircuit.cli import main
        raise SystemExit(main(["check", "g.json", "--json", "c.json"]))
    """, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    assert json.loads((tmp_path / "c.json").read_text())["pathways"]["realized"] == report["pathways"]["realized"]


def _dist(tmp_path, name: str, value: str, module: str) -> Path:
    """A distribution on sys.path made by hand: its module and a .dist-info with one entry point."""
    root = tmp_path / name
    info = root / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[mesocircuit.realizations]\n{name} = {value}\n")
    (root / f"{value.split(':')[0]}.py").write_text(textwrap.dedent(module))
    return root


@pytest.mark.parametrize("name, value, module, message", [
    ("broken-plug", "broken_plug:Realization", "import no_such_package_here\n",
     r"broken-plug = 'broken_plug:Realization' .*broken-plug 0.1\) failed to import: ModuleNotFoundError: "
     r"No module named 'no_such_package_here'"),
    ("function-plug", "function_plug:build", "def build(maps):\n    return maps\n",
     r"function-plug = 'function_plug:build' .* names a function, not a realization"),
    ("unnamed-plug", "unnamed_plug:Wires", "from mesocircuit.realizations.wires import SLSWires as Wires\n",
     r"names a realization called 'wires'.*set name = 'unnamed-plug'"),
    ("silent-plug", "silent_plug", "x = 1\n", r"was imported but registered no realization called 'silent-plug'"),
])
def test_a_broken_plugin_is_named_with_its_cause(tmp_path, monkeypatch, name, value, module, message):
    monkeypatch.syspath_prepend(str(_dist(tmp_path, name, value, module)))
    with pytest.raises(InputError, match=message):
        realization_for("sls", name)
    with pytest.raises(InputError, match=message):   # asked again: the same answer, not a vaguer one
        realization_for("sls", name)
    with pytest.raises(InputError, match=f"realization {name + '-missing'!r} is unknown"):
        realization_for("sls", name + "-missing")
