"""A numerical failure is its own verdict (issue 29): a well-scaled cart chain whose d = 2 column problems are
nearly dependent in float64 is neither solved with maps that miss their constraints nor called infeasible; it
ends in NumericalError (exit 5) with relaxations that were re-solved and checked, never "rescale A, B". The
FIR variant is infeasible in exact arithmetic (ranks over a prime field), and the verdict says so."""

import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from _cart_chain import DT, cart_chain, cart_chain_matrices

from mesocircuit.core.errors import InfeasibleError, NumericalError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.columns import ColumnContext, assemble_column
from mesocircuit.synthesis.hops import hop_table, hops_within
from mesocircuit.synthesis.scale import scale_trouble
from mesocircuit.synthesis.weights import weight_matrices

CART = dict(locality=2, comm_speed=1, input_weight=1.0)


def _column(plant, problem, j):
    Q, Ru = weight_matrices(plant, problem)
    radius = problem.radius(np.arange(problem.T + 1))
    hops = hops_within(hop_table(plant.topology, radius.max() + 1), radius.max())
    return assemble_column(ColumnContext.build(plant, problem, hops, Q, Ru), j)


def _rank_mod_p(M: np.ndarray, p: int = 2147483629) -> int:
    """The exact rank of a float matrix (its entries are dyadic rationals) over GF(p): a lower bound of the
    rank over the rationals, equal to it unless p divides every maximal nonzero minor."""
    R = np.array([[Fraction(float(x)).numerator % p * pow(Fraction(float(x)).denominator % p, p - 2, p) % p
                   for x in row] for row in M], dtype=np.int64)
    rank = 0
    for c in range(R.shape[1]):
        pivots = np.flatnonzero(R[rank:, c])
        if pivots.size == 0:
            continue
        i = rank + pivots[0]
        R[[rank, i]] = R[[i, rank]]
        R[rank] = R[rank] * pow(int(R[rank, c]), p - 2, p) % p
        others = np.flatnonzero(R[:, c])
        others = others[others != rank]
        R[others] = (R[others] - R[others, c][:, None] * R[rank][None, :] % p) % p
        rank += 1
        if rank == R.shape[0]:
            break
    return rank


@pytest.mark.parametrize("solver", ["auto", "cvxpy"])
def test_the_cart_chain_at_d2_is_a_numerical_failure_with_checked_advice(solver):
    # main before this fix: SolverError "... condition ~1.1e+12 ... rescale A, B, Q and R_u", exit 3 (infeasible's)
    plant = cart_chain()
    with pytest.raises(NumericalError) as info:
        synthesize(plant, SynthesisProblem(**CART), RunSettings(solver=solver, lqr_reference=False))
    text = str(info.value)
    assert not isinstance(info.value, InfeasibleError) and "not an infeasibility" in text
    assert "rescale" not in text and "well scaled" in text
    assert "d = 3 (checked: solves" in info.value.remedy
    # the advice was checked: d = 3 solves, with maps that meet their constraints
    maps = synthesize(plant, SynthesisProblem(**{**CART, "locality": 3}), RunSettings(lqr_reference=False))
    scale = max(1.0, max(float(abs(r.data).max(initial=0)) for r in maps.R))
    assert maps.feasibility_residual.max() <= 1e-12 * scale


def test_the_failing_column_is_feasible_only_through_a_direction_float64_cannot_resolve():
    # exact arithmetic (ranks over a prime field): column 10's constraints are consistent, with rank 230 of 232
    # equations; float64 resolves fewer independent directions, with or without row equilibration, so any
    # exact design leans on a singular value at round-off level (extended precision, 60 digits: its minimum-norm
    # solution has gains of 1.3e10 and H2 2.1e20 for this column alone, against 58 for the best float64 miss;
    # column 11: 1.9e11 and 4.3e22)
    col = _column(cart_chain(), SynthesisProblem(**CART), 10)
    exact = _rank_mod_p(col.C)
    assert exact == _rank_mod_p(np.c_[col.C, col.b]) == col.C.shape[0] - 2
    eps = np.finfo(float).eps
    for C in (col.C, col.C / np.linalg.norm(col.C, axis=1)[:, None]):
        s = np.linalg.svd(C, compute_uv=False)
        assert np.count_nonzero(s > max(C.shape) * eps * s[0]) < exact


def test_the_fir_variant_is_infeasible_in_exact_arithmetic_and_called_so():
    plant = cart_chain()
    problem = SynthesisProblem(**CART, fir=True)
    col = _column(plant, problem, 10)
    rank = _rank_mod_p(col.C)
    assert rank == col.C.shape[1] < col.C.shape[0]                    # full column rank, more equations
    assert _rank_mod_p(np.c_[col.C, col.b]) == rank + 1               # b outside C's range: infeasible
    # main before this fix: "numerical failure ... condition ~5.5e+08" (no verdict)
    with pytest.raises(InfeasibleError) as info:
        synthesize(plant, problem, RunSettings(lqr_reference=False))
    assert "checked: feasible" in str(info.value)


def test_rescaling_is_advised_only_for_badly_scaled_data():
    plant = cart_chain()
    Q, Ru = weight_matrices(plant, SynthesisProblem(**CART))
    assert scale_trouble(plant.A, plant.B, Q, Ru, 20) == ""
    bad = ring(spectral_radius=1e5)
    Q, Ru = weight_matrices(bad, SynthesisProblem())
    assert "grow" in scale_trouble(bad.A, bad.B, Q, Ru, 10)
    with pytest.raises(NumericalError) as info:
        synthesize(bad, SynthesisProblem(locality=2, comm_speed=1, horizon=10), RunSettings(lqr_reference=False))
    assert "rescale" in str(info.value)


def test_the_cli_exits_5_for_the_cart_chain(tmp_path, capsys):
    from mesocircuit.cli import main

    A, B = cart_chain_matrices()
    path = tmp_path / "carts.npz"
    np.savez(path, A=A, B=B, state_node=np.repeat(np.arange(6), 2), actuator_node=np.array([0, 2, 4]), dt=DT)
    base = ["compile", "--quiet", "--plant", "matrices", "--matrices", str(path), "--locality", "2",
            "--comm-speed", "1", "--input-weight", "1", "--lqr-reference", "false"]
    assert main(base) == 5                      # main before this fix: 3, infeasible's code
    err = capsys.readouterr().err
    assert err.startswith("mesocircuit: error: numerical failure") and "d = 3 (checked: solves" in err
    assert "rescale" not in err
    helped = subprocess.run([sys.executable, "-m", "mesocircuit", "--help"], capture_output=True, text=True)
    assert "5 numerical failure" in " ".join(helped.stdout.split())
