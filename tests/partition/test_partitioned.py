"""The partitioned compile (issue 32 section 1) on a real LocalCluster of 2 worker processes: every
pass summed over the parts equals the whole-graph pass bit for bit, the per-part tables equal the
whole graph cut by the same partition, and the sharded folder round-trips, detects tampering and
appears whole or not at all."""

import json

import numpy as np
import pytest

from mesocircuit.analysis import check_causality, check_realization, classify_edges, count_pathways, memory
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.graph import BlockKind, EdgeClass, Role
from mesocircuit.partition import shards
from mesocircuit.partition.run import partitioned_compile
from mesocircuit.partition.whole import partitioned_loops, shard_graph
from mesocircuit.synthesis import synthesize
from mesocircuit.synthesis.families import grid, ring
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

PROBLEM = SynthesisProblem(locality=2, comm_speed=1.0, horizon=20)


def _two_state_chain(n):
    """A 2-state-per-node chain (position and velocity, coupled to the neighbours' positions)."""
    import networkx as nx
    import scipy.sparse as sp

    A = sp.lil_array((2 * n, 2 * n))
    for v in range(n):
        A[2 * v, 2 * v] = 1.0
        A[2 * v, 2 * v + 1] = 0.1
        A[2 * v + 1, 2 * v + 1] = 0.9
        for u in (v - 1, v + 1):
            if 0 <= u < n:
                A[2 * v + 1, 2 * u] = 0.2
    acts = np.arange(0, n, 2)
    B = sp.csr_array((np.ones(acts.size), (2 * acts + 1, np.arange(acts.size))), shape=(2 * n, acts.size))
    return Plant(A=sp.csr_array(A), B=B, state_node=np.repeat(np.arange(n), 2), actuator_node=acts,
                 topology=nx.path_graph(n))


def _whole(plant, problem, realization_check, realization=None):
    maps = synthesize(plant, problem)
    cc = compile_maps(maps, realization=realization)
    g = cc.graph
    out = dict(cc=cc, maps=maps, graph=g, cls=classify_edges(g, check=False), pw=count_pathways(g, maps),
               mem=memory(g), caus=check_causality(g))
    if realization_check:
        out["real"] = check_realization(g, maps, grouping="none")
    return out


def _assert_equal(res, w, realization_check, price_exact=True):
    c = res.counts
    assert c["classes"] == w["cls"].counts
    assert c["realized"] == w["pw"].realized and c["allowed"] == w["pw"].allowed
    assert c["realized_links"] == w["pw"].links["realized"] and c["allowed_links"] == w["pw"].links["allowed"]
    mem = w["mem"]
    assert (c["cells_total"], c["link_elements"], c["memory_total"]) == (mem.cells_total, mem.link_elements, mem.total)
    assert np.array_equal(c["cells_per_node"], mem.cells_per_node)
    assert np.array_equal(c["redundancy"], mem.redundancy)
    assert c["signals_per_step"] == mem.signals_per_step
    caus = w["caus"]
    assert (c["n_loops"], c["n_unavailable"], c["n_lag_mismatch"]) == (caus.n_loops, caus.n_unavailable,
                                                                      caus.n_lag_mismatch)
    cc = w["cc"]
    assert (c["gains_kept"], c["gains_dropped"]) == (cc.gains_kept, cc.gains_dropped)
    if price_exact:
        assert c["tolerance_price"] == cc.realization_error
    else:   # M-Design's response runs the open plant, whose round-off leaves any halo: equal to round-off
        assert c["tolerance_price"] == pytest.approx(cc.realization_error, abs=1e-15)
    assert c["blocks"] == cc.graph.n_blocks - 1      # every block but the plant's
    assert c["edges"] == cc.graph.n_edges
    if realization_check:
        assert np.array_equal(c["per_k_R"], w["real"].per_k_R, equal_nan=True)
        assert np.array_equal(c["per_k_M"], w["real"].per_k_M, equal_nan=True)
    # the cost is summed per part: equal to round-off (not bit for bit: the order of the sum differs)
    assert res.h2_cost == pytest.approx(w["maps"].h2_cost, rel=1e-12)


