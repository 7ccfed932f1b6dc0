"""The partitioned compile (issue 32, section 1): synthesis, compile and the analysis passes part by
part as Dask tasks, each with the halo of nodes its links reach, summed into the whole graph's
results exactly; the graph IR written as a sharded Parquet folder.

    layout.py     the partition (runs of a reverse Cuthill-McKee order) and halos
    tasks.py      what one part's tasks do (solve, halo maps, compile)
    tables.py     a part's blocks and edges as column tables, boundary links keyed on both sides
    facts.py      per-part shares of the passes (classes, pathways, memory, reads, realization check)
    causality.py  algebraic loops across parts (component summaries joined on the client)
    health.py     the implemented loop's radius: exact through Fourier modes, else a rigorous bound
    shards.py     the sharded folder: write atomically, read, check
    neighbourhood.py  one node's neighbourhood graph, from its part and its boundary neighbours
    view.py       view DIR: the summary and one node's drawing
    codegen.py    codegen --graph DIR: the table variant per part
    whole.py      a whole graph cut into the same tables (reference, hand-built graphs)
    run.py        partitioned_compile: the task graph on a LocalCluster or a given scheduler
    command.py    compile --partitions, check DIR, view DIR, codegen --graph DIR
"""

from mesocircuit.partition.run import PartitionedResult, partitioned_compile
from mesocircuit.partition.shards import check_graph_dir

__all__ = ["partitioned_compile", "PartitionedResult", "check_graph_dir"]
