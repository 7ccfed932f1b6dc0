"""`compile --feedback output` writes --maps (R, N, M, L and the measurement, the keys documented in
pipeline.OUTFB_MAPS_KEYS), --graph-json (re-read by `check` and `view`), --html and --equations, as a user
asks for them; `view --feedback output` draws the same circuit."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.cli import main
from mesocircuit.realizations.output_feedback import OUTFB_MAPS_KEYS

SPEC = Path(__file__).resolve().parents[2] / "mesocircuit" / "examples" / "paper_ring.toml"
EVEN = [str(SPEC), "--feedback", "output", "--sensed", "even", "--locality", "3", "--horizon", "10", "--quiet"]


def _embedded(page: str) -> dict:
    out = {}
    for name in ("mc-data", "mc-detail"):
        m = re.search(rf'<script id="{name}" type="application/json">(.*?)</script>', page, re.S)
        assert m, f"the page embeds #{name}"
        out[name] = json.loads(m.group(1))
    return out


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("outfb")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["compile", *EVEN, "--json", str(out / "r.json"), "--maps", str(out / "m.npz"),
                   "--graph-json", str(out / "g.json"), "--html", str(out / "p.html"), "--equations", "--node", "2"])
    return rc, out, buf.getvalue(), json.loads((out / "r.json").read_text())


def test_maps_file_holds_the_four_maps_that_satisfy_section_9(written):
    rc, out, _, report = written
    assert rc == 0
    with np.load(out / "m.npz") as f:
        assert sorted(f.files) == sorted(OUTFB_MAPS_KEYS)
        R, N, M, L, C = (f[k] for k in ("R", "N", "M", "L", "C"))
        assert list(f["sensor_node"]) == report["measurement"]["sensed_nodes"] == [0, 2, 4, 6]
        assert float(f["h2_cost"]) == report["cost"]["h2"] and float(f["sigma_v"]) == 0.1
        k = f["k"]
    from mesocircuit.spec import load_spec

    plant = load_spec(SPEC).plant
    A, B = plant.A.toarray(), plant.B.toarray()
    T = report["problem"]["horizon"]
    assert list(k) == list(range(T + 1)) and R.shape == (T + 1, 8, 8) and L.shape == (T + 1, 4, 4)
    scale = max(np.abs(x).max() for x in (R, N, M, L))
    tol = 1e-8 * scale
    assert np.abs(R[1] - np.eye(8)).max() <= tol and np.abs(R[0]).max() == 0 and np.abs(N[0]).max() == 0
    assert np.abs(N[1] - B @ L[0]).max() <= tol and np.abs(M[1] - L[0] @ C).max() <= tol
    for j in range(1, T):       # the column and row equations of section 9
        assert np.abs(R[j + 1] - (A @ R[j] + B @ M[j])).max() <= tol
        assert np.abs(N[j + 1] - (A @ N[j] + B @ L[j])).max() <= tol
        assert np.abs(R[j + 1] - (R[j] @ A + N[j] @ C)).max() <= tol
        assert np.abs(M[j + 1] - (M[j] @ A + L[j] @ C)).max() <= tol


def test_equations_of_the_node_are_printed_after_the_report(written):
    _, _, stdout, _ = written
    eq = stdout[stdout.index("# node 2"):]
    lines = eq.splitlines()
    assert "output feedback" in lines[0]
    assert lines[1] == "y_1(t) = x_2(t) + v_1(t)"
    assert lines[2].startswith("beta_2(t) = ") and lines[3].startswith("u_1(t) = ")
    assert "y_1(t)" in lines[3]                   # L(0): u(t) reads y(t)


def test_graph_json_is_checked_and_viewed_as_output_feedback(written, tmp_path, capsys):
    _, out, _, report = written
    capsys.readouterr()
    assert main(["check", str(out / "g.json"), "--json", str(tmp_path / "c.json")]) == 0
    text = capsys.readouterr().out
    realized = report["pathways"]["realized"]
    assert f"sensor sharing {realized['sensor_sharing']} (realized)" in text
    checked = json.loads((tmp_path / "c.json").read_text())
    assert checked["pathways"]["realized"] == realized and checked["memory"] == report["memory"]
    assert checked["health"]["spectral_radius"] == pytest.approx(report["health"]["spectral_radius"], rel=1e-12)
    assert checked["cost"] is None and checked["pathways"]["allowed"] is None   # they need the maps
    assert main(["view", str(out / "g.json"), "--out", str(tmp_path / "g.html")]) == 0
    from_file = _embedded((tmp_path / "g.html").read_text())
    from_compile = _embedded((out / "p.html").read_text())
    assert from_file["mc-detail"] == from_compile["mc-detail"]        # every gain and memory patch
    for key in ("nodes", "links", "edge_classes", "sensor_node", "state_node", "method"):
        assert from_file["mc-data"][key] == from_compile["mc-data"][key], key


def test_view_with_feedback_output_draws_the_compiled_circuit(written, tmp_path):
    _, out, _, report = written
    assert main(["view", *EVEN, "--out", str(tmp_path / "v.html")]) == 0
    page = _embedded((tmp_path / "v.html").read_text())
    compiled = _embedded((out / "p.html").read_text())
    assert page["mc-detail"] == compiled["mc-detail"]
    assert page["mc-data"]["links"] == compiled["mc-data"]["links"]
    assert page["mc-data"]["report"]["pathways"] == report["pathways"]
    assert page["mc-data"]["method"] == "sls-output-feedback"


def test_an_output_feedback_output_beside_an_input_is_refused_before_any_work(tmp_path, capsys):
    rc = main(["compile", *EVEN, "--maps", str(SPEC)])
    assert rc == 2 and "(--maps): it is the run's input spec" in capsys.readouterr().err
