"""The trade-off of controller refinement: circuit size against the implemented loop's cost over the
equation weight, each point a compiled refined controller measured by the passes."""

import pytest

import mesocircuit as mc
from mesocircuit.core.errors import InputError


def test_the_sweep_trades_circuit_size_for_cost(paper_spec, paper_maps):
    sweep = mc.refine_sweep(paper_maps, order=2, objective="group", weights=(0.01, 10.0, 1000.0),
                            locality=2, comm_speed=1, tol=paper_spec.compile_tol)
    rows = {r["equation_weight"]: r for r in sweep.rows}
    assert sweep.target["memory"] > max(r["memory"] for r in sweep.rows)
    # the weakest tie to the closed loop gives the sparsest controller: nothing acts, the plant's own modes
    assert rows[0.01]["stable"] is False and rows[0.01]["memory"] <= rows[10.0]["memory"]
    # a strong tie holds the synthesized loop's cost
    assert rows[1000.0]["stable"] and rows[1000.0]["normalized_cost"] == pytest.approx(
        paper_maps.normalized_cost, rel=1e-3)
    fig = sweep.figure()
    assert len(fig.axes) == 1 and fig.axes[0].get_xlabel().startswith("normalized cost")


def test_the_sweep_refuses_an_empty_or_huge_grid(paper_maps):
    with pytest.raises(InputError, match="equation weights"):
        mc.refine_sweep(paper_maps, weights=())
    with pytest.raises(InputError, match="equation weights"):
        mc.refine_sweep(paper_maps, weights=[1.0] * 65)
