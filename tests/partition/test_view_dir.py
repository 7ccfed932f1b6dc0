"""`mesocircuit view DIR` on a sharded graph folder written by the partitioned compile (a real
LocalCluster of 2 worker processes): the summary equals the whole graph's analysis, and any node's
mesocircuit is byte for byte the one `view GRAPH.json --node I` draws from the whole graph, read from
the node's part and its boundary neighbours only."""

import re
import shutil

import numpy as np
import pytest

from mesocircuit.analysis import analyze
from mesocircuit.cli import main
from mesocircuit.graph.export_dot import to_dot
from mesocircuit.partition.neighbourhood import folder_neighbourhood, part_of_node
from mesocircuit.partition.shards import load_manifest

N = 40   # conftest.RING_NODES


@pytest.fixture
def setup(ring_folders):
    return ring_folders


@pytest.mark.parametrize("P", [2, 7])
@pytest.mark.parametrize("suffix", [".html", ".svg", ".dot"])
def test_a_nodes_drawing_from_the_shards_equals_the_whole_graphs(setup, tmp_path, P, suffix):
    base, _ = setup
    for node in (0, 7, N - 1):
        assert main(["view", str(base / f"g{P}"), "--node", str(node), "--out", str(tmp_path / f"d{suffix}")]) == 0
        assert main(["view", str(base / "whole.json"), "--node", str(node), "--out", str(tmp_path / f"w{suffix}")]) == 0
        assert (tmp_path / f"d{suffix}").read_bytes() == (tmp_path / f"w{suffix}").read_bytes()
        assert f"node {node}" in (tmp_path / f"d{suffix}").read_text()


def _canonical(dot: str) -> list[str]:
    """DOT lines without block and edge ids, and a bundle's tooltip members in sorted order."""
    text = re.sub(r"\b(b|bundle|e)\d+", "X", dot)
    text = re.sub(r'tooltip="([^"]*)"', lambda m: 'tooltip="' + "; ".join(sorted(m.group(1).split("; "))) + '"', text)
    return sorted(text.splitlines())


def test_the_drawing_holds_everything_the_whole_graphs_node_view_draws(setup):
    """Up to the numbering of blocks, the node view of the shards' neighbourhood is the node view of
    the whole graph itself: no block or wire around the node is missing or extra."""
    base, graph = setup
    for node in (0, 13, 22):
        sub = folder_neighbourhood(base / "g7", node)
        assert _canonical(to_dot(sub, node=node).source) == _canonical(to_dot(graph, node=node).source)


def test_a_node_is_drawn_from_its_part_and_boundary_neighbours_only(setup, tmp_path):
    """With every other part's files removed, the node is still drawn, the same."""
    base, _ = setup
    folder = shutil.copytree(base / "g7", tmp_path / "g7")
    node = 7
    man = load_manifest(folder)
    p = part_of_node(man, node)
    bnd = man["boundary"]
    near = {p} | {s for s, d in zip(bnd["src_part"], bnd["dst_part"]) if d == p} | \
           {d for s, d in zip(bnd["src_part"], bnd["dst_part"]) if s == p}
    assert len(near) < 7
    for q in set(range(7)) - near:
        for t in ("blocks", "edges"):
            (folder / f"part-{q:05d}.{t}.parquet").unlink()
    for q in near - {p}:
        (folder / f"part-{q:05d}.edges.parquet").unlink()
    assert main(["view", str(folder), "--node", str(node), "--out", str(tmp_path / "d.dot")]) == 0
    assert main(["view", str(base / "whole.json"), "--node", str(node), "--out", str(tmp_path / "w.dot")]) == 0
    assert (tmp_path / "d.dot").read_bytes() == (tmp_path / "w.dot").read_bytes()


@pytest.mark.parametrize("P", [2, 7])
def test_the_summary_equals_the_whole_graphs_analysis(setup, tmp_path, capsys, P):
    base, graph = setup
    assert main(["view", str(base / f"g{P}"), "--out", str(tmp_path / "s.html")]) == 0
    text = capsys.readouterr().out
    a = analyze(graph, realization_check=False, check=False)
    c = a.classification.counts
    assert (f"forward {c['FORWARD']}, predictive ifp {c['PREDICTIVE_IFP']}, communicative ifp "
            f"{c['COMMUNICATIVE_IFP']}, plant {c['PLANT']}") in text
    mem = a.memory
    assert f"memory     {mem.total} elements ({mem.cells_total} cells at nodes, {mem.link_elements} in links)" in text
    assert f"{graph.n_blocks - 1} blocks (+ the plant), {graph.n_edges} edges" in text
    rows = [line.split() for line in text.splitlines()[5:5 + P]]
    assert [int(r[0]) for r in rows] == list(range(P)) and sum(int(r[1]) for r in rows) == N
    page = (tmp_path / "s.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and str(mem.total) in page


def test_a_node_out_of_range_is_refused(setup, tmp_path, capsys):
    base, _ = setup
    assert main(["view", str(base / "g2"), "--node", str(N), "--out", str(tmp_path / "d.svg")]) != 0
    assert "out of range" in capsys.readouterr().err
