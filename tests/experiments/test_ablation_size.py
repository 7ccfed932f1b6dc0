"""The ablation's dense frequency samples grow as n^2: a loop too large for them is refused with exit 2
and one line (the estimate, the budget, the largest instance that fits) before anything is synthesized
or allocated, instead of dying in a multi-GiB allocation."""

from __future__ import annotations

import re

import pytest

from mesocircuit.core.errors import SizeError
from mesocircuit.experiments import ablation
from mesocircuit.experiments import ablation_size
from mesocircuit.experiments.ablation_size import check_ablation_size


def test_ablate_on_a_2000_node_ring_is_refused_before_synthesis(monkeypatch, capsys):
    import mesocircuit.synthesis as synthesis
    from mesocircuit.cli import main

    def no_synthesis(*args, **kwargs):
        raise AssertionError("the size guard must run before synthesis")

    monkeypatch.setattr(synthesis, "synthesize", no_synthesis)
    code = main(["ablate", "--plant", "ring", "--nodes", "2000", "--locality", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "too large to ablate" in err[0] and "2,000 states" in err[0]


def test_the_suggested_size_fits_and_a_larger_one_does_not():
    limit = 3 * 2**30
    n, m, T = 2000, 1000, 20
    with pytest.raises(SizeError) as info:
        check_ablation_size(n, m, T, limit=limit)
    most = int(re.search(r"at most ~([\d,]+) states", str(info.value)).group(1).replace(",", ""))
    assert 1 < most < n
    # the bound is honest: that many states (same inputs per state) fit, 2 % more do not
    assert check_ablation_size(most, round(most * m / n), T, limit=limit) <= limit
    bigger = int(most * 1.02) + 1
    with pytest.raises(SizeError):
        check_ablation_size(bigger, round(bigger * m / n), T, limit=limit)


def test_a_compiled_graph_is_checked_too(paper_compiled, monkeypatch):
    # the paper ring fits the default budget; with a budget below its estimate the same graph is refused
    graph = paper_compiled.graph
    need = check_ablation_size(graph.n_states, graph.n_inputs, ablation._horizon_of(graph))
    monkeypatch.setattr(ablation_size, "SPECTRA_BUDGET", need // 2)
    with pytest.raises(SizeError, match="too large to ablate"):
        ablation.ablate(paper_compiled)


def test_a_loop_within_the_budget_is_not_refused():
    assert check_ablation_size(8, 4, 20) < ablation_size.SPECTRA_BUDGET
