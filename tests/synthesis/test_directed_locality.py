"""synthesis.locality_graph (issue 29): "directed" counts hops along the plant's couplings j -> i (A[i, j] != 0),
as SLSpy's d-localization does; "undirected" (the default) counts them on the topology. On a directed chain
SLSpy is infeasible where the undirected design uses upstream responses; the directed one equals SLSpy's
cost and verdict (live from the snapshot, or the numbers benchmarks/store_slspy_directed.py stored). Every
support (state feedback, M-Design, output feedback, approximate localization, RFD) and every link of the
compiled graph follows the couplings' direction."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit import plant_from_matrices
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.graph import BlockKind
from mesocircuit.graph.export_json import read_graph_json
from mesocircuit.synthesis import RunSettings, SynthesisProblem, synthesize

ROOT = Path(__file__).resolve().parents[2]
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
STORED = ROOT / "tests" / "data" / "slspy_directed_chain.npz"
SCRIPT = ROOT / "benchmarks" / "store_slspy_directed.py"


def directed_chain(nodes: int = 6, actuated=None):
    """A = 0.9 I + 0.6 (subdiagonal), node j drives node j + 1 only (benchmarks/store_slspy_directed.py)."""
    actuated = list(range(nodes)) if actuated is None else list(actuated)
    A = 0.9 * np.eye(nodes) + 0.6 * np.eye(nodes, k=-1)
    B = np.zeros((nodes, len(actuated)))
    B[actuated, np.arange(len(actuated))] = 1.0
    return plant_from_matrices(A, B, actuator_node=actuated, name="directed chain")


def _problem(graph, locality, horizon=10, **extra):
    settings = dict(locality=locality, comm_speed=1, horizon=horizon, fir=True, input_weight=1.0, locality_graph=graph)
    return SynthesisProblem(**{**settings, **extra})


def _ours(case: str, locality: int, graph: str, horizon: int):
    plant = directed_chain(actuated=None if case == "all" else range(0, 6, 2))
    try:
        return synthesize(plant, _problem(graph, locality, horizon), RunSettings(lqr_reference=False))
    except InfeasibleError:
        return None


def _assert_equals_slspy(stored_path: Path) -> None:
    stored = np.load(stored_path)
    horizon = int(stored["horizon"])
    for case, d, status, cost in zip(stored["case"], stored["slspy_d"], stored["status"], stored["cost"]):
        locality = int(d) - 1                                # SLSpy writes d + 1 (DESIGN.md section 3)
        directed, undirected = (_ours(str(case), locality, g, horizon) for g in ("directed", "undirected"))
        if str(status) == "optimal":
            assert directed is not None and directed.h2_cost == pytest.approx(float(cost), rel=1e-7)
            # the undirected support admits upstream responses: a lower cost than SLSpy's optimum
            assert undirected is not None and undirected.h2_cost < float(cost) * (1 - 1e-4)
        else:
            assert directed is None, f"{case} d = {d}: SLSpy is {status}, our directed design is not"
    # the case: SLSpy infeasible where the undirected design returns one using upstream responses
    infeasible = [(str(c), int(d) - 1) for c, d, s in zip(stored["case"], stored["slspy_d"], stored["status"])
                  if str(s) != "optimal"]
    assert any(_ours(c, loc, "undirected", horizon) is not None for c, loc in infeasible)


@pytest.mark.slow
@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_directed_locality_equals_slspy_run_live(tmp_path):
    pytest.importorskip("cvxpy")
    out = tmp_path / "slspy.npz"
    done = subprocess.run([sys.executable, str(SCRIPT), "--slspy", str(SLSPY), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_equals_slspy(out)


def test_directed_locality_equals_the_stored_slspy_numbers():
    """The twin for a clone without the snapshot: SLSpy's costs and verdicts stored in tests/data."""
    _assert_equals_slspy(STORED)


def _upstream(mat) -> float:
    """Largest entry [i, j] with i < j: a response (or action) upstream of the disturbance's node."""
    dense = mat.toarray()
    rows, cols = np.nonzero(dense)
    return float(np.abs(dense[rows, cols][rows < cols]).max(initial=0.0))