def _assert_tables(folder, res, graph):
    tables, boundary = shard_graph(graph, res.partition.part_of)
    for p, (b, e) in enumerate(tables):
        fb, fe = shards.read_part(folder, p)
        for name in b:
            assert np.array_equal(fb[name], b[name]), (p, name)
        for name in e:
            assert np.array_equal(fe[name], e[name]), (p, name)
    for name in boundary:
        assert np.array_equal(res.boundary[name], boundary[name])


CASES = [("ring", lambda: ring(130), (1, 2, 7, 64), True),
         ("ring-10k", lambda: ring(10_000), (7,), False),
         ("grid", lambda: grid(9), (7,), True),
         ("jittered", lambda: ring(200, jitter=0.3, seed=3), (7,), True),
         ("two-state", lambda: _two_state_chain(40), (7,), True)]


@pytest.mark.parametrize("name,make,parts,realization_check", CASES, ids=[c[0] for c in CASES])
def test_partitioned_equals_whole_graph(cluster_client, tmp_path, name, make, parts, realization_check):
    plant = make()
    w = _whole(plant, PROBLEM, realization_check)
    for P in parts:
        folder = tmp_path / f"g{P}"
        res = partitioned_compile(plant, PROBLEM, P, client=cluster_client, graph_dir=folder,
                                  realization_check=realization_check)
        _assert_equal(res, w, realization_check)
        _assert_tables(folder, res, w["graph"])
        summary = shards.check_graph_dir(folder)
        assert summary["parts"] == P and summary["blocks"] == res.counts["blocks"]


VARIANTS = [("mdesign", dict(method="mdesign"), None), ("wires", {}, "wires"), ("broadcast", {}, "broadcast"),
            ("directed", dict(locality_graph="directed"), None)]


@pytest.mark.parametrize("name,changes,realization", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_other_methods_realizations_and_directed_locality(cluster_client, tmp_path, name, changes, realization):
    plant = ring(60, jitter=0.2, seed=2)
    problem = SynthesisProblem(**dict(dict(locality=2, comm_speed=1.0, horizon=10), **changes))
    w = _whole(plant, problem, False, realization)
    res = partitioned_compile(plant, problem, 7, client=cluster_client, graph_dir=tmp_path / "g", realization=realization)
    _assert_equal(res, w, False, price_exact=name != "mdesign")
    _assert_tables(tmp_path / "g", res, w["graph"])


def test_the_paper_ring_family_counts_and_cost(cluster_client):
    res = partitioned_compile(ring(1000), PROBLEM, 7, client=cluster_client)
    assert res.counts["realized"] == {"forward": 500, "predictive_ifp": 1000, "communicative_ifp": 4000}
    assert res.normalized_cost == pytest.approx(1.037, abs=5e-4)


def _summer(graph, role, state):
    blocks = graph.blocks_of(BlockKind.SUMMER, role)
    return int(blocks[graph.index[blocks] == state][0])


def _linked_lag0_gain(b, g, reader, source):
    link = b.add_block(BlockKind.LINK, reader, role=Role.LINK, value=0.0, source=source)
    gain = b.add_block(BlockKind.GAIN, reader, role=Role.R_GAIN, value=0.5, index=reader, source=source, k=1, lag=0)
    b.connect(_summer(g, Role.DELTA, source), link, intent=EdgeClass.COMMUNICATIVE_IFP)
    b.connect(link, gain, intent=EdgeClass.COMMUNICATIVE_IFP)
    b.connect(gain, _summer(g, Role.XHAT, reader), intent=EdgeClass.PREDICTIVE_IFP)


def test_a_delay_free_cycle_across_a_boundary_is_found(paper_graph):
    """delta-hat_1 -> link (latency 0) -> lag-0 gain at node 3 -> x-hat_3 -> delta-hat_3 -> ... -> node 1,
    with nodes 1 and 3 in different parts; plus a loop inside one part (a lag-0 R gain at node 5)."""
    g = paper_graph
    b = g.thaw()
    for reader, source in ((3, 1), (1, 3)):
        _linked_lag0_gain(b, g, reader, source)
    gain = b.add_block(BlockKind.GAIN, 5, role=Role.R_GAIN, value=0.5, index=5, source=5, k=1, lag=0)
    b.connect(_summer(g, Role.DELTA, 5), gain)
    b.connect(gain, _summer(g, Role.XHAT, 5))
    edited = b.build()
    whole = check_causality(edited).n_loops
    assert whole == 2
    for part_of in (np.array([0, 0, 1, 1, 0, 0, 1, 1]), np.array([0, 1, 2, 3, 0, 1, 2, 3]), np.zeros(8, int),
                    np.arange(8)):
        got = partitioned_loops(edited, part_of)
        assert got["n_loops"] == whole
        assert len(got["across"]) == (1 if part_of[1] != part_of[3] else 0)


# ------------------------------------------------------------------ the sharded folder


@pytest.fixture(scope="module")
def folder(cluster_client, tmp_path_factory):
    path = tmp_path_factory.mktemp("shards") / "graph"
    partitioned_compile(ring(100), PROBLEM, 4, client=cluster_client, graph_dir=path)
    return path


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_check_accepts_the_folder_and_names_its_parts(folder):
    man = json.loads((folder / "manifest.json").read_text())
    assert man["schema"] == shards.SCHEMA and len(man["parts"]) == 4
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["manifest.json"] + [f"part-{p:05d}.{t}.parquet" for p in range(4) for t in ("blocks", "edges")])
    assert shards.check_graph_dir(folder)["boundary"] == len(man["boundary"]["key"]) > 0


