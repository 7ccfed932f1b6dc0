"""The controller as equations, read off the graph's paths (sympy): per node, every summer's output as
a sum of gains times delayed signals, e.g. u_2(t) = -0.88*dhat_2(t) - 0.6*dhat_1(t-1); and, for
small graphs, a symbolic check that graph + plant realize the designed closed-loop maps.

An output-feedback graph (conventions section 9) gives the difference equations of its realization, named by
the blocks' roles: y_q(t) = sum_j C[q, j] x_j(t) + v_q(t) at the sensor's node, beta_i(t) = -sum R(k) beta(t+1-k)
- sum N(k) y(t-k) and u_p(t) = sum M(k) beta(t+1-k) + sum L(k) y(t-k), every coefficient a kept gain.

Each summer input is a chain root -> delays/links/gains -> summer; it contributes
sign * (product of gains) * root(t - lag). Indices are 0-based throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.structure import check_maps, loop_summers, trace_chains
from mesocircuit.core.errors import GraphError, InputError, SizeError
from mesocircuit.graph.ir import Role, SignalGraph
from mesocircuit.graph.kinds import Evaluation, Part, kind_is, spec_of
from mesocircuit.core.methods import Method

__all__ = ["NodeEquations", "controller_equations", "symbolic_transfer_check", "SYMBOLIC_LIMIT"]

# the symbolic check inverts polynomial matrices of this size; beyond it use check_realization
SYMBOLIC_LIMIT = 6
_DIGITS = 4
_NOTE = "indices are 0-based; coefficients rounded to 4 significant digits"
_OUTFB_NOTE = "output feedback, conventions section 9: beta is the controller's state, y the measurements; "


@dataclass(frozen=True, eq=False)
class NodeEquations:
    """Node `node`'s equations: `text` (one line per summer, plain), `latex` (one line per summer),
    `equations` (sympy Eq objects with full-precision coefficients) and `note`."""

    node: int
    text: str
    latex: str
    equations: tuple
    note: str = _NOTE


@dataclass(frozen=True)
class _Term:
    root: int
    lag: int
    coef: float


def _summer_kinds(graph: SignalGraph) -> dict:
    """Per summer block: 'dhat' (a -1 input closes a loop there), 'xhat' (feeds such an input),
    'u' (feeds an actuator) or 'sum'."""
    kind = graph.kind
    summers = np.flatnonzero(kind_is(kind, "evaluation", Evaluation.SUM))
    loops = loop_summers(graph)
    feeds_neg = set(graph.src[(graph.sign == -1) & loops[graph.dst]].tolist())
    feeds_act = set(graph.src[kind_is(kind[graph.dst], "part", Part.ACTUATOR)].tolist())
    out = {}
    for s in summers.tolist():
        out[s] = "dhat" if loops[s] else "xhat" if s in feeds_neg else "u" if s in feeds_act else "sum"
    # output feedback: the summers say what they are (beta is a loop summer, y a plant-side sum)
    for s in np.flatnonzero(np.isin(graph.role, (Role.BETA, Role.Y)) & kind_is(kind, "evaluation", Evaluation.SUM)):
        out[int(s)] = "beta" if graph.role[s] == Role.BETA else "y"
    return out


def _signal(graph: SignalGraph, b: int, summer_kind: dict) -> tuple[str, str]:
    """(plain name, LaTeX name) of block b's output signal."""
    spec = spec_of(graph.kind[b])
    i = int(graph.index[b])
    if spec.symbol is not None:          # a sensed signal: x_i, w_i (graph/kinds.py)
        return f"{spec.symbol}_{i}", f"{spec.symbol}_{{{i}}}"
    if spec.evaluation == "sum":
        which = summer_kind.get(b, "sum")
        if which == "dhat":
            return f"dhat_{i}", rf"\hat{{\delta}}_{{{i}}}"
        if which == "xhat":
            return f"xhat_{i}", rf"\hat{{x}}_{{{i}}}"
        if which == "u":
            return f"u_{i}", f"u_{{{i}}}"
        if which == "beta":
            return f"beta_{i}", rf"\beta_{{{i}}}"
        if which == "y":
            return f"y_{i}", f"y_{{{i}}}"
    return f"s_{b}", f"s_{{{b}}}"


