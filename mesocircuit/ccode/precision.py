"""The range of the controller's number type: with --float32 every coefficient the C code holds must be
a normal float. Magnitudes below the smallest normal float (1.18e-38; a C compiler truncates the
smallest of them to zero and -Werror refuses the build, the rest become subnormals that keep a few
digits and are slow on many FPUs) are written as 0 and counted in the resource report; a magnitude
above the largest float (3.40e38) is refused, naming the gain."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mesocircuit.ccode.program import NONE, NodePrograms, Terms
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, Role, ValueKind, kind_is

__all__ = ["FLOAT32_TINY", "FLOAT32_MAX", "Flushed", "fit_float32"]

FLOAT32_TINY = float(np.finfo(np.float32).tiny)   # smallest normal float
FLOAT32_MAX = float(np.finfo(np.float32).max)

# gains named as an entry of their map (the kind table's letters): X(k)[row, column] for the spectral
# elements, K[row, column] for LQR's static gain; any other coefficient is a product of gains
_SPECTRAL = (Role.R_GAIN, Role.M_GAIN, Role.N_GAIN, Role.L_GAIN)
_LETTER = {int(r): GAIN_LETTER[r] for r in (*_SPECTRAL, Role.K_GAIN)}


@dataclass(frozen=True)
class Flushed:
    """Coefficients written as 0 because |c| < FLOAT32_TINY: how many, the largest |c| among them,
    and the nodes that hold them (sorted)."""

    count: int
    largest: float
    nodes: tuple

    def to_dict(self) -> dict:
        return {"count": self.count, "largest_magnitude": self.largest, "below": FLOAT32_TINY,
                "nodes": list(self.nodes)}


def _owners(prog: NodePrograms) -> dict[str, np.ndarray]:
    """The node of every entry of each term list."""
    N = prog.n_nodes
    nodes = np.arange(N)
    sum_node = np.repeat(nodes, np.diff(prog.sum_off))
    return {"act": np.repeat(nodes, np.diff(prog.u_off)), "write": np.repeat(nodes, np.diff(prog.line_off)),
            "terms": np.repeat(sum_node, np.diff(prog.term_off)), "out": np.repeat(nodes, np.diff(prog.out_off))}


def _name_gain(graph: SignalGraph, node: int, magnitude: float) -> str:
    """The IR gain behind a too-large coefficient at `node` (the largest there), in the paper's terms."""
    gains = np.flatnonzero(kind_is(graph.kind, "value", ValueKind.GAIN) & (graph.node == node))
    if gains.size == 0:
        return f"a coefficient of {magnitude:.3g} at node {node}"
    b = int(gains[np.argmax(np.abs(graph.value[gains]))])
    letter = _LETTER.get(int(graph.role[b]))
    if letter is None or abs(float(graph.value[b])) <= FLOAT32_MAX:
        return f"a coefficient of {magnitude:.3g} at node {node} (a product of gains)"
    which = f"{letter}[{int(graph.index[b])}, {int(graph.source[b])}]" if letter == "K" else \
        f"{letter}({int(graph.k[b])})[{int(graph.index[b])}, {int(graph.source[b])}]"
    return f"gain {which} = {float(graph.value[b]):.3g} (block {b}) at node {node}"


def fit_float32(prog: NodePrograms, graph: SignalGraph) -> tuple[NodePrograms, Flushed | None]:
    """`prog` with every coefficient below FLOAT32_TINY in magnitude set to 0 (and what was flushed,
    None if nothing), or InputError when one exceeds FLOAT32_MAX (or is not finite)."""
    owners = _owners(prog)
    lists = {name: getattr(prog, name) for name in owners}
    for name, t in lists.items():
        mag = np.where(t.kind != NONE, np.abs(t.coef), 0.0)
        bad = np.flatnonzero(~(mag <= FLOAT32_MAX))
        if bad.size:
            q = int(bad[np.argmax(np.nan_to_num(mag[bad], nan=np.inf))])
            node = int(owners[name][q])
            raise InputError(f"--float32: {_name_gain(graph, node, float(mag[q]))} is outside the range of float "
                             f"(|value| <= {FLOAT32_MAX:.3g}); generate double code (leave out --float32) or rescale "
                             f"the plant's states so that the gains are smaller")
    count, largest, nodes = 0, 0.0, []
    fitted = {}
    for name, t in lists.items():
        mag = np.abs(t.coef)
        tiny = (mag > 0) & (mag < FLOAT32_TINY) & (t.kind != NONE)
        if tiny.any():
            count += int(tiny.sum())
            largest = max(largest, float(mag[tiny].max()))
            nodes.append(owners[name][tiny])
            fitted[name] = Terms(np.where(tiny, 0.0, t.coef), t.kind, t.idx, t.depth)
    if count == 0:
        return prog, None
    return replace(prog, **fitted), Flushed(count=count, largest=largest,
                                            nodes=tuple(int(v) for v in np.unique(np.concatenate(nodes))))