def test_check_detects_a_changed_shard(folder, tmp_path):
    bad = _copy(folder, tmp_path / "bad")
    path = bad / "part-00002.edges.parquet"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="part 2.*sha256"):
        shards.check_graph_dir(bad)


def test_check_detects_an_unmatched_boundary_link(folder, tmp_path):
    """A shard rewritten consistently (its checksum updated) but with one export dropped."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    bad = _copy(folder, tmp_path / "bad")
    man = json.loads((bad / "manifest.json").read_text())
    p = man["boundary"]["src_part"][0]
    blocks, edges = shards.read_part(bad, p)
    drop = int(np.flatnonzero(edges["dst"] == -1)[0])
    edges = {k: np.delete(v, drop) for k, v in edges.items()}
    name = f"part-{p:05d}.edges.parquet"
    pq.write_table(pa.table(edges), bad / name)
    man["parts"][p]["files"][name] = shards._sha256(bad / name)
    (bad / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(InputError, match="not matched on both sides"):
        shards.check_graph_dir(bad)


def test_the_folder_appears_whole_or_not_at_all(cluster_client, tmp_path, monkeypatch):
    """A failure after the shards are written leaves no folder and no temporary folder behind; an
    existing graph folder is replaced only by a complete one."""
    target = tmp_path / "g"
    from mesocircuit.partition import run as run_mod

    def boom(*args, **kwargs):
        raise RuntimeError("killed before the manifest")

    monkeypatch.setattr(run_mod.shard_io, "commit_folder", boom)
    with pytest.raises(RuntimeError):
        partitioned_compile(ring(40), PROBLEM, 2, client=cluster_client, graph_dir=target)
    assert not target.exists() and list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    partitioned_compile(ring(40), PROBLEM, 2, client=cluster_client, graph_dir=target)
    first = shards.check_graph_dir(target)
    partitioned_compile(ring(60), PROBLEM, 3, client=cluster_client, graph_dir=target)
    assert shards.check_graph_dir(target)["parts"] == 3 != first["parts"]
    assert [p.name for p in tmp_path.iterdir()] == ["g"]


def test_a_folder_that_is_not_a_graph_folder_is_refused(cluster_client, tmp_path):
    (tmp_path / "g").mkdir()
    (tmp_path / "g" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not a sharded graph folder"):
        partitioned_compile(ring(20), PROBLEM, 2, client=cluster_client, graph_dir=tmp_path / "g")
