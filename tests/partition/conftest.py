"""A small ring compiled whole and by the partitioned compile on a real LocalCluster of 2 worker
processes (P = 2 and 7), shared by the tests of what reads a sharded folder (view, codegen)."""

import json

import pytest

from mesocircuit.graph.export_json import graph_to_json
from mesocircuit.partition.run import partitioned_compile
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import synthesize
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.problem import SynthesisProblem

RING_NODES = 40
RING_PROBLEM = SynthesisProblem(locality=2, comm_speed=1.0, horizon=20)


@pytest.fixture(scope="session")
def cluster_client():
    """A Dask client of a real LocalCluster of 2 worker processes."""
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, memory_limit="2GiB",
                           dashboard_address=":0")
    client = Client(cluster, set_as_default=False)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="session")
def ring_folders(tmp_path_factory, cluster_client):
    """(base folder holding whole.json, g2/ and g7/; the whole graph)."""
    base = tmp_path_factory.mktemp("ring_folders")
    plant = ring(RING_NODES)
    graph = compile_maps(synthesize(plant, RING_PROBLEM)).graph
    (base / "whole.json").write_text(json.dumps(graph_to_json(graph)))
    for P in (2, 7):
        partitioned_compile(plant, RING_PROBLEM, P, client=cluster_client, graph_dir=base / f"g{P}")
    return base, graph
