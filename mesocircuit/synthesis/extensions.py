"""User extensions of a synthesis: an extra objective term and extra constraints written as functions of
the cvxpy expressions of the spectral elements R(k), M(k), k = 0..T (the way SLSpy lets users subclass
its objectives and constraints, without editing the package). A synthesis with extensions is solved
as one cvxpy/Clarabel problem over every column (synthesis/solve.py's monolithic path)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method

__all__ = ["Extensions", "check_extensions", "check_extension_size", "element_expressions", "apply_extensions",
           "EXTENSION_MAX_UNKNOWNS", "EXTENSION_TOLERANCE"]

# one cvxpy problem holds every column when hooks are given (as the L1 objective's does)
EXTENSION_MAX_UNKNOWNS = 20_000
# Clarabel's gap and feasibility tolerance with hooks: the user's cones stall short of the H2 QP's 1e-12
EXTENSION_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Extensions:
    """`constraints(R, M)` returns a list of cvxpy constraints, `objective(R, M)` a scalar cvxpy
    expression (convex, DCP), added to the problem's own objective; either may be None."""

    constraints: object = None
    objective: object = None

    @property
    def any(self) -> bool:
        return self.constraints is not None or self.objective is not None


def check_extensions(extra_constraints, extra_objective, problem) -> Extensions:
    """Extensions from synthesize's keyword arguments: TypeError for something that is not callable,
    InputError for a problem the hooks cannot reach (LQR, approximate localization, RFD)."""
    for name, f in (("extra_constraints", extra_constraints), ("extra_objective", extra_objective)):
        if f is not None and not callable(f):
            raise TypeError(f"{name} must be a function f(R, M) of the lists of cvxpy expressions R[k], M[k], "
                            f"got {type(f).__name__}")
    ext = Extensions(extra_constraints, extra_objective)
    if ext.any:
        if problem.method == Method.LQR:
            raise InputError("extra_constraints / extra_objective act on the SLS or M-Design maps R(k), M(k); LQR has "
                             "none (use method 'sls' with no locality for the same controller)")
        if problem.approx_locality is not None or problem.rfd is not None:
            raise InputError("extra_constraints / extra_objective cannot be combined with approximate localization or "
                             "RFD yet; express the whole problem with the hooks instead")
    return ext


def check_extension_size(settings, unknowns: int) -> None:
    """Refuse hooks the monolithic solve cannot take: the column-wise solver asked for by name, or more
    unknowns than EXTENSION_MAX_UNKNOWNS."""
    if settings.solver == "columnwise":
        raise InputError("solver \"columnwise\" cannot take extra_constraints / extra_objective: they may couple "
                         "the columns of (R, M); use solver \"auto\" or \"cvxpy\"")
    if unknowns > EXTENSION_MAX_UNKNOWNS:
        raise InputError(f"a synthesis with extra_constraints / extra_objective is solved as one cvxpy problem, and "
                         f"this one has {unknowns:,} unknowns, beyond the {EXTENSION_MAX_UNKNOWNS:,} it solves in about "
                         f"a minute; shorten the horizon or tighten the locality")


def element_expressions(z, locals_, n: int, m: int, T: int):
    """R[k] (n x n) and M[k] (m x n), k = 0..T, as cvxpy expressions of the stacked unknowns z (column
    by column, as the monolithic solve lays them out); entries outside the support are zero."""
    import cvxpy as cp

    kind = np.concatenate([c.var_kind for c in locals_]).astype(np.int64)
    k = np.concatenate([c.var_k for c in locals_]).astype(np.int64)
    row = np.concatenate([c.var_row for c in locals_]).astype(np.int64)
    col = np.concatenate([np.full(c.H.shape[0], c.column) for c in locals_]).astype(np.int64)
    pos = np.arange(k.size)
    out = []
    for which, rows in ((0, n), (1, m)):
        elements = []
        for kk in range(T + 1):
            sel = (kind == which) & (k == kk)
            if not sel.any():
                elements.append(cp.Constant(np.zeros((rows, n))))
                continue
            S = sp.csr_array((np.ones(int(sel.sum())), (col[sel] * rows + row[sel], pos[sel])),
                             shape=(rows * n, k.size))
            elements.append(cp.reshape(S @ z, (rows, n), order="F"))
        out.append(elements)
    return out[0], out[1]


def apply_extensions(ext: Extensions, z, locals_, plant, T: int, objective, constraints):
    """(objective, constraints) with the user's terms added; InputError naming the hook that returned
    something cvxpy cannot use."""
    import cvxpy as cp

    if not ext.any:
        return objective, constraints
    R, M = element_expressions(z, locals_, plant.n_states, plant.n_inputs, T)
    if ext.constraints is not None:
        extra = ext.constraints(R, M)
        extra = [extra] if isinstance(extra, cp.constraints.constraint.Constraint) else list(extra or [])
        bad = [c for c in extra if not isinstance(c, cp.constraints.constraint.Constraint)]
        if bad:
            raise InputError(f"extra_constraints returned {type(bad[0]).__name__}, not a cvxpy constraint; return a list "
                             f"such as [M[k][0, :] == 0 for k in range(len(M))]")
        constraints = list(constraints) + extra
    if ext.objective is not None:
        term = ext.objective(R, M)
        if not isinstance(term, cp.Expression) or not term.is_scalar():
            raise InputError(f"extra_objective returned {type(term).__name__}; it must return a scalar cvxpy expression")
        if not term.is_convex():
            raise InputError("extra_objective is not convex under cvxpy's DCP rules; the synthesis minimizes it, so "
                             "write it as a convex expression (norms, abs, sums of squares)")
        objective = objective + term
    return objective, constraints
