"""Issue 29 section 2, "refuse before building": the size guard of a built-in network (ring, chain, grid)
needs only its sizes and the problem, so a problem too large is refused before the plant is built (a
1000 x 1000 grid was refused after 97 s and 1.8 GB); a sweep counts its points before building any of them
and refuses more than MAX_SWEEP_POINTS unless asked (--max-points; 2000 x 2 = 4000 points ran silently)."""

from __future__ import annotations

import pytest

from mesocircuit.cli import main
from mesocircuit.realizations.size import estimate_size
from mesocircuit.synthesis import SynthesisProblem, chain, grid, ring


def _no_build(*args, **kwargs):
    raise AssertionError("the plant was built before the size guard refused the problem")


@pytest.mark.parametrize("argv", [["--plant", "grid", "--rows", "1000"],
                                  ["--plant", "grid", "--rows", "1000", "--locality", "2", "--comm-speed", "1"],
                                  ["--plant", "ring", "--nodes", "1000000", "--locality", "30"]])
def test_a_big_built_in_network_is_refused_before_it_is_built(capsys, monkeypatch, argv):
    import mesocircuit.spec.plants as plants

    monkeypatch.setitem(plants.BUILDERS, "grid", _no_build)
    monkeypatch.setitem(plants.BUILDERS, "ring", _no_build)
    code = main(["compile", *argv, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, (code, err)
    assert "too large" in err and ("locality" in err or "split the network" in err), err


@pytest.mark.parametrize("kind, values, plant", [("ring", {"nodes": 11}, ring(11)), ("chain", {"nodes": 9}, chain(9)),
                                                 ("grid", {"rows": 5, "cols": 7}, grid(5, 7)),
                                                 ("grid", {"rows": 6, "cols": None}, grid(6))])
@pytest.mark.parametrize("problem", [SynthesisProblem(horizon=20, locality=2, comm_speed=1),
                                     SynthesisProblem(horizon=10),
                                     SynthesisProblem(horizon=15, locality=3, comm_speed=0.5, act_delay=2)])
def test_the_estimate_from_sizes_is_the_estimate_of_the_built_plant(kind, values, plant, problem):
    from mesocircuit.realizations.size import check_size_before_building

    assert check_size_before_building(kind, dict(values, actuated="even"), problem, limit=2**62) == \
        estimate_size(plant, problem)


def _sweep(capsys, *argv):
    code = main(["sweep", "paper_ring", "--quiet", *argv])
    return code, capsys.readouterr()


def test_a_sweep_beyond_the_cap_is_refused_before_any_point(capsys, monkeypatch):
    import mesocircuit.experiments.sweeps as sweeps

    monkeypatch.setattr(sweeps, "_point_spec", _no_build)
    seeds = ",".join(str(i) for i in range(2000))
    code, out = _sweep(capsys, "--vary", f"seed={seeds}", "--vary", "fir=true,false")
    err = out.err.strip()
    assert code == 2 and len(err.splitlines()) == 1, (code, err)
    for word in ("4,000 points (2000 x 2)", "1,000", "--max-points 4000"):
        assert word in err, (word, err)


def test_max_points_lowers_or_raises_the_cap(capsys):
    code, out = _sweep(capsys, "--vary", "horizon=10,12,14", "--max-points", "2")
    assert code == 2 and "3 points" in out.err and "--max-points 3" in out.err, out.err
    code, out = _sweep(capsys, "--vary", "horizon=10,12", "--max-points", "2")
    assert code == 0 and "2 points" in out.out, out