def _input_terms(graph: SignalGraph, blocks) -> dict:
    """For each block in `blocks`: its inputs as terms (root, lag, coefficient), like terms merged."""
    chains = trace_chains(graph)
    want = np.zeros(graph.n_blocks, dtype=bool)
    want[np.asarray(list(blocks), dtype=np.int64)] = True
    edges = np.flatnonzero(want[graph.dst])
    out = {int(b): {} for b in blocks}
    for e in edges.tolist():
        s, d = int(graph.src[e]), int(graph.dst[e])
        root = int(chains.root[s])
        if root < 0:
            raise GraphError(f"{graph.block_name(s)} sits on a loop of delays/links/gains with no source; "
                             f"its signal is undefined")
        key = (root, int(chains.lag[s]))
        out[d][key] = out[d].get(key, 0.0) + float(graph.sign[e]) * float(chains.gain[s])
    return {b: [_Term(r, lag, c) for (r, lag), c in sorted(terms.items()) if c != 0.0]
            for b, terms in out.items()}


def _fmt(value: float) -> str:
    return f"{value:.{_DIGITS}g}"


def _line(lhs: str, terms: list[tuple[float, str]], latex: bool) -> str:
    if not terms:
        return f"{lhs} = 0"
    parts = []
    for n, (coef, name) in enumerate(terms):
        mag = abs(coef)
        sign = "-" if coef < 0 else "+"
        factor = "" if _fmt(mag) == "1" else (_fmt(mag) + (" " if latex else "*"))
        if latex and "e" in _fmt(mag):
            import sympy

            factor = sympy.latex(sympy.Float(mag, _DIGITS)) + " "
        body = factor + name
        parts.append(("-" + body if sign == "-" else body) if n == 0 else f" {sign} {body}")
    return f"{lhs} = " + "".join(parts)


def _is_outfb(kinds: dict) -> bool:
    return any(which == "beta" for which in kinds.values())


def controller_equations(graph: SignalGraph, node: int) -> NodeEquations:
    """The equations of every summer at one node of a compiled controller.

    For state feedback the delta-hat, x-hat and actuator summers, e.g.
    ``u_2(t) = -0.88*dhat_2(t) - 0.6*dhat_1(t-1)``; for output feedback the measurement, beta
    and actuator summers. Indices are 0-based; the text rounds coefficients to 4 significant
    digits, the sympy equations keep full precision (sympy is imported on the first call).

    Parameters
    ----------
    graph : SignalGraph
        A compiled graph (``CompiledController.graph``).
    node : int
        The network node, 0-based.

    Returns
    -------
    NodeEquations
        ``node``, ``text`` (one plain line per summer, after a comment line), ``latex`` (one line
        per summer), ``equations`` (sympy ``Eq`` objects) and ``note``.

    Raises
    ------
    TypeError
        `graph` is not a SignalGraph, or `node` is not an integer.
    InputError
        A node outside 0..n_nodes-1.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> eqs = mc.controller_equations(compiled.graph, 2)
    >>> for line in eqs.text.splitlines()[:3]:
    ...     print(line[:40])
    # node 2 (indices are 0-based; coefficie
    dhat_2(t) = x_2(t) - xhat_2(t)
    xhat_2(t) = -0.2825*dhat_2(t-1) - 0.0896
    >>> len(eqs.equations)      # the delta-hat, x-hat and actuator summers
    3
    """
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"controller_equations needs a SignalGraph (from compile_maps), got {type(graph).__name__}")
    n_nodes = graph.n_nodes
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)):
        raise TypeError(f"node must be an integer in 0..{n_nodes - 1}, got {node!r}")
    if not 0 <= node < n_nodes:
        raise InputError(f"node must be an integer in 0..{n_nodes - 1}, got {node!r}")
    kinds = _summer_kinds(graph)
    order = {"y": 0, "beta": 1, "dhat": 2, "xhat": 3, "u": 4, "sum": 5}
    summers = sorted((b for b in kinds if int(graph.node[b]) == node),
                     key=lambda b: (order[kinds[b]], int(graph.index[b]), b))
    terms = _input_terms(graph, summers)
    import sympy  # about 1 s to import: only when equations are asked for, never in a plain compile

    t = sympy.Symbol("t")
    text, latex, eqs = [], [], []
    for s in summers:
        name, tex = _signal(graph, s, kinds)
        # lag first, then the larger contribution, then the source: a stable reading order
        ts = sorted(terms[s], key=lambda x: (x.lag, -float(_fmt(abs(x.coef))), int(graph.index[x.root]), x.root))
        plain, fancy, rhs = [], [], []
        for term in ts:
            rname, rtex = _signal(graph, term.root, kinds)
            arg = "t" if term.lag == 0 else f"t-{term.lag}"
            plain.append((term.coef, f"{rname}({arg})"))
            fancy.append((term.coef, f"{rtex}({arg})"))
            rhs.append(term.coef * sympy.Function(rname)(t - term.lag))
        if kinds[s] == "y":   # the measurement noise enters at the measurement summer's output
            q = int(graph.index[s])
            plain.append((1.0, f"v_{q}(t)"))
            fancy.append((1.0, f"v_{{{q}}}(t)"))
            rhs.append(sympy.Function(f"v_{q}")(t))
        text.append(_line(f"{name}(t)", plain, latex=False))
        latex.append(_line(f"{tex}(t)", fancy, latex=True))
        eqs.append(sympy.Eq(sympy.Function(name)(t), sympy.Add(*rhs)))
    header = f"# node {node} ({_OUTFB_NOTE if _is_outfb(kinds) else ''}{_NOTE})"
    return NodeEquations(node=int(node), text="\n".join([header] + text), latex="\n".join(latex),
                         equations=tuple(eqs))


