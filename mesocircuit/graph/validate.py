"""The one place where a graph is checked: GraphBuilder.build() calls check_graph once, so every
SignalGraph (compiled, hand-built or read from JSON) is well wired and consistent with its PlantInfo;
passes and executors rely on it and do not check again."""

from __future__ import annotations

import numpy as np

from mesocircuit.core.errors import GraphError
from mesocircuit.graph.kinds import BlockKind, Part, Role, check_codes, kind_is, spec_of
from mesocircuit.graph.meta import MAX_STEPS, PlantInfo, Provenance

__all__ = ["check_graph"]

_REEXPORT = "re-export the graph with 'mesocircuit compile ... --graph-json FILE'"


def check_graph(blocks: dict, edges: dict, plant: PlantInfo, provenance: Provenance | None = None) -> None:
    """Raise GraphError on the first inconsistency; `blocks` / `edges` are the builder's columns, and
    `provenance` (when given) the graph's, against which the sensing-delay blocks are checked."""
    kind = blocks["kind"]
    nb = kind.size
    check_codes(kind)
    is_plant, summed = kind_is(kind, "inputs", "plant"), kind_is(kind, "inputs", "summed")
    src = edges["src"].astype(np.int64)
    dst = edges["dst"].astype(np.int64)
    for field, ends in (("src", src), ("dst", dst)):
        outside = (ends < 0) | (ends >= nb)
        if np.any(outside):
            e = int(np.flatnonzero(outside)[0])
            raise GraphError(f"edge {e}, field '{field}': block {int(ends[e])} does not exist (blocks are "
                             f"0..{nb - 1})")
    _check_values(kind, blocks["value"])
    n_plants = int(np.count_nonzero(is_plant))
    if n_plants > 1:
        raise GraphError(f"the graph has {n_plants} plant blocks; at most one is allowed")
    bad_sign = ~np.isin(edges["sign"], (-1, 1))
    if np.any(bad_sign):
        e = int(np.flatnonzero(bad_sign)[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'sign': {int(edges['sign'][e])}; edge signs must be +1 "
                         f"or -1")
    negated = (edges["sign"] == -1) & ~summed[dst]
    if np.any(negated):
        e = int(np.flatnonzero(negated)[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'sign': -1, but only summer inputs carry a sign; "
                         f"put a gain of -1 or a summer in between")
    # every input port of a non-plant block receives exactly one edge
    non_plant = ~is_plant[dst]
    key = dst[non_plant] * (2**31) + edges["dst_port"][non_plant].astype(np.int64)
    uniq, counts = np.unique(key, return_counts=True)
    if np.any(counts > 1):
        b = int(uniq[counts > 1][0] // 2**31)
        port = int(uniq[counts > 1][0] % 2**31)
        dup = np.flatnonzero((dst == b) & (edges["dst_port"] == port))
        raise GraphError(f"edges {', '.join(str(int(e)) for e in dup[:4])}, fields 'dst'/'dst_port': input port "
                         f"{port} of block {b} receives {int(counts[counts > 1][0])} edges; give each input its own "
                         f"port or a summer")
    fed = np.bincount(dst, minlength=nb)
    starving = kind_is(kind, "inputs", "one") & (fed != 1)
    if np.any(starving):
        b = int(np.flatnonzero(starving)[0])
        raise GraphError(f"block {b} ({spec_of(kind[b]).name.lower()} at node {blocks['node'][b]}) has "
                         f"{fed[b]} inputs; it needs exactly one")
    extra_port = non_plant & (edges["dst_port"] != 0) & ~summed[dst]
    if np.any(extra_port):
        e = int(np.flatnonzero(extra_port)[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'dst_port': {int(edges['dst_port'][e])}, but block "
                         f"{int(dst[e])} ({spec_of(kind[dst[e]]).name.lower()}) has only input port 0 (only "
                         f"summers have more)")
    # outputs: non-plant blocks have port 0 only
    plant_src = is_plant[src]
    bad_src = ~plant_src & (edges["src_port"] != 0)
    if np.any(bad_src):
        e = int(np.flatnonzero(bad_src)[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'src_port': {int(edges['src_port'][e])}, but block "
                         f"{int(src[e])} has a single output port 0")
    n_states, n_inputs = plant.n_states, plant.n_inputs
    if np.any(plant_src & (edges["src_port"] < 0)):
        e = int(np.flatnonzero(plant_src & (edges["src_port"] < 0))[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'src_port': a plant output port is negative; ports are "
                         f"x_i = i and w_i = n_states + i")
    dst_kind = kind[dst]
    wrong = plant_src & ((kind_is(dst_kind, "plant_port", "x") & (edges["src_port"] >= n_states)) |
                         (kind_is(dst_kind, "plant_port", "w") & (edges["src_port"] < n_states)))
    if np.any(wrong):
        e = int(np.flatnonzero(wrong)[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'src_port': a state sensor must read a plant x port "
                         f"(0..{n_states - 1}) and a disturbance sensor a w port ({n_states}..{2 * n_states - 1})")
    if np.any(plant_src & (edges["src_port"] >= 2 * n_states)):
        e = int(np.flatnonzero(plant_src & (edges["src_port"] >= 2 * n_states))[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'src_port': plant output {int(edges['src_port'][e])} is "
                         f"out of range (the plant has {2 * n_states} outputs)")
    plant_dst = ~non_plant
    if np.any(plant_dst & (edges["dst_port"] >= n_inputs)):
        e = int(np.flatnonzero(plant_dst & (edges["dst_port"] >= n_inputs))[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'dst_port': plant input {int(edges['dst_port'][e])} is "
                         f"out of range (the plant has {n_inputs} inputs)")
    if np.any(plant_dst & (edges["dst_port"] < 0)):
        e = int(np.flatnonzero(plant_dst & (edges["dst_port"] < 0))[0])
        raise GraphError(f"{_edge(e, src, dst)}, field 'dst_port': an edge into the plant names no input port; "
                         f"pass dst_port=p for actuator p")
    ports, counts = np.unique(edges["dst_port"][plant_dst], return_counts=True)
    if np.any(counts > 1):
        raise GraphError(f"plant input u{int(ports[counts > 1][0])} is driven by {int(counts[counts > 1][0])} "
                         f"edges; drive each actuator from one block (sum in a summer first)")
    _check_against_plant(blocks, plant)
    _check_sensing(blocks, src, dst, provenance)


def _check_sensing(blocks: dict, src: np.ndarray, dst: np.ndarray, provenance: Provenance | None) -> None:
    """Every sensing-delay block (kind SENSE) as the compiler makes it (realizations/_build.sensed): role
    SENSE (and no other kind with that role), no index, k or lag, fed by one sensor (a state's sensor, or an
    output-feedback measurement y) at its own node whose signal it names in `source`, and a latency
    equal to the sensing delay s the metadata records (none at all when s = 0)."""
    kind, role, node = blocks["kind"], blocks["role"], blocks["node"]
    is_sense = kind == BlockKind.SENSE
    marked = role == Role.SENSE
    bad = is_sense != marked
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        field = "role" if is_sense[b] else "kind"
        raise GraphError(f"block {b} ({spec_of(kind[b]).name.lower()} at node {node[b]}), field '{field}': a "
                         f"sensing-delay block has kind SENSE and role SENSE, this one has kind "
                         f"{spec_of(kind[b]).name} and role {_role_name(role[b])}; {_REEXPORT}", key=field)
    ids = np.flatnonzero(is_sense)
    s = None if provenance is None else provenance.sense_delay
    if ids.size == 0:
        return
    for field in ("index", "k", "lag"):
        wrong = ids[blocks[field][ids] != -1]
        if wrong.size:
            b = int(wrong[0])
            raise GraphError(f"block {b} (sense at node {node[b]}), field '{field}': {int(blocks[field][b])}, but a "
                             f"sensing-delay block has none (-1); {_REEXPORT}", key=field)
    if s is not None:
        wrong = ids[blocks["value"][ids] != s]
        if wrong.size:
            b = int(wrong[0])
            said = f"s = {s}" if s else "s = 0, which has no sensing-delay blocks"
            raise GraphError(f"block {b} (sense at node {node[b]}), field 'value': latency {blocks['value'][b]:g}, but "
                             f"meta.sense_delay says {said}; make them agree or {_REEXPORT}", key="value")
    feeder = np.full(kind.size, -1, dtype=np.int64)
    into = is_sense[dst]
    feeder[dst[into]] = src[into]   # exactly one input each (checked above)
    f = feeder[ids]
    sensor = kind_is(kind[f], "part", Part.SENSOR) & ~is_sense[f] | (role[f] == Role.Y)
    checks = ((~sensor, "a sensing-delay block is fed by a sensor (or an output-feedback measurement y), not by "
                        "block {f} ({what})"),
              (node[f] != node[ids], "it sits at node {n}, but its sensor (block {f}) at node {fn}; the sensing "
                                     "delay is inside the sensor's own node"),
              (blocks["source"][ids] != blocks["index"][f], "it names signal {src} in field 'source', but its "
                                                           "sensor (block {f}) reads {fi}"))
    for (wrong, text), field in zip(checks, ("src", "node", "source")):
        if np.any(wrong):
            i = int(np.flatnonzero(wrong)[0])
            b, fb = int(ids[i]), int(f[i])
            detail = text.format(f=fb, what=spec_of(kind[fb]).name.lower(), n=node[b], fn=node[fb],
                                 src=blocks["source"][b], fi=blocks["index"][fb])
            where = f"the edge into block {b} (sense at node {node[b]})" if field == "src" else \
                f"block {b} (sense at node {node[b]}), field '{field}'"
            raise GraphError(f"{where}: {detail}; {_REEXPORT}", key=None if field == "src" else field)


def _role_name(code) -> str:
    try:
        return Role(int(code)).name
    except ValueError:
        return str(int(code))


def _edge(e: int, src: np.ndarray, dst: np.ndarray) -> str:
    return f"edge {e} (block {int(src[e])} -> block {int(dst[e])})"


def _role_mask(role: np.ndarray, roles) -> np.ndarray:
    by_role = np.zeros(max(int(r) for r in Role) + 1, dtype=bool)
    by_role[list(roles)] = True
    return by_role[np.clip(role, 0, by_role.size - 1)]


def _check_against_plant(blocks: dict, plant: PlantInfo) -> None:
    """Every block's node, source and index inside the plant's sizes, so that no pass later indexes
    outside the plant (a hand-edited file can break this; the IR cannot see it on its own)."""
    kind, node, role = blocks["kind"], blocks["node"], blocks["role"]
    nodes, n, m = plant.n_nodes, plant.n_states, plant.n_inputs
    is_plant = kind_is(kind, "inputs", "plant")
    bad = np.where(is_plant, node != -1, (node < 0) | (node >= nodes))
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        raise GraphError(f"block {b} sits at node {node[b]}, outside 0..{nodes - 1} (the plant has {nodes} "
                         f"nodes; the plant block sits at node -1)", key="node")
    source, index = blocks["source"], blocks["index"]
    # output feedback (realizations/output_feedback.py): the y summers number the sensors q = 0..p-1 (p may
    # exceed the states: redundant sensors); N, L gains, y lines, y links and the sensing elements read a sensor
    on_sensor = _role_mask(role, (Role.N_GAIN, Role.L_GAIN, Role.Y_LINE, Role.Y_LINK))
    y_summer = role == Role.Y
    p = int(index[y_summer].max(initial=-1)) + 1
    if p:
        on_sensor |= kind == BlockKind.SENSE
    src_limit = np.where(on_sensor, p, np.where(role == Role.Z_GAIN, m, n))   # an IOP Z gain reads an action
    bad = (source < -1) | (source >= src_limit)
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        what, size = ("sensor", f"{p} sensors (y summers)") if on_sensor[b] else ("state", f"{n} states")
        raise GraphError(f"block {b} has source {what} {source[b]}, outside -1..{src_limit[b] - 1} (the graph has "
                         f"{size})", key="source")
    for field, what in (("k", "spectral index k"), ("lag", "lag")):
        col = blocks[field]
        if col.size and col.min() < -1:
            b = int(np.flatnonzero(col < -1)[0])
            raise GraphError(f"block {b} ({spec_of(kind[b]).name.lower()} at node {node[b]}), field '{field}': "
                             f"{what} {int(col[b])}; it is a step count >= 0, or -1 where the block has none",
                             key=field)
    # actuators, their summers and M / K gains index an actuator; y summers and C gains a sensor; everything
    # else a state
    on_inputs = kind_is(kind, "part", Part.ACTUATOR) | _role_mask(role, (Role.U, Role.M_GAIN, Role.K_GAIN,
                                                                         Role.L_GAIN, Role.Z_GAIN))
    by_sensor = _role_mask(role, (Role.Y, Role.C_GAIN)) & ~on_inputs
    limit = np.where(on_inputs, m, np.where(by_sensor & (p > 0), p, n))
    limit = np.where(y_summer, np.iinfo(np.int32).max, limit)
    bad = (index < -1) | (index >= limit)
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        what = "actuator" if on_inputs[b] else "sensor" if by_sensor[b] else "state"
        raise GraphError(f"block {b} has {what} index {index[b]}, outside -1..{limit[b] - 1}", key="index")
    # a plant model's B gain (realizations/plant_model.py) reads an action: its actuator sits in `k`
    b_gain = role == Role.B_GAIN
    bad = b_gain & ((blocks["k"] < 0) | (blocks["k"] >= m))
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        raise GraphError(f"block {b} (a plant-model B gain) names actuator {int(blocks['k'][b])} in field 'k', "
                         f"outside 0..{m - 1} (the plant has {m} actuators)", key="k")


def _check_values(kind: np.ndarray, value: np.ndarray) -> None:
    """What each kind declares its `value` to hold: a finite gain, or a latency in whole steps >= 0."""
    gains = kind_is(kind, "value", "gain")
    bad = gains & ~np.isfinite(value)
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        raise GraphError(f"{spec_of(kind[b]).name.lower()} block {b}, field 'value': non-finite value {value[b]}; "
                         f"the maps it came from contain NaN or inf")
    lat = kind_is(kind, "value", "latency")
    with np.errstate(invalid="ignore"):
        bad = lat & (~np.isfinite(value) | (value < 0) | (value != np.round(value)) | (value > MAX_STEPS))
    if np.any(bad):
        b = int(np.flatnonzero(bad)[0])
        raise GraphError(f"{spec_of(kind[b]).name.lower()} block {b}, field 'value': latency {value[b]:g}; latencies "
                         f"are whole steps in 0..{MAX_STEPS}; fix it or {_REEXPORT}", key="value")
