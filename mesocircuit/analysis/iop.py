"""The passes on an IOP graph (realizations/iop.py: u = Z^-1 Y y with y and u delay lines): the realization check
(impulses in w and v on the executed graph against the IOP's closed-loop maps R, M, N, L), classification
derived from the wiring and checked against the compiler's intents, pathway counts, memory, and the reports.

Classification rules: plant edges (plant, x sensors, C gains, measurement summers) are physical; an edge into
or out of a link carrying an action u_p' is a communicative IFP; the Z gains and the u-line cells they read
(the controller's own actions fed back) form the internal feedback, counted as predictive IFP; every other
controller edge (Y gains, y lines, actuator summers) is forward, a y link between nodes being sensor sharing.

Pathways at the paper's granularity: forward = actuated nodes with a Y gain; predictive = nodes with a Z gain;
communicative = ordered node pairs (j -> i), j != i, where node i reads an action of an actuator at j;
sensor_sharing = ordered pairs where node i reads y of a sensor at j. `allowed` counts the designed maps'
nonzero entries, `realized` the graph's kept gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.outfb import OutfbRealizationReport, check_outfb_realization
from mesocircuit.graph.ir import EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import Evaluation, Part, Storage, ValueKind, kind_is
from mesocircuit.realizations.iop import REALIZATION, Y_, Z_, iop_health

__all__ = ["IOPClasses", "classify_iop", "iop_counts", "IOPPathways", "iop_pathways", "IOPMemory", "iop_memory",
           "IOPAnalysis", "analyze_iop", "iop_row_counts", "IOP_REPORT_SCHEMA"]

IOP_REPORT_SCHEMA = "mesocircuit.iop-report/1"


@dataclass(frozen=True, eq=False)
class IOPClasses:
    """`derived[e]`: the EdgeClass of edge e from the wiring; `mismatch`: edges whose derived class differs from
    the compiler's intent; `counts`: edges per class name; `sensor_sharing`, `u_links`: links carrying y, u."""

    derived: np.ndarray
    mismatch: np.ndarray
    counts: dict
    sensor_sharing: int
    u_links: int

    @property
    def edge_class(self) -> np.ndarray:
        return self.derived


def classify_iop(graph: SignalGraph) -> IOPClasses:
    kind, role = graph.kind, graph.role
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    is_cell = kind_is(kind, "storage", Storage.CELL)
    joins = kind_is(kind, "joins_nodes", True)
    is_plant = kind_is(kind, "part", Part.PLANT)
    reads_plant = ~kind_is(kind, "plant_port", None)
    physical = is_plant | reads_plant | (is_gain & (role == Role.C_GAIN))
    y_summer = kind_is(kind, "evaluation", Evaluation.SUM) & (role == Role.Y)
    feedback = (is_gain & (role == Role.Z_GAIN)) | (is_cell & (role == Role.LINE))
    u_link = joins & (role == Role.LINK)
    derived = np.full(src.size, EdgeClass.FORWARD, dtype=np.int8)
    derived[feedback[src] | feedback[dst]] = EdgeClass.PREDICTIVE_IFP
    derived[u_link[src] | u_link[dst]] = EdgeClass.COMMUNICATIVE_IFP
    derived[physical[src] | physical[dst] | y_summer[dst]] = EdgeClass.PLANT
    derived[kind_is(kind[src], "part", Part.ACTUATOR) & is_plant[dst]] = EdgeClass.PLANT
    mismatch = np.flatnonzero(derived != graph.intent)
    counts = {c.name: int(np.count_nonzero(derived == c)) for c in EdgeClass}
    return IOPClasses(derived, mismatch, counts, int(np.count_nonzero(joins & (role == Role.Y_LINK))),
                      int(np.count_nonzero(u_link)))


def iop_counts(Y, Z, actuator_node, sensor_node) -> dict:
    """Pathway counts (module docstring) from Y, Z: (row, col) index arrays of the entries present (Y k >= 0, Z k >= 1)."""
    def pairs(reader, source):
        keep = reader != source
        return {(int(a), int(b)) for a, b in zip(source[keep], reader[keep])}

    return {"forward": len(set(actuator_node[Y[0]].tolist())), "predictive": len(set(actuator_node[Z[0]].tolist())),
            "communicative": len(pairs(actuator_node[Z[0]], actuator_node[Z[1]])),
            "sensor_sharing": len(pairs(actuator_node[Y[0]], sensor_node[Y[1]]))}


