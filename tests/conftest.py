"""Fixtures shared by every test folder, and the Hypothesis profiles.

The paper's ring (DESIGN.md section 3: 8 nodes, actuated at 0, 2, 4, 6; d = 2, c = 1, a = 0, T = 20,
truncated), loaded from examples/paper_ring.toml and solved once per session in all three methods,
as maps and as compiled controllers (graph + maps beside it). Folders that need more (the synthesis
checks, the ablation, the viewer page) build on these rather than solving the ring again.

Hypothesis: the "quick" profile is the default (`make test`), "ci" the full budgets (.ci/run sets
HYPOTHESIS_PROFILE=ci); tests scale their budgets with _budget.budget (tests/_budget.py)."""

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.spec import load_spec
from mesocircuit.synthesis import SynthesisProblem, synthesize

from _budget import profile

# reproducible: no example database, derandomized generation, no per-example deadline (a synthesis
# can take a second on a loaded machine)
_REPRODUCIBLE = dict(database=None, derandomize=True, deadline=None, print_blob=True,
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("ci", max_examples=100, **_REPRODUCIBLE)
settings.register_profile("quick", max_examples=10, **_REPRODUCIBLE)
settings.load_profile(profile())

PAPER_SPEC = Path(__file__).resolve().parents[1] / "examples" / "paper_ring.toml"
# the paper's problem as keyword arguments (the spec's [synthesis] table; tests vary it with dict(...))
PAPER_PROBLEM = dict(method="sls", locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False)


@pytest.fixture(scope="session")
def paper_spec():
    spec = load_spec(PAPER_SPEC)
    assert spec.problem == SynthesisProblem(**PAPER_PROBLEM), "examples/paper_ring.toml is the paper's problem"
    return spec


@pytest.fixture(scope="session")
def paper_maps(paper_spec):
    return synthesize(paper_spec.plant, paper_spec.problem, paper_spec.settings)


@pytest.fixture(scope="session")
def paper_compiled(paper_spec, paper_maps):
    return compile_maps(paper_maps, tol=paper_spec.compile_tol)


@pytest.fixture(scope="session")
def paper_graph(paper_compiled):
    return paper_compiled.graph


@pytest.fixture(scope="session")
def mdesign_compiled(paper_spec):
    problem = SynthesisProblem(**dict(PAPER_PROBLEM, method="mdesign"))
    return compile_maps(synthesize(paper_spec.plant, problem, paper_spec.settings), tol=paper_spec.compile_tol)


@pytest.fixture(scope="session")
def mdesign_graph(mdesign_compiled):
    return mdesign_compiled.graph


@pytest.fixture(scope="session")
def lqr_compiled(paper_spec):
    problem = SynthesisProblem(method="lqr", horizon=20)
    return compile_maps(synthesize(paper_spec.plant, problem, paper_spec.settings), tol=paper_spec.compile_tol)


@pytest.fixture(scope="session")
def lqr_graph(lqr_compiled):
    return lqr_compiled.graph
