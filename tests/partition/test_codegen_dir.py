"""`mesocircuit codegen --graph DIR`: the table variant per part of a sharded folder. Every part's C
compiles alone, each node's rows are the whole graph's, and on parts that are runs of consecutive
nodes the parts' tables laid end to end are the whole graph's tables."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from mesocircuit.cli import main
from mesocircuit.ccode.program import build_programs
from mesocircuit.partition.codegen import node_rows, part_programs
from mesocircuit.partition.whole import write_graph_dir
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import synthesize
from mesocircuit.synthesis.families import grid, ring
from mesocircuit.synthesis.problem import SynthesisProblem

TABLES = [f"mc_{what}_{col}" for what in ("term", "out", "act", "write") for col in ("op", "depth", "coef")] + \
         ["mc_line_len", "mc_n_send"]


def _array(text: str, name: str) -> list[str]:
    m = re.search(rf"\b{name}\[(\d+)\] = \{{(.*?)\}};(.*)", text, re.S)
    assert m, name
    return [] if "empty" in m.group(3).splitlines()[0] else [v.strip() for v in m.group(2).split(",")]


def _tables(folder) -> dict:
    text = "".join(p.read_text() for p in sorted(folder.glob("node_*.c")))
    return {name: _array(text, name) for name in TABLES}


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("P", [2, 7])
def test_every_parts_code_compiles_and_its_rows_are_the_whole_graphs(ring_folders, tmp_path, P):
    base, graph = ring_folders
    out = tmp_path / "c"
    assert main(["codegen", "--graph", str(base / f"g{P}"), "--out", str(out)]) == 0
    listing = json.loads((out / "parts.json").read_text())["parts"]
    assert len(listing) == P and sorted(v for part in listing for v in part["nodes"]) == list(range(graph.n_nodes))
    for part in listing:
        for c in sorted((out / part["folder"]).glob("*.c")):
            done = subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-c", str(c), "-o", str(tmp_path / "x.o")],
                                  capture_output=True, text=True)
            assert done.returncode == 0, (c, done.stderr)
    whole = build_programs(graph)
    for p in range(P):
        nodes, prog = part_programs(base / f"g{P}", p)
        assert nodes.tolist() == listing[p]["nodes"]
        for i, v in enumerate(nodes.tolist()):
            assert node_rows(prog, i) == node_rows(whole, v), (p, v)


CASES = [("ring", lambda: ring(30), {}, None), ("jittered-mdesign", lambda: ring(30, jitter=0.2, seed=1),
                                                dict(method="mdesign"), None),
         ("broadcast", lambda: ring(30), {}, "broadcast"), ("grid", lambda: grid(5), {}, None)]


@pytest.mark.parametrize("name,make,changes,realization", CASES, ids=[c[0] for c in CASES])
def test_the_parts_tables_end_to_end_are_the_whole_graphs_table(tmp_path, name, make, changes, realization):
    plant = make()
    problem = SynthesisProblem(**dict(dict(locality=2, comm_speed=1.0, horizon=10), **changes))
    graph = compile_maps(synthesize(plant, problem), realization=realization).graph
    from mesocircuit.ccode.api import codegen

    codegen(graph, tmp_path / "whole", variant="table")
    want = _tables(tmp_path / "whole")
    n = plant.n_nodes
    for P in (2, 7):
        write_graph_dir(graph, (np.arange(n) * P) // n, tmp_path / f"g{P}")
        assert main(["codegen", "--graph", str(tmp_path / f"g{P}"), "--out", str(tmp_path / f"c{P}")]) == 0
        got = [_tables(tmp_path / f"c{P}" / f"part-{p:05d}") for p in range(P)]
        for table in TABLES:
            assert sum((g[table] for g in got), []) == want[table], (P, table)


def test_a_folder_that_is_not_sharded_is_refused(tmp_path, capsys):
    (tmp_path / "g").mkdir()
    assert main(["codegen", "--graph", str(tmp_path / "g"), "--out", str(tmp_path / "c")]) != 0
    assert "not a sharded graph folder" in capsys.readouterr().err
