"""`mesocircuit codegen SPEC --out DIR` as a user runs it, and `mc.codegen(compiled, out_dir)`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.ccode import choose_variant
from mesocircuit.ccode.build import make, run_impulse
from mesocircuit.core.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "paper_ring.toml"


def mesocircuit(*args):
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_codegen_command_writes_code_that_builds_and_runs_the_designed_loop(cc, tmp_path, built):
    out = tmp_path / "ring"
    proc = mesocircuit("codegen", SPEC, "--out", out, "--variant", "table", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "cells agree with the memory pass" in proc.stdout and "table variant" in proc.stdout
    assert f"make -C {out}" in proc.stdout
    files = {p.name for p in out.iterdir()}
    assert {"Makefile", "closed_loop.c", "network.c", "network.h", "mesocircuit_nodes.h", "node_offsets.c",
            "node_ops.c", "node_coefs.c", "node_generic.c", "resources.json"} == files
    make(out)
    # the same spec as the session's paper ring: the CLI's code prints the same trajectory
    reference = built[("paper_sls", "table")]
    for j in (0, 3):
        assert np.array_equal(run_impulse(out, j, 25, 8), run_impulse(reference.folder, j, 25, 8))
    report = json.loads((out / "resources.json").read_text())
    assert report["totals"]["delay_cells"] == int(reference.code.resources.delay_cells.sum())


def test_auto_picks_per_node_for_small_networks_and_tables_for_large_ones():
    assert choose_variant("auto", 8) == "per-node"
    assert choose_variant("auto", 10_000) == "table"
    assert choose_variant("per-node", 10_000) == "per-node" and choose_variant("table", 8) == "table"


@pytest.mark.parametrize("make_bad, says", [
    (lambda d: (d / "file").write_text("x") and d / "file", "it is a file, not a folder"),
    (lambda d: d / "missing" / "deeper", "does not exist"),
])
def test_a_bad_out_folder_is_refused_before_any_work(tmp_path, make_bad, says):
    bad = make_bad(tmp_path)
    proc = mesocircuit("codegen", SPEC, "--out", bad, "--quiet")
    assert proc.returncode == 2
    assert says in proc.stderr and proc.stderr.count("\n") == 1
    assert proc.stdout == ""


def test_a_bad_variant_is_one_line_and_exit_2(tmp_path):
    proc = mesocircuit("codegen", SPEC, "--out", tmp_path / "x", "--variant", "fast")
    assert proc.returncode == 2 and "invalid choice: 'fast'" in proc.stderr
    assert not (tmp_path / "x").exists()


def test_package_level_codegen_writes_the_per_node_files(built, tmp_path):
    b = built[("fir_ring", "per-node")]
    code = mc.codegen(b.compiled, tmp_path / "fir")
    assert code.variant == "per-node"
    names = sorted(p.name for p in (tmp_path / "fir").glob("node_*.c"))
    assert names == sorted(f"node_{i}.c" for i in range(8))
    assert (tmp_path / "fir" / "node_3.c").read_text() == (b.folder / "node_3.c").read_text()
    with pytest.raises(TypeError, match="needs a CompiledController"):
        mc.codegen("not a controller", tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