@pytest.mark.parametrize("extra", [
    pytest.param({}, id="sls"),
    pytest.param({"method": "mdesign"}, id="mdesign"),
    pytest.param({"fir": False, "approx_locality": 100.0, "locality": 1}, id="approx-localization"),
    pytest.param({"rfd": 0.1}, id="rfd"),
    pytest.param({"comm_speed": 2, "act_delay": 1, "horizon": 12}, id="delays"),
])
def test_every_state_feedback_support_and_link_follows_the_couplings(extra):
    plant = directed_chain()
    problem = _problem("directed", extra.pop("locality", 2), horizon=extra.pop("horizon", 10), **extra)
    maps = synthesize(plant, problem, RunSettings(lqr_reference=False))
    assert max(_upstream(r) for r in maps.R) == 0 and max(_upstream(m) for m in maps.M) == 0
    undirected = synthesize(plant, problem.replace(locality_graph="undirected"), RunSettings(lqr_reference=False))
    assert max(_upstream(r) for r in undirected.R) > 1e-3          # the default does use upstream responses
    graph = compile_maps(maps).graph
    links = np.flatnonzero(graph.kind == BlockKind.LINK)
    source_node = plant.state_node[graph.source[links]]
    assert links.size and np.all(source_node < graph.node[links])    # every link runs downstream, j -> j + 1..
    assert graph.provenance.locality_graph == "directed"


def test_output_feedback_supports_follow_the_couplings():
    from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

    plant = directed_chain()
    problem = _problem("directed", 2, fir=False)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.1))
    for family in (maps.R, maps.N, maps.M, maps.L):
        assert max(_upstream(x) for x in family) == 0
    default = synthesize_output_feedback(plant, problem.replace(locality_graph="undirected"),
                                         measurement(plant, "all", sigma_v=0.1))
    assert max(_upstream(x) for x in default.N) > 1e-6


def test_a_bad_locality_graph_is_refused_everywhere(tmp_path, capsys):
    from mesocircuit.cli import main
    from mesocircuit.spec import parse_spec

    with pytest.raises(InputError, match="undirected.*directed"):
        SynthesisProblem(locality_graph="sideways")
    spec = tmp_path / "s.toml"
    spec.write_text('[plant]\nkind = "ring"\n[synthesis]\nlocality = 2\nlocality_graph = "sideways"\n')
    with pytest.raises(InputError, match="synthesis.locality_graph"):
        parse_spec(spec.read_text())
    assert main(["compile", "--plant", "ring", "--locality-graph", "upward"]) == 2
    assert "locality_graph" in capsys.readouterr().err


def test_the_report_and_the_graph_file_record_it(tmp_path):
    path = tmp_path / "chain.npz"
    plant = directed_chain()
    np.savez(path, A=plant.A.toarray(), B=plant.B.toarray())
    report, graph = tmp_path / "r.json", tmp_path / "g.json"
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "compile", "--quiet", "--plant", "matrices",
                           "--matrices", str(path), "--locality", "1", "--comm-speed", "1", "--fir", "--horizon",
                           "10", "--input-weight", "1", "--locality-graph", "directed", "--json", str(report),
                           "--graph-json", str(graph)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "d = 1 (directed)" in done.stdout
    data = json.loads(report.read_text())
    assert data["problem"]["locality_graph"] == "directed"
    assert data["cost"]["h2"] == pytest.approx(float(np.load(STORED)["cost"][0]), rel=1e-7)
    assert read_graph_json(graph).provenance.locality_graph == "directed"


@pytest.mark.parametrize("name", ["slspy_approx_localized_example", "slspy_objectives",
                                  "slspy_output_feedback_example", "slspy_rfd_example"])
def test_the_other_peer_comparisons_hold_for_both_settings(name):
    # the scope of every other "equal to SLSpy" claim: those plants' couplings are symmetric, so the directed
    # hops equal the undirected ones and the claims hold for either locality_graph; only a plant whose pattern
    # is not symmetric (the directed chain above) tells the two apart
    from mesocircuit.synthesis.hops import hop_table, locality_hops

    stored = np.load(ROOT / "tests" / "data" / f"{name}.npz")
    A = stored["A"]
    plant = plant_from_matrices(A, stored["B"])
    assert np.array_equal(np.abs(A) > 0, (np.abs(A) > 0).T)
    assert (locality_hops(plant, True, None) != hop_table(plant.topology, None)).nnz == 0


def test_without_any_hop_bound_the_graph_changes_nothing():
    # no locality and instantaneous communication bound no hop: upstream responses stay allowed (SLSpy without
    # a d-localized constraint), so both settings give the same optimum
    plant = directed_chain()
    problem = SynthesisProblem(horizon=10, fir=True, input_weight=1.0, locality_graph="directed")
    directed = synthesize(plant, problem, RunSettings(lqr_reference=False))
    undirected = synthesize(plant, problem.replace(locality_graph="undirected"), RunSettings(lqr_reference=False))
    assert directed.h2_cost == pytest.approx(undirected.h2_cost, rel=1e-12)
