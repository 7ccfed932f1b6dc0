"""The IOP synthesis (parametrization "iop", synthesis/outfb/iop.py) against the peer: SLSpy's own `IOP` with
`IOP_Obj_H2` (and `IOP_Cons_Sparse` for a locality) on stable chains and rings built by our generators
(benchmarks/store_slspy_iop.py, run live from the snapshot, or the numbers it stored in tests/data): the same
optimal objective and the same Y(k) to 1e-8. And what the IOP refuses: an unstable plant, named by its
spectral radius with the remedy."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis.outfb.iop import synthesize_iop
from mesocircuit.synthesis.outfb import measurement

ROOT = Path(__file__).resolve().parents[2]
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
STORED = ROOT / "tests" / "data" / "slspy_iop_example.npz"
sys.path.insert(0, str(ROOT / "benchmarks"))
from store_slspy_iop import CASES, case_plant  # noqa: E402


def _assert_equals_slspy(stored_path: Path) -> None:
    stored = np.load(stored_path)
    for i, case in enumerate(CASES):
        plant, meas = case_plant(case)
        assert np.array_equal(plant.A.toarray(), stored[f"A{i}"]) and np.array_equal(meas.C.toarray(), stored[f"C{i}"])
        locality = None if case[8] < 0 else case[8]
        ours = synthesize_iop(plant, mc.SynthesisProblem(horizon=case[6], input_weight=1.0, locality=locality), meas,
                              taps=case[7])
        Y = np.stack([y.toarray() for y in ours.Y])
        assert np.abs(Y).max() > 0.05                       # a controller, not K = 0
        assert ours.h2_cost == pytest.approx(float(stored[f"objective{i}"]), rel=1e-8, abs=1e-8)
        assert np.abs(Y - stored[f"Y{i}"]).max() <= 1e-8
        assert ours.residual <= 1e-10


@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_iop_equals_slspy_live(tmp_path):
    """SLSpy's own code, run now from the snapshot (about 2 s), against synthesize_iop."""
    pytest.importorskip("cvxpy")
    out = tmp_path / "slspy_iop.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_iop.py"), "--slspy", str(SLSPY),
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert len(json.loads(done.stdout.strip().splitlines()[-1])["objective"]) == len(CASES)
    _assert_equals_slspy(out)


def test_iop_equals_the_stored_slspy_numbers():
    """The twin for a clone without the snapshot: the plants and SLSpy's numbers stored by the same script."""
    _assert_equals_slspy(STORED)


def test_an_unstable_plant_is_refused_with_its_radius_and_the_remedy():
    plant = mc.chain(5, spectral_radius=1.3)
    with pytest.raises(InputError) as info:
        synthesize_iop(plant, mc.SynthesisProblem(horizon=6), measurement(plant, "all"))
    text = str(info.value)
    assert "open-loop stable" in text and "1.3" in text and 'parametrization "sls"' in text


def test_the_maps_meet_the_achievability_equations():
    """[I, -G][X W; Y Z] = [I, 0] and [X W; Y Z][-G; I] = [0; I] on the truncated plant, tap by tap."""
    from mesocircuit.synthesis.outfb.iop import iop_plant_taps

    plant = mc.ring(5, spectral_radius=0.7, actuated="all")
    meas = measurement(plant, "even", sigma_v=0.1)
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=10, input_weight=1.0), meas, taps=3)
    G = iop_plant_taps(plant, meas, maps.taps)
    X, W, Y, Z = ([x.toarray() for x in f] for f in (maps.X, maps.W, maps.Y, maps.Z))

    def conv(F, H, t):
        return sum(F[s] @ H[t - s] for s in range(len(F)) if 0 <= t - s < len(H))

    p, m = X[0].shape[0], Z[0].shape[0]
    for t in range(maps.horizon + len(G)):
        pick = (lambda F: F[t] if t < len(F) else 0 * F[0])
        assert np.abs(pick(X) - conv(G, Y, t) - np.eye(p) * (t == 0)).max() < 1e-10
        assert np.abs(pick(W) - conv(G, Z, t)).max() < 1e-10
        assert np.abs(pick(W) - conv(X, G, t)).max() < 1e-10
        assert np.abs(pick(Z) - conv(Y, G, t) - np.eye(m) * (t == 0)).max() < 1e-10
