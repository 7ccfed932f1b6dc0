"""Determinism: the same spec gives byte-identical outputs (report JSON, DOT, graph JSON, maps) across
in-process runs and across separate processes (fresh hash seeds, fresh imports)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mesocircuit.cli import main

ROOT = Path(__file__).resolve().parents[2]
OUTPUTS = ("report.json", "graph.dot", "graph.json", "maps.npz")


def _spec(tmp_path: Path, method: str) -> Path:
    path = tmp_path / f"{method}.toml"
    path.write_text(f'[plant]\nkind = "ring"\nnodes = 8\n[synthesis]\nmethod = "{method}"\nhorizon = 10\n'
                    f'locality = 2\ncomm_speed = 1\n')
    return path


def _flags(folder: Path) -> list[str]:
    folder.mkdir()
    return ["--json", str(folder / "report.json"), "--dot", str(folder / "graph.dot"),
            "--graph-json", str(folder / "graph.json"), "--maps", str(folder / "maps.npz")]


def _read(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in OUTPUTS}


@pytest.mark.parametrize("method", ["sls", "mdesign", "lqr"])
def test_two_in_process_runs_are_byte_identical(method, tmp_path, capsys):
    spec = _spec(tmp_path, method)
    runs = []
    for i in range(2):
        folder = tmp_path / f"run{i}"
        assert main(["compile", str(spec), "--quiet", *_flags(folder)]) == 0, capsys.readouterr().err
        runs.append(_read(folder))
    for name in OUTPUTS:
        assert runs[0][name] == runs[1][name], f"{name} differs between two runs of the same spec"


def test_two_processes_give_the_bytes_of_an_in_process_run(tmp_path, capsys):
    spec = _spec(tmp_path, "sls")
    folder = tmp_path / "inproc"
    assert main(["compile", str(spec), "--quiet", *_flags(folder)]) == 0, capsys.readouterr().err
    reference = _read(folder)
    for i, seed in enumerate(("0", "12345")):
        out = tmp_path / f"proc{i}"
        env = dict(os.environ, PYTHONHASHSEED=seed)
        proc = subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", str(spec), "--quiet",
                               *_flags(out)], capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
        assert proc.returncode == 0, proc.stderr
        got = _read(out)
        for name in OUTPUTS:
            assert got[name] == reference[name], f"{name} differs in process {i} (PYTHONHASHSEED={seed})"
