from pathlib import Path

import pytest

from mesocircuit.compiler import compile_maps
from mesocircuit.spec import load_spec
from mesocircuit.synthesis import synthesize

PAPER_SPEC = Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml"


@pytest.fixture(scope="session")
def paper_spec():
    return load_spec(PAPER_SPEC)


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
def paper_ablation(paper_compiled):
    from mesocircuit.experiments import ablate

    return ablate(paper_compiled)
