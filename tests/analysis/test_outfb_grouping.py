"""The output-feedback realization check superposes impulses whose designed responses touch no common
state or input (as the state-feedback check does above GROUPING_THRESHOLD states), so that it stays
linear in the network's size: it must still see every wrong gain, per map, and agree with the check
that runs every impulse on its own (up to the weights in [1, 2) it scales impulses by)."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.analysis.outfb import check_outfb_realization
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback


@pytest.fixture(scope="module")
def compiled():
    plant = ring(64, spectral_radius=1.8, actuated="even")
    problem = SynthesisProblem(horizon=12, locality=3, comm_speed=1.0)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "even", sigma_v=0.1))
    return maps, compile_maps(maps, tol=1e-10)


def _scale(maps) -> float:
    return max(float(abs(mat).max()) for maps_k in (maps.R, maps.M, maps.N, maps.L) for mat in maps_k if mat.nnz)


def test_grouped_check_agrees_with_one_impulse_per_column(compiled):
    maps, c = compiled
    alone = check_outfb_realization(c.graph, maps, grouping="none")
    grouped = check_outfb_realization(c.graph, maps, grouping="support")
    tol = 1e-8 * _scale(maps)
    for f in ("error_R", "error_M", "error_N", "error_L"):
        assert getattr(alone, f) < tol and getattr(grouped, f) < 2 * tol, f


@pytest.mark.parametrize("role, field", [(Role.N_GAIN, "error_N"), (Role.L_GAIN, "error_L"),
                                         (Role.M_GAIN, "error_M")])
def test_grouped_check_sees_one_wrong_gain_in_the_map_it_belongs_to(compiled, role, field):
    maps, c = compiled
    g = c.graph
    gains = np.flatnonzero((g.kind == BlockKind.GAIN) & (g.role == role))
    value = np.array(g.value, dtype=float)
    early = gains[g.lag[gains] == g.lag[gains].min()]   # read early enough to act within k <= T
    hit = early[early.size // 2]
    bump = 1e-3 * _scale(maps)
    value[hit] += bump
    report = check_outfb_realization(g.rebuilt(value=value), maps, grouping="support")
    assert getattr(report, field) > 0.5 * bump * 1e-3, report   # seen, whatever gain the error flows through
    # the clean graph stays far below what the wrong gain shows
    clean = check_outfb_realization(g, maps, grouping="support")
    assert getattr(report, field) > 1e3 * max(getattr(clean, field), 1e-300)


def test_auto_groups_only_above_the_threshold_and_needs_fewer_columns(compiled, monkeypatch):
    import mesocircuit.analysis.outfb as outfb

    maps, c = compiled
    seen = []
    real = outfb.run_outfb

    def spy(graph, w_at, v_at, steps, batch, low=None):
        seen.append(batch)
        return real(graph, w_at, v_at, steps, batch, low=low)

    monkeypatch.setattr(outfb, "run_outfb", spy)
    check_outfb_realization(c.graph, maps, grouping="none")
    alone = sum(seen)
    seen.clear()
    check_outfb_realization(c.graph, maps, grouping="support")
    assert alone == maps.plant.n_states + maps.measurement.n_sensors
    assert sum(seen) < alone / 3   # 64 states + 32 sensors in a handful of superposed columns
