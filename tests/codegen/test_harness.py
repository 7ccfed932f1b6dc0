"""The generated C, built with cc -std=c99 -O2 -Wall -Wextra -Werror, runs the same closed loop as the
vectorized executor: impulses at every state, 200 steps of seeded random disturbances, both variants."""

import numpy as np
import pytest

from mesocircuit.ccode.build import parse_states
from mesocircuit.graph import simulate, simulate_batch

from codegen_cases import CASES, VARIANTS

IMPULSE_CASES = tuple(c for c in CASES if c != "mdesign_stable")
RANDOM_CASES = tuple(c for c in CASES if c != "mdesign")   # see conftest: M-Design on the unstable ring
TOL = 1e-12


def _impulse_steps(b) -> int:
    # past the horizon for feedback designs; M-Design on the unstable ring only up to T + 1
    return b.maps.horizon + 1 if b.name == "mdesign" else b.maps.horizon + 10


def _executor_impulses(b, steps):
    n = b.n
    w = np.zeros((n, steps, n))
    w[np.arange(n), 0, np.arange(n)] = 1.0
    tr = simulate_batch(b.graph, w)
    return np.concatenate([tr.x, tr.x_final[:, None, :]], axis=1)      # (n, steps + 1, n)


def _harness_impulses(b, steps):
    out = []
    for j in range(b.n):
        proc = b.run(j, steps)
        assert proc.returncode == 0, proc.stderr
        out.append(parse_states(proc.stdout, b.n))
    return np.array(out)


def _disturbances(n, steps=200, seed=15):
    return np.random.default_rng(seed).standard_normal((steps, n))


def _stdin(w):
    return "\n".join(" ".join(repr(float(v)) for v in row) for row in w) + "\n"


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("case", CASES)
def test_generated_code_compiles_with_no_warnings(built, case, variant):
    b = built[(case, variant)]
    assert b.make.returncode == 0, b.make.stderr
    assert "warning" not in (b.make.stderr + b.make.stdout).lower()
    assert "-std=c99 -O2 -Wall -Wextra -Werror" in b.make.stdout     # the flags every object was built with
    assert (b.folder / "closed_loop").exists()


@pytest.mark.parametrize("case", IMPULSE_CASES)
def test_impulse_at_every_state_matches_the_vectorized_executor(built, case):
    b = built[(case, "per-node")]
    steps = _impulse_steps(b)
    got, want = _harness_impulses(b, steps), _executor_impulses(b, steps)
    assert got.shape == (b.n, steps + 1, b.n)          # STEPS + 1 lines of n values, for every impulse
    assert np.all(got[:, 0, :] == 0.0)                 # x(0) = 0
    for j in range(b.n):
        peak = np.abs(want[j]).max()
        assert np.abs(got[j] - want[j]).max() <= TOL * peak, f"impulse at state {j}"


@pytest.mark.parametrize("case", RANDOM_CASES)
def test_200_random_steps_match_the_vectorized_executor(built, case):
    b = built[(case, "per-node")]
    w = _disturbances(b.n)
    proc = b.run("--stdin", w.shape[0], stdin=_stdin(w))
    assert proc.returncode == 0, proc.stderr
    got = parse_states(proc.stdout, b.n)
    tr = simulate(b.graph, w)
    want = np.concatenate([tr.x, tr.x_final[None]])
    assert got.shape == want.shape == (201, b.n)
    assert np.abs(got - want).max() <= TOL * np.abs(want).max()


@pytest.mark.parametrize("case", CASES)
def test_per_node_and_table_variants_print_identical_output(built, case):
    per_node, table = built[(case, "per-node")], built[(case, "table")]
    w = _disturbances(per_node.n, steps=60, seed=3)
    runs = [("--stdin", 60)] + [(j, _impulse_steps(per_node)) for j in range(per_node.n)]
    for args in runs:
        stdin = _stdin(w) if args[0] == "--stdin" else None
        a, b = per_node.run(*args, stdin=stdin), table.run(*args, stdin=stdin)
        assert a.returncode == b.returncode == 0
        assert a.stdout == b.stdout, f"closed_loop {args}: the variants differ"


@pytest.mark.parametrize("case", ["paper_sls", "fir_ring", "multistate"])
def test_impulse_response_is_the_designed_map_up_to_the_horizon(built, case):
    """Line k of `closed_loop j T` is R(k) e_j for an SLS design (the harness's documented promise)."""
    b = built[(case, "table")]
    T = b.maps.horizon
    R = b.maps.dense_R()
    for j in range(b.n):
        got = parse_states(b.run(j, T).stdout, b.n)
        assert np.abs(got - R[:, :, j]).max() <= 1e-9


def test_fir_design_is_at_rest_after_its_horizon(built):
    b = built[("fir_ring", "per-node")]
    T = b.maps.horizon
    for j in range(b.n):
        got = parse_states(b.run(j, T + 15).stdout, b.n)
        assert np.abs(got[T + 1:]).max() <= 1e-9


@pytest.mark.parametrize("args, stdin, says", [
    ((8, 5), None, "STATE 8 is out of range"),
    (("-1", 5), None, "STATE must be a whole number"),
    ((0,), None, "expected two arguments"),
    ((0, "many"), None, "STEPS must be a whole number"),
    (("--stdin", 2), "1 2 3\n", "line 1 of stdin has 3 numbers, expected 8"),
    (("--stdin", 2), "0 0 0 0 0 0 0 0\n", "stdin ended after 1 line"),
    (("--stdin", 1), "0 0 0 nan 0 0 0 0\n", "'nan' is not a finite number"),
])
def test_harness_refuses_bad_arguments_with_exit_2(built, args, stdin, says):
    proc = built[("paper_sls", "table")].run(*args, stdin=stdin)
    assert proc.returncode == 2
    assert says in proc.stderr
    assert proc.stderr.count("\n") <= 2


def test_zero_steps_prints_the_initial_state_only(built):
    proc = built[("paper_sls", "per-node")].run(3, 0)
    assert proc.returncode == 0 and proc.stdout == " ".join(["0"] * 8) + "\n"
