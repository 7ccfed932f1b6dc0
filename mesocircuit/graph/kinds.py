"""The block kinds of the IR and one declaration per kind (`BlockSpec`): its inputs, what it does
each step (its evaluation, feedthrough and latency), what its `value` holds, its part in the loop
(controller, sensor, actuator, plant), where its latency counts as memory (cells at the node, or
elements in a link), its role in the structural trace, its block name and its symbol in equations.
Every field is typed (enums, booleans); how a kind is drawn lives in the DOT exporter. The sensing
delay is a kind of its own (SENSE), not a link with a role: passes tell it from a link by its fields
(`part` SENSOR, `joins_nodes` False), never by its name.

Validation (graph/validate.py), scheduling and both executors (graph/execute.py), the structural
trace (analysis/structure.py), memory, classification, edits, equations and the exporters read this
table and nothing else about a kind, so registering a kind (`register_kind`) is enough for them to
handle it. In the spirit of nengo's operators, each declaration says what a block does to its
signals per step:

  evaluation "scale"  sets    out(t) = c * in(t - L)   (c = coefficient(value); L = latency(value);
                              L = 0 is direct feedthrough, L >= 1 updates L memory cells)
  evaluation "sum"    sets    out(t) = sum_e sign_e * in_e(t)   (one input port per edge)
  evaluation "plant"  updates x(t+1) = A x(t) + B u(t) + w(t); outputs x(t), w(t) (stored state)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, IntEnum
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from mesocircuit.core.errors import GraphError

__all__ = ["BlockKind", "Role", "EdgeClass", "GAIN_LETTER", "BlockSpec", "BLOCK_SPECS", "spec_of",
           "register_kind", "unregister_kind", "kind_names", "listed_kind_names", "kind_is", "check_codes", "per_kind",
           "Inputs", "Evaluation", "ValueKind", "Part", "Storage", "LEGACY_KINDS"]


class BlockKind(IntEnum):
    SENSOR = 0
    DIST_SENSOR = 1
    ACTUATOR = 2
    SUMMER = 3
    GAIN = 4
    DELAY = 5
    LINK = 6
    PLANT = 7
    SENSE = 8       # a state's sensor reaching its own node's controller s steps late (conventions section 3)


# the kinds every file and report has always listed; a later kind is listed only where a graph holds one
LEGACY_KINDS = 8


class Role(IntEnum):
    """What the compiler meant a block to be (the analysis checks structure against it)."""

    NONE = 0
    DELTA = 1       # delta-hat summer: x_i (+), x-hat_i (-)
    XHAT = 2        # x-hat summer (sum of R gains)
    U = 3           # actuator summer (sum of M or K gains)
    R_GAIN = 4
    M_GAIN = 5
    K_GAIN = 6
    LINE = 7        # unit delay in a delay line
    LINK = 8
    SENSE = 9       # the compiler's mark on a SENSE block (kept so files and role columns read as before)
    A_GAIN = 10     # plant-model realization: A[i, j] on x_j(t-1), into the prediction of x_i(t)
    B_GAIN = 11     # plant-model realization: B[i, p] on u_p(t-1) (an efference copy), likewise
    # output feedback (conventions section 9; realizations/output_feedback.py). Blocks carrying a measurement
    # record the sensor q (not a state) in `source`, and the y summer and C gains record q in `index`.
    BETA = 12       # beta summer of state i: -R(k) on beta, -N(k) on y (the controller's internal state)
    Y = 13          # measurement y_q = C[q, :] x + v_q (a plant-side summer; v_q is injected at its output)
    C_GAIN = 14     # C[q, j] on x_j into y_q (physical: part of the measurement)
    N_GAIN = 15     # N(k)[i, q] on y_q(t-k), into beta_i (edge sign -1)
    L_GAIN = 16     # L(k)[p, q] on y_q(t-k), into u_p
    Y_LINE = 17     # unit delay in a delay line of y_q
    Y_LINK = 18     # link carrying y_q between nodes (sensor sharing)
    Z_GAIN = 19     # IOP (realizations/iop.py): Z(k)[p, p'] on u_p'(t-k) (`source` p'), into u_p (edge sign -1)


class EdgeClass(IntEnum):
    FORWARD = 0
    PREDICTIVE_IFP = 1
    COMMUNICATIVE_IFP = 2
    PLANT = 3


# the matrix a gain block's value comes from, by its role
GAIN_LETTER = {Role.R_GAIN: "R", Role.M_GAIN: "M", Role.K_GAIN: "K", Role.A_GAIN: "A", Role.B_GAIN: "B",
               Role.N_GAIN: "N", Role.L_GAIN: "L", Role.C_GAIN: "C", Role.Z_GAIN: "Z"}
# the roles of the state-feedback graphs (JSON files list only these unless a graph uses more)
LEGACY_ROLES = 12

class _Word(str, Enum):
    """A str-valued field: equal to its string (Inputs.ONE == "one"), so declarations may use either."""

    def __str__(self) -> str:
        return str(self.value)

    __hash__ = str.__hash__


class Inputs(_Word):
    ONE = "one"          # exactly one edge, on port 0
    SUMMED = "summed"    # one port per edge, numbered at build time; signs are used
    PLANT = "plant"      # ports named u_p


class Evaluation(_Word):
    SCALE = "scale"      # out(t) = c * in(t - L)
    SUM = "sum"          # out(t) = sum_e sign_e * in_e(t)
    PLANT = "plant"      # x(t+1) = A x(t) + B u(t) + w(t)


class ValueKind(_Word):
    NONE = "none"        # the value column is unused
    GAIN = "gain"        # a finite gain (the block multiplies by it)
    LATENCY = "latency"  # whole steps >= 0


class Part(_Word):
    """What a block is in the loop: the physical loop (sensors, actuators, the plant) or the controller."""

    CONTROLLER = "controller"
    SENSOR = "sensor"
    ACTUATOR = "actuator"
    PLANT = "plant"


class Storage(_Word):
    """Where a block's latency counts as memory (conventions section 5): cells at its node, delay
    elements in a link between nodes, or nowhere (no latency, or the plant's own state)."""

    NONE = "none"
    CELL = "cell"
    LINK = "link"


INPUTS = tuple(Inputs)
EVALUATIONS = tuple(Evaluation)
VALUES = tuple(ValueKind)


def _ones(value: np.ndarray) -> np.ndarray:
    return np.ones(value.shape)


def _zeros(value: np.ndarray) -> np.ndarray:
    return np.zeros(value.shape, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class BlockSpec:
    """One block kind. `inputs` (Inputs): ONE (exactly one edge, on port 0), SUMMED (one port per
    edge, numbered at build time; signs are used) or PLANT (ports named u_p). `evaluation`
    (Evaluation): SCALE, SUM or PLANT (module docstring). `coefficient(value)` / `latency(value)`:
    vectorized over the blocks of the kind (defaults 1 and 0). `value` (ValueKind): what the value
    column holds, checked at build time (GAIN: finite, LATENCY: whole steps >= 0, NONE: unused).
    `carrier`: the block passes its input's signal along a chain (the structural trace follows it; an
    edit prunes it when nothing reads it). `part` (Part): controller, or the physical loop's sensor,
    actuator or plant. `storage` (Storage): where its latency counts as memory. `joins_nodes`: its
    signal may travel from one network node to another (a link: drawn as an edge between nodes, bundled
    by source node); a block that stays inside its node (a sensing delay) says False. `plant_port`: the
    plant output ("x" or "w") its single input must come from, if any. `name_of(graph, b)`: the
    readable block name; `symbol`: the name of its signal in equations when it starts a chain ("x"
    for x_i(t), with i = index). The strings of the enums are accepted too. `dot_label(graph, b,
    feeder)` and `dot_shape`: a registered kind's drawing (the exporter draws the built-in kinds
    itself; None: a plain box with the block's name)."""

    name: str
    inputs: Inputs
    evaluation: Evaluation
    name_of: Callable
    coefficient: Callable[[np.ndarray], np.ndarray] = _ones
    latency: Callable[[np.ndarray], np.ndarray] = _zeros
    value: ValueKind = ValueKind.NONE
    carrier: bool = False
    plant_port: str | None = None
    dot_label: Callable | None = None
    dot_shape: Mapping[str, str] = field(default_factory=dict)
    symbol: str | None = None
    part: Part = Part.CONTROLLER
    storage: Storage = Storage.NONE
    joins_nodes: bool = False
    code: int = -1

    def __post_init__(self):
        put = object.__setattr__
        for what, val, enum in (("inputs", self.inputs, Inputs), ("evaluation", self.evaluation, Evaluation),
                                ("value", ValueKind.NONE if self.value is None else self.value, ValueKind),
                                ("part", self.part, Part), ("storage", self.storage, Storage)):
            try:
                put(self, what, enum(val))
            except ValueError:
                raise GraphError(f"block kind {self.name}: {what} {val!r} is not one of "
                                 f"{tuple(e.value for e in enum)}") from None
        for flag in ("carrier", "joins_nodes"):
            if not isinstance(getattr(self, flag), (bool, np.bool_)):
                raise GraphError(f"block kind {self.name}: {flag} must be true or false, got {getattr(self, flag)!r}")
        if (self.evaluation == Evaluation.SUM) != (self.inputs == Inputs.SUMMED):
            raise GraphError(f"block kind {self.name}: a summed kind has evaluation 'sum', and only it")
        put(self, "dot_shape", MappingProxyType(dict(self.dot_shape)))


# ------------------------------------------------------------------ names of the built-in kinds

def _at(graph, b: int) -> str:
    return f"n{int(graph.node[b])}."


def _summer_name(graph, b):
    role = Role(int(graph.role[b]))
    label = {Role.DELTA: "dhat", Role.XHAT: "xhat", Role.U: f"u{graph.index[b]} sum", Role.BETA: "beta",
             Role.Y: f"sensor y{graph.index[b]}"}.get(role, f"sum{b}")
    state_node = graph.plant.state_node
    if role in (Role.DELTA, Role.XHAT, Role.BETA) and state_node is not None and \
            np.count_nonzero(state_node == graph.node[b]) > 1:
        label += str(int(graph.index[b]))  # a node with several states has one per state: n2.dhat4, n2.dhat5
    return _at(graph, b) + label


def _gain_name(graph, b):
    role = Role(int(graph.role[b]))
    if role == Role.A_GAIN:
        return f"{_at(graph, b)}A[{graph.index[b]},{graph.source[b]}] on x{graph.source[b]}(t-1)"
    if role == Role.B_GAIN:   # a B gain reads an action: its k field holds the actuator p
        return f"{_at(graph, b)}B[{graph.index[b]},{graph.k[b]}] on u{graph.k[b]}(t-1)"
    mat = GAIN_LETTER.get(role, "G")
    if role == Role.C_GAIN:
        return f"{_at(graph, b)}C[{graph.index[b]},{graph.source[b]}] on x{graph.source[b]}"
    if role == Role.Z_GAIN:   # an IOP Z gain reads an action u_p'
        return f"{_at(graph, b)}Z({graph.k[b]})[{graph.index[b]},{graph.source[b]}] on u{graph.source[b]}"
    if role in (Role.N_GAIN, Role.L_GAIN):   # their source is a sensor q
        return f"{_at(graph, b)}{mat}({graph.k[b]})[{graph.index[b]},{graph.source[b]}] on y{graph.source[b]}"
    return f"{_at(graph, b)}{mat}({graph.k[b]})[{graph.index[b]},{graph.source[b]}]"


def _sense_name(graph, b):
    return f"{_at(graph, b)}sensing delay x{int(graph.source[b])} (latency {int(graph.value[b])})"


def _link_name(graph, b):
    if int(graph.role[b]) == Role.Y_LINK:
        return f"{_at(graph, b)}link y{int(graph.source[b])} (latency {int(graph.value[b])})"
    if int(graph.source[b]) < 0:   # it carries no state's signal: an action u_p (plant-model realization)
        return f"{_at(graph, b)}action link {int(b)} (latency {int(graph.value[b])})"
    return f"link {graph.source_node_of(b)}->{int(graph.node[b])} (latency {int(graph.value[b])})"


def _link_latency(value: np.ndarray) -> np.ndarray:
    return value.astype(np.int64)


def _gain_coefficient(value: np.ndarray) -> np.ndarray:
    return value.astype(np.float64)


_BUILTIN = {
    BlockKind.SENSOR: BlockSpec(
        "SENSOR", Inputs.ONE, Evaluation.SCALE, lambda g, b: f"{_at(g, b)}sensor x{g.index[b]}", plant_port="x",
        symbol="x", part=Part.SENSOR),
    BlockKind.DIST_SENSOR: BlockSpec(
        "DIST_SENSOR", Inputs.ONE, Evaluation.SCALE, lambda g, b: f"{_at(g, b)}sensor w{g.index[b]}", plant_port="w",
        symbol="w", part=Part.SENSOR),
    BlockKind.ACTUATOR: BlockSpec(
        "ACTUATOR", Inputs.ONE, Evaluation.SCALE, lambda g, b: f"{_at(g, b)}actuator u{g.index[b]}",
        part=Part.ACTUATOR),
    BlockKind.SUMMER: BlockSpec("SUMMER", Inputs.SUMMED, Evaluation.SUM, _summer_name),
    BlockKind.GAIN: BlockSpec(
        "GAIN", Inputs.ONE, Evaluation.SCALE, _gain_name, coefficient=_gain_coefficient, value=ValueKind.GAIN,
        carrier=True),
    BlockKind.DELAY: BlockSpec(
        "DELAY", Inputs.ONE, Evaluation.SCALE, lambda g, b: f"{_at(g, b)}z^-1 line {'y' if g.role[b] == Role.Y_LINE else ''}"
                                                       f"{g.source[b]} lag {g.lag[b]}",
        latency=lambda value: np.ones(value.shape, dtype=np.int64), carrier=True, storage=Storage.CELL),
    BlockKind.LINK: BlockSpec(
        "LINK", Inputs.ONE, Evaluation.SCALE, _link_name, latency=_link_latency, value=ValueKind.LATENCY,
        carrier=True, storage=Storage.LINK, joins_nodes=True),
    # the plant's output is stored state (x(t), w(t)): a latency of one step from its input u
    BlockKind.PLANT: BlockSpec(
        "PLANT", Inputs.PLANT, Evaluation.PLANT, lambda g, b: "plant",
        latency=lambda value: np.ones(value.shape, dtype=np.int64), part=Part.PLANT),
    # the sensing delay s: out(t) = x_i(t - s) at x_i's own node. It is part of sensing (the state arrives s
    # steps late; an ablation cannot remove it), its s steps are delay elements of the wire from the sensor
    # to the controller (memory counts them with the link elements, never as a link between nodes), and
    # classification follows the sensed signal through it (analysis/classify.py)
    BlockKind.SENSE: BlockSpec(
        "SENSE", Inputs.ONE, Evaluation.SCALE, _sense_name, latency=_link_latency, value=ValueKind.LATENCY,
        carrier=True, storage=Storage.LINK, part=Part.SENSOR),
}
for _code, _spec in _BUILTIN.items():
    object.__setattr__(_spec, "code", int(_code))

# code -> BlockSpec; codes are consecutive, so the JSON enum of kind names stays a plain list
_TABLE: dict[int, BlockSpec] = dict(sorted((int(c), s) for c, s in _BUILTIN.items()))
BLOCK_SPECS = MappingProxyType(_TABLE)


def spec_of(code) -> BlockSpec:
    """The declaration of the kind with this code (GraphError for an unregistered code)."""
    try:
        return _TABLE[int(code)]
    except KeyError:
        raise GraphError(f"block kind {int(code)} is not registered (known: {', '.join(kind_names())})") from None


def check_codes(kind: np.ndarray) -> None:
    """GraphError naming the first block whose kind code is not registered (codes are 0..len - 1)."""
    if kind.size and (int(kind.min()) < 0 or int(kind.max()) >= len(_TABLE)):
        bad = (kind < 0) | (kind >= len(_TABLE))
        b = int(np.flatnonzero(bad)[0])
        raise GraphError(f"block {b}: block kind {int(kind[b])} is not registered (known: {', '.join(kind_names())})")


def kind_names() -> list[str]:
    """Kind names in code order (code c is named kind_names()[c])."""
    return [s.name for s in _TABLE.values()]


def listed_kind_names(kind: np.ndarray) -> list[str]:
    """The kind names a file or report about a graph with these kind codes lists, in code order: the
    LEGACY_KINDS always, a later one (SENSE, a registered kind) only up to the highest code the graph
    uses, so a graph without such blocks is written as it always was."""
    names = kind_names()
    return names[:max(LEGACY_KINDS, int(np.max(kind, initial=-1)) + 1)]


def register_kind(spec: BlockSpec) -> int:
    """Add a block kind to the table and return its code (the next free one). Validation, the
    schedule, both executors, the structural trace and the exporters handle it from then on."""
    if not isinstance(spec, BlockSpec):
        raise GraphError(f"register_kind needs a BlockSpec, got {type(spec).__name__}")
    if spec.name in kind_names():
        raise GraphError(f"a block kind named {spec.name} is already registered")
    code = max(_TABLE) + 1
    if code > np.iinfo(np.int8).max:
        raise GraphError("no free block-kind code left (kinds are stored as int8)")
    object.__setattr__(spec, "code", code)
    _TABLE[code] = spec
    return code


def unregister_kind(code: int) -> None:
    """Remove a kind added by register_kind (the built-in kinds stay)."""
    code = int(code)
    if code in {int(c) for c in BlockKind}:
        raise GraphError(f"the built-in kind {BlockKind(code).name} cannot be unregistered")
    if code != max(_TABLE):
        raise GraphError("unregister kinds in the reverse order of registration (codes stay consecutive)")
    del _TABLE[code]


def kind_is(kind: np.ndarray, attribute: str, value) -> np.ndarray:
    """Per block (or per entry of any array of kind codes): does its kind declare `attribute` ==
    `value`? (e.g. kind_is(graph.kind, "evaluation", "sum") marks the summers)"""
    lookup = np.array([getattr(s, attribute) == value for s in _TABLE.values()], dtype=bool)
    return lookup[kind]


def per_kind(kind: np.ndarray, value: np.ndarray, attribute: str, dtype) -> np.ndarray:
    """Per block, a declared function of its kind applied to its value (coefficient or latency)."""
    out = np.zeros(kind.size, dtype=dtype)
    for code, spec in _TABLE.items():
        sel = kind == code
        if np.any(sel):
            out[sel] = getattr(spec, attribute)(value[sel])
    return out