# ------------------------------------------------------------------ symbolic closed loop

def symbolic_transfer_check(graph: SignalGraph, maps, tol: float = 1e-9) -> tuple[bool, float]:
    """Derive the controller's polynomials in q = z^-1 from the graph's paths, close the loop with the
    plant x = q (A x + B u + w) symbolically (sympy, polynomial matrices over RR[q]), and compare the
    transfers w -> x and w -> u with sum_k R(k) q^k and sum_k M(k) q^k. All coefficients are compared
    for FIR maps (so the response must vanish after T); degrees 0..T otherwise.

    Returns (ok, max_coeff_error), ok meaning max_coeff_error <= tol. Needs n_states <= SYMBOLIC_LIMIT."""
    import sympy
    from sympy.polys.matrices import DomainMatrix

    maps = check_maps(graph, maps, "symbolic_transfer_check")
    n, m = maps.n_states, maps.n_inputs
    if n > SYMBOLIC_LIMIT:
        raise SizeError(f"the symbolic check handles at most {SYMBOLIC_LIMIT} states, the graph has {n}; "
                        f"use check_realization (numerical, any size) instead")
    # LQR (u = K x) never has a finite response, whatever the problem's fir flag says
    T, fir = maps.horizon, bool(maps.problem.fir) and maps.method != Method.LQR
    q = sympy.Symbol("q")
    ring = sympy.RR[q]
    Q = ring.convert(q)
    zero, one = ring.zero, ring.one
    kinds = _summer_kinds(graph)
    summers = sorted(kinds)
    loops = [s for s in summers if kinds[s] == "dhat"]
    actuators = np.flatnonzero(kind_is(graph.kind, "part", Part.ACTUATOR)).tolist()
    terms = _input_terms(graph, summers + actuators)

    # express every non-loop summer (and actuator) over the base signals: loop summers, x, w
    expanded: dict[int, dict] = {}

    def expand(b: int, stack=()) -> dict:
        if b in expanded:
            return expanded[b]
        if b in stack:
            raise GraphError("summers feed each other in a cycle that no delta-hat summer cuts; "
                             "the symbolic check needs the SLS / M-Design / LQR structure")
        out: dict = {}
        for term in terms[b]:
            poly = ring.convert(sympy.Float(term.coef, 17)) * Q ** term.lag
            root = term.root
            root_spec = spec_of(graph.kind[root])
            if root_spec.evaluation == "sum" and kinds[root] != "dhat":
                for base, p in expand(root, stack + (b,)).items():
                    out[base] = out.get(base, zero) + poly * p
                continue
            if root_spec.symbol in ("x", "w"):
                base = (root_spec.symbol, int(graph.index[root]))
            elif root_spec.evaluation == "sum":
                base = ("y", loops.index(root))
            else:
                raise GraphError(f"{graph.block_name(root)} feeds the controller directly; the symbolic check "
                                 f"expects sensors, summers, delays, links and gains only")
            out[base] = out.get(base, zero) + poly
        expanded[b] = out
        return out

    ell = len(loops)

    def matrix(rows_of: list, kind: str, width: int):
        mat = [[zero] * width for _ in rows_of]
        for r, b in enumerate(rows_of):
            for (which, idx), p in expand(b).items():
                if which == kind:
                    mat[r][idx] = mat[r][idx] + p
        return DomainMatrix(mat, (len(rows_of), width), ring)

    # loop summers: Y = N Y + S x + Wc w ; actuators (rows in plant input order): u = Mh Y + Kx x + Mw w
    N, S, Wc = matrix(loops, "y", ell), matrix(loops, "x", n), matrix(loops, "w", n)
    Mh, Kx, Mw = _actuator_maps(graph, actuators, matrix, ring, m, ell, n)
    if not graph.plant.has_matrices:
        raise InputError("symbolic_transfer_check needs the plant matrices (graph.plant.A, graph.plant.B)")
    A, B = (_const(ring, _dense(mat)) for mat in (graph.plant.A, graph.plant.B))
    In = DomainMatrix.eye(n, ring)
    if ell:
        P, d = (DomainMatrix.eye(ell, ring) - N).adj_det()
    else:
        P, d = DomainMatrix.zeros((0, 0), ring), one
    qB = B * Q
    # eliminate Y = P (S x + Wc w) / d:  Lx x = Gx w
    Lx = (In - A * Q - qB * Kx) * d - qB * Mh * P * S if ell else In - A * Q - qB * Kx
    Gx = (In * Q + qB * Mw) * d + qB * Mh * P * Wc if ell else In * Q + qB * Mw
    adjL, detL = Lx.adj_det()
    num_x = adjL * Gx                                          # Phi_x = num_x / detL
    # Phi_u = Mh Phi_Y + Kx Phi_x + Mw, Phi_Y = P (S Phi_x + Wc) / d
    if ell:
        num_u = Mh * P * (S * num_x + Wc * detL) + (Kx * num_x + Mw * detL) * d
        den_u = detL * d
    else:
        num_u = Kx * num_x + Mw * detL
        den_u = detL
    R_poly = _series(ring, Q, maps.R, n, n)
    M_poly = _series(ring, Q, maps.M, m, n)
    deg = None if fir else T
    err_x = _max_coeff(num_x - R_poly * detL, detL, deg)
    err_u = _max_coeff(num_u - M_poly * den_u, den_u, deg)
    err = max(err_x, err_u)
    return bool(err <= tol), float(err)


