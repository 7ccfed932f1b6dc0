"""A regular (non-editable) install works: the wheel built from this checkout, installed into a fresh
virtual environment, runs `mesocircuit demo` from an unrelated folder with nothing on PATH but
that environment's bin/ (so no system Graphviz), and the demo's drawings have one cluster per node.

To stay offline and well under a minute the wheel is built without build isolation (the test
extras bring setuptools) and installed with --no-deps; the new environment sees the outer one's
site-packages through a .pth line, for the dependencies only: the test checks that `mesocircuit`
itself is imported from the installed wheel, not from this checkout."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SVG = "{http://www.w3.org/2000/svg}"

pytestmark = pytest.mark.install


def _run(cmd, **kw):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=240, **kw)
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    # build from a clean copy of the sources, so the checkout gets no build/ or egg-info
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "mesocircuit", src / "mesocircuit", ignore=shutil.ignore_patterns("__pycache__"))
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
          "-w", dist, src])
    wheels = list(dist.glob("mesocircuit-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_ships_the_examples_and_no_top_level_names(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "mesocircuit/examples/paper_ring.toml" in names
    assert "mesocircuit/examples/__init__.py" in names
    tops = {n.split("/")[0] for n in names}
    assert all(t == "mesocircuit" or t.startswith("mesocircuit-") for t in tops), sorted(tops)


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory):
    env_dir = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", "--without-pip", env_dir])
    py = env_dir / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip())
    # the dependencies (numpy, scipy, graphviz-pure, ...) come from the outer environment
    outer = dict.fromkeys([sysconfig.get_path("purelib"), sysconfig.get_path("platlib")])
    (site / "zz_outer_site_packages.pth").write_text("".join(f"{p}\n" for p in outer))
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", wheel])
    return env_dir


def test_demo_runs_from_another_folder_without_system_graphviz(venv, tmp_path):
    bin_dir = venv / "bin"
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PATH=str(bin_dir), MPLBACKEND="Agg", HOME=str(tmp_path))
    assert shutil.which("dot", path=env["PATH"]) is None
    where = _run([bin_dir / "python", "-c", "import mesocircuit, mesocircuit.examples as e; "
                  "print(mesocircuit.__file__); print(e.example_path())"], cwd=work, env=env).stdout.split()
    assert all(Path(p).is_relative_to(venv) for p in where), where  # the wheel's copy, not the checkout's
    proc = _run([bin_dir / "mesocircuit", "demo", "--out", "out", "--quiet"], cwd=work, env=env)
    out = work / "out"
    report = json.loads((out / "report.json").read_text())
    nodes = report["plant"]["nodes"]
    assert f"wrote      {Path('out') / 'ring.svg'}" in proc.stdout
    ring = _clusters(out / "ring.svg")
    assert sorted(c for c in ring if c.startswith("cluster_node_")) == sorted(f"cluster_node_{i}" for i in range(nodes))
    assert [c for c in _clusters(out / "node3.svg") if c.startswith("cluster_node_")] == ["cluster_node_3"]
    assert (out / "figures" / "impulse.png").stat().st_size > 0
    # the viewer's assets (cytoscape.js, its script) ship in the wheel and are inlined into the page
    page = (out / "ring.html").read_text(encoding="utf-8")
    assert 'id="mesocircuit"' in page and "cytoscape" in page and f'"n_nodes":{nodes}' in page


def _clusters(path):
    root = ET.parse(path).getroot()
    return [g.get("id") for g in root.iter(f"{SVG}g") if g.get("class") == "cluster"]
