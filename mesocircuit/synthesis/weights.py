"""The cost weights of a synthesis problem as validated sparse matrices: Q (states) and R_u (inputs).
Synthesis (solve.py), the infeasibility diagnosis (diagnose.py) and the cost of an implemented loop
read them from here, so none of them imports another for it."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["weight_matrices"]


def weight_matrices(plant: Plant, problem: SynthesisProblem) -> tuple[sp.csr_array, sp.csr_array]:
    """Q (n_states x n_states) and R_u (n_inputs x n_inputs) as CSR, validated (symmetric, PSD / PD)."""
    return (_weight("state_weight", problem.state_weight, plant.n_states, strict=False),
            _weight("input_weight", problem.input_weight, plant.n_inputs, strict=True))


def _weight(name: str, value, size: int, strict: bool) -> sp.csr_array:
    if np.isscalar(value):
        return sp.csr_array(sp.identity(size, format="csr") * float(value))
    mat = value.toarray() if sp.issparse(value) else np.asarray(value, dtype=float)
    if mat.ndim == 1 and mat.size == size:
        mat = np.diag(mat)
    if mat.shape != (size, size):
        raise InputError(f"{name} has shape {mat.shape} but ({size}, {size}) was expected "
                         f"(give a scalar, a length-{size} diagonal, or a {size}x{size} matrix)")
    if not np.all(np.isfinite(mat)):
        raise InputError(f"{name} has NaN or inf entries")
    if not np.allclose(mat, mat.T, atol=1e-12):
        raise InputError(f"{name} is not symmetric; pass (W + W.T) / 2")
    low = float(np.linalg.eigvalsh(mat).min()) if size <= 2000 else 0.0
    if low < (1e-14 if strict else -1e-12):
        need = "positive definite" if strict else "positive semidefinite"
        raise InputError(f"{name} must be {need}; its smallest eigenvalue is {low:.3g}")
    return sp.csr_array(mat)