@dataclass(frozen=True, eq=False)
class IOPPathways:
    """`allowed` (the designed maps' nonzero entries) and `realized` (the graph's kept gains) pathway counts."""

    allowed: dict
    realized: dict


def _entries(mats, k0):
    rows, cols = [], []
    for x in mats[k0:]:
        r, c = np.nonzero(x.toarray())
        rows.append(r)
        cols.append(c)
    return (np.concatenate(rows) if rows else np.zeros(0, np.int64),
            np.concatenate(cols) if cols else np.zeros(0, np.int64))


def iop_pathways(graph: SignalGraph, maps) -> IOPPathways:
    nodes = (maps.plant.actuator_node, maps.measurement.sensor_node)
    allowed = iop_counts(_entries(maps.Y, 0), _entries(maps.Z, 1), *nodes)
    g = REALIZATION.read_gains(graph)
    realized = iop_counts(*((g.row[g.matrix == w], g.col[g.matrix == w]) for w in (Y_, Z_)), *nodes)
    return IOPPathways(allowed, realized)


@dataclass(frozen=True, eq=False)
class IOPMemory:
    """Delay cells per node (y lines and u lines), link delay elements and links (y, u)."""

    cells_y: np.ndarray
    cells_u: np.ndarray
    link_elements: int
    links_y: int
    links_u: int

    @property
    def total_cells(self) -> int:
        return int(self.cells_y.sum() + self.cells_u.sum())


def iop_memory(graph: SignalGraph) -> IOPMemory:
    kind, role, node = graph.kind, graph.role, graph.node
    is_cell = kind_is(kind, "storage", Storage.CELL)
    per = [np.bincount(node[is_cell & (role == r)], minlength=graph.n_nodes) for r in (Role.Y_LINE, Role.LINE)]
    links = kind_is(kind, "storage", Storage.LINK)
    return IOPMemory(per[0], per[1], int(graph.latency()[links].sum()),
                     int(np.count_nonzero(links & (role == Role.Y_LINK))),
                     int(np.count_nonzero(links & (role == Role.LINK))))


@dataclass(frozen=True, eq=False)
class IOPAnalysis:
    """Every pass on one compiled IOP controller, run once (the text and JSON reports read it)."""

    realization: OutfbRealizationReport
    classes: IOPClasses
    pathways: IOPPathways
    memory: IOPMemory
    causality: object
    health: object

    @property
    def classification(self) -> IOPClasses:
        return self.classes


def analyze_iop(compiled) -> IOPAnalysis:
    graph, maps = compiled.graph, compiled.maps
    return IOPAnalysis(check_outfb_realization(graph, maps, grouping="none"), classify_iop(graph),
                       iop_pathways(graph, maps), iop_memory(graph), check_causality(graph), iop_health(graph))


def iop_row_counts(graph: SignalGraph, maps) -> dict:
    """The circuit columns of a compare row (experiments/compare.ROW_KEYS) of a compiled IOP graph."""
    realized = iop_pathways(graph, maps).realized
    mem = iop_memory(graph)
    links = np.flatnonzero(kind_is(graph.kind, "joins_nodes", True))
    src = graph.source[links].astype(np.int64)
    # a u link records no source (-1): its action is the one the Z gains reading it name; a y link its sensor
    feeder = np.full(graph.n_blocks, -1, dtype=np.int64)
    feeder[graph.dst.astype(np.int64)] = graph.src
    origin = feeder[links]
    is_y = graph.role[links] == Role.Y_LINK
    from_node = np.where(is_y, maps.measurement.sensor_node[np.clip(src, 0, None)],
                         graph.node[np.clip(origin, 0, None)])
    reader = graph.node[links].astype(np.int64)
    pairs = from_node * graph.n_nodes + reader
    gains = kind_is(graph.kind, "value", ValueKind.GAIN) & np.isin(graph.role, (Role.L_GAIN, Role.Z_GAIN))
    return {"forward": int(realized["forward"]), "predictive_ifp": int(realized["predictive"]),
            "communicative_ifp": int(realized["communicative"]), "sensor_sharing_links": int(realized["sensor_sharing"]),
            "memory_cells": mem.total_cells, "link_elements": int(mem.link_elements),
            "signals_per_step": int(links.size),
            "max_signals_per_link": int(np.unique(pairs, return_counts=True)[1].max()) if pairs.size else 0,
            "multiply_adds": int(np.count_nonzero(gains))}