def _actuator_maps(graph: SignalGraph, actuators: list, matrix, ring, m: int, ell: int, n: int) -> tuple:
    """(Mh, Kx, Mw) of u = Mh Y + Kx x + Mw w: the actuator blocks' rows (`matrix(blocks, kind, width)`) in
    plant input order."""
    from sympy.polys.matrices import DomainMatrix

    act_rows = [int(graph.index[a]) for a in actuators]
    order = np.argsort(act_rows)
    Pm = [[ring.zero] * len(actuators) for _ in range(m)]
    for col, a in enumerate(order.tolist()):
        Pm[act_rows[a]][col] = ring.one
    Sel = DomainMatrix(Pm, (m, len(actuators)), ring)        # actuator blocks -> plant input ports
    acts_sorted = [actuators[a] for a in order.tolist()]
    return tuple(Sel * matrix(acts_sorted, kind, width) for kind, width in (("y", ell), ("x", n), ("w", n)))


def _dense(mat) -> np.ndarray:
    return np.asarray(mat.toarray() if hasattr(mat, "toarray") else mat, dtype=float)


def _const(ring, arr: np.ndarray):
    import sympy
    from sympy.polys.matrices import DomainMatrix

    rows = [[ring.convert(sympy.Float(float(v), 17)) if v != 0 else ring.zero for v in row] for row in arr]
    return DomainMatrix(rows, arr.shape, ring)


def _series(ring, Q, mats, rows: int, cols: int):
    """sum_k mats[k] q^k as a polynomial matrix."""
    import sympy
    from sympy.polys.matrices import DomainMatrix

    out = [[ring.zero] * cols for _ in range(rows)]
    for k, mat in enumerate(mats):
        coo = mat.tocoo()
        for i, j, v in zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist()):
            out[i][j] = out[i][j] + ring.convert(sympy.Float(v, 17)) * Q ** k
    return DomainMatrix(out, (rows, cols), ring)


def _max_coeff(residual, den, max_degree: int | None) -> float:
    """Largest |coefficient| of the residual numerator (degrees <= max_degree, all if None), in units
    of the denominator's constant term (1 for a well-posed loop), i.e. of the transfer's coefficients."""
    c0 = float(den.coeff(1))
    if c0 == 0.0:
        raise GraphError("the closed loop is not well posed (its determinant vanishes at q = 0): "
                         "an algebraic loop; run check_causality")
    worst = 0.0
    for row in residual.to_list():
        for p in row:
            for (k,), c in p.terms():
                if max_degree is None or k <= max_degree:
                    worst = max(worst, abs(float(c)))
    return worst / abs(c0)
