"""The CLI under malformed specs, flags and output paths, run in-process (`main([...])` returns the
exit code) and a few times as a subprocess: bad input exits 2 with one short message on stderr that
names the offending key or flag, no traceback, and nothing at all written to the output paths (not
even a temporary file)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mesocircuit.cli import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "paper_ring.toml"
SMALL = '[plant]\nkind = "ring"\nnodes = 8\n[synthesis]\nhorizon = 5\nlocality = 2\ncomm_speed = 1\n'


@pytest.fixture
def out(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    return folder


def _outputs(folder: Path) -> list[str]:
    return ["--json", str(folder / "r.json"), "--dot", str(folder / "r.dot"), "--maps", str(folder / "m.npz"),
            "--graph-json", str(folder / "g.json")]


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def run_cli(capsys, argv):
    code = main(list(map(str, argv)))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_bad_input(code, err, names, folder=None):
    """Exit 2, a short message naming one of `names`, no traceback, no files."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert 1 <= len(lines) <= 4, err           # argparse adds its usage line(s) before the message
    assert lines[-1].startswith("mesocircuit: error:"), err
    assert any(name in err for name in names), (names, err)
    if folder is not None:
        assert _files(folder) == [], _files(folder)


def _spec(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ malformed specs

BAD_SPECS = {
    "syntax": ('[plant\nkind = "ring"\n', ["line 1"]),
    "wrong type": (SMALL.replace("horizon = 5", 'horizon = "five"'), ["synthesis.horizon"]),
    "float horizon": (SMALL.replace("horizon = 5", "horizon = 5.0"), ["synthesis.horizon"]),
    "bool locality": (SMALL.replace("locality = 2", "locality = true"), ["synthesis.locality"]),
    "unknown key": (SMALL + "colour = 3\n", ["synthesis.colour"]),
    "unknown table": (SMALL + "[graphics]\nx = 1\n", ["graphics"]),
    "huge nodes": (SMALL.replace("nodes = 8", "nodes = 1000000000"), ["plant.nodes"]),
    "negative nodes": (SMALL.replace("nodes = 8", "nodes = -4"), ["plant.nodes"]),
    "nan radius": (SMALL.replace("nodes = 8", "nodes = 8\nspectral_radius = nan"), ["plant.spectral_radius"]),
    "negative horizon": (SMALL.replace("horizon = 5", "horizon = -3"), ["synthesis.horizon"]),
    "zero comm speed": (SMALL.replace("comm_speed = 1", "comm_speed = 0"), ["synthesis.comm_speed"]),
    "nan comm speed": (SMALL.replace("comm_speed = 1", "comm_speed = nan"), ["synthesis.comm_speed"]),
    "actuated out of range": (SMALL.replace("nodes = 8", "nodes = 8\nactuated = [99]"), ["plant.actuated"]),
    "actuated word": (SMALL.replace("nodes = 8", 'nodes = 8\nactuated = "x"'), ["plant.actuated"]),
    "zero input weight": (SMALL + "input_weight = 0\n", ["synthesis.input_weight"]),
    "nan tol": (SMALL + "[compile]\ntol = nan\n", ["compile.tol"]),
    "output not a string": (SMALL + "[output]\njson = 5\n", ["output.json"]),
    "no plant": ("[synthesis]\nhorizon = 5\n", ["plant"]),
    "binary": (None, ["UTF-8"]),
}


@pytest.mark.parametrize("name", sorted(BAD_SPECS))
def test_malformed_spec_exits_2_naming_the_key(name, tmp_path, out, capsys):
    text, names = BAD_SPECS[name]
    path = tmp_path / "spec.toml"
    if text is None:
        path.write_bytes(b"\xff\xfe[plant]\x00")
    else:
        path.write_text(text)
    code, stdout, err = run_cli(capsys, ["compile", path, "--quiet", *_outputs(out)])
    assert_bad_input(code, err, names, out)


def test_missing_spec_file(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", tmp_path / "nope.toml", *_outputs(out)])
    assert_bad_input(code, err, ["nope.toml"], out)


def test_spec_that_is_a_folder(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", tmp_path, *_outputs(out)])
    assert_bad_input(code, err, [str(tmp_path)], out)


# ------------------------------------------------------------------ malformed flags

BAD_FLAGS = {
    "--nodes 0": (["--nodes", "0"], ["plant.nodes"]),
    "--nodes x": (["--nodes", "x"], ["--nodes"]),
    "--nodes huge": (["--nodes", str(10**9)], ["plant.nodes"]),
    "--horizon -3": (["--horizon", "-3"], ["synthesis.horizon"]),
    "--horizon 1.5": (["--horizon", "1.5"], ["--horizon"]),
    "--comm-speed 0": (["--comm-speed", "0"], ["synthesis.comm_speed"]),
    "--comm-speed -1": (["--comm-speed", "-1"], ["synthesis.comm_speed"]),
    "--comm-speed x": (["--comm-speed", "x"], ["--comm-speed"]),
    "--actuated 99": (["--actuated", "99"], ["plant.actuated"]),
    "--actuated x": (["--actuated", "x"], ["--actuated"]),
    "--actuated 1,1": (["--actuated", "1,1"], ["plant.actuated"]),
    "--actuated empty": (["--actuated", ""], ["plant.actuated"]),
    "--locality -1": (["--locality", "-1"], ["synthesis.locality"]),
    "--locality x": (["--locality", "x"], ["--locality"]),
    "--locality 1.5": (["--locality", "1.5"], ["synthesis.locality"]),
    "--act-delay -1": (["--act-delay", "-1"], ["synthesis.act_delay"]),
    "--spectral-radius nan": (["--spectral-radius", "nan"], ["plant.spectral_radius"]),
    "--input-weight 0": (["--input-weight", "0"], ["synthesis.input_weight"]),
    "--state-weight -1": (["--state-weight", "-1"], ["synthesis.state_weight"]),
    "--tol 2": (["--tol", "2"], ["compile.tol"]),
    "--jobs 0": (["--jobs", "0"], ["synthesis.n_jobs"]),
    "--method pid": (["--method", "pid"], ["--method"]),
    "--plant graph": (["--plant", "graph"], ["--plant"]),
    "--rows on a ring": (["--rows", "3"], ["plant.rows"]),
    "--plant grid without rows": (["--plant", "grid"], ["plant.rows"]),
    "--scheduler foo": (["--scheduler", "foo"], ["synthesis.scheduler"]),
    "unknown flag": (["--colour", "red"], ["--colour"]),
    "--horizon huge": (["--horizon", str(10**9)], ["horizon"]),
    "--node 99": (["--node", "99"], ["--node"]),
}


@pytest.mark.parametrize("name", sorted(BAD_FLAGS))
def test_malformed_flag_exits_2_naming_it(name, out, capsys):
    flags, names = BAD_FLAGS[name]
    base = ["--plant", "ring", "--horizon", "5", "--locality", "2", "--quiet"]
    code, _, err = run_cli(capsys, ["compile", *base, *flags, *_outputs(out)])
    assert_bad_input(code, err, names, out)


@pytest.mark.parametrize("name", sorted(BAD_FLAGS)[:8])
def test_malformed_flag_over_a_spec_file(name, tmp_path, out, capsys):
    flags, names = BAD_FLAGS[name]
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", *flags, *_outputs(out)])
    assert_bad_input(code, err, names, out)


# integers beyond 64 bits: refused naming the key, except where noted (then the CLI still answers in one
# line, but with exit 1, "internal error")
BEYOND_64_BITS = {
    "act_delay": (SMALL + "act_delay = %d\n" % 10**400, "synthesis/problem.py support_radius: float(k - a)"),
    "locality": (SMALL.replace("locality = 2", "locality = %d" % 10**400), "problem.py support_radius: float(d)"),
    "spectral_radius": (SMALL.replace("nodes = 8", "nodes = 8\nspectral_radius = %d" % 10**400),
                        "plant.py _check_radius: float()"),
}


@pytest.mark.parametrize("key", sorted(BEYOND_64_BITS))
def test_integers_beyond_64_bits_exit_2(key, tmp_path, out, capsys):
    text, _ = BEYOND_64_BITS[key]
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, text), "--quiet", *_outputs(out)])
    assert_bad_input(code, err, [key], out)


@pytest.mark.parametrize("key", sorted(BEYOND_64_BITS))
def test_integers_beyond_64_bits_still_give_one_line_and_no_files(key, tmp_path, out, capsys):
    text, _ = BEYOND_64_BITS[key]
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, text), "--quiet", *_outputs(out)])
    assert code in (1, 2) and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and err.startswith("mesocircuit: ")
    assert _files(out) == []


def test_huge_actuated_flag_exits_2(out, capsys):
    code, _, err = run_cli(capsys, ["compile", "--plant", "ring", "--actuated", str(10**400), "--quiet",
                                    *_outputs(out)])
    assert_bad_input(code, err, ["actuated"], out)


# ------------------------------------------------------------------ output paths

def test_output_path_with_a_nul_byte(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL + '[output]\njson = "a\\u0000b"\n'),
                                    "--quiet", "--dot", out / "r.dot"])
    assert_bad_input(code, err, ["output.json", "NUL"], out)


def test_output_path_that_is_a_folder(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--dot", out / "r.dot",
                                    "--json", out])
    assert_bad_input(code, err, ["--json"], out)


def test_output_folder_missing(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--dot", out / "r.dot",
                                    "--maps", out / "sub" / "m.npz"])
    assert_bad_input(code, err, ["--maps"], out)


def test_two_outputs_on_one_path(tmp_path, out, capsys):
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--json", out / "r",
                                    "--dot", out / "r"])
    assert_bad_input(code, err, ["--json", "--dot"], out)


def test_an_unwritable_second_output_leaves_the_first_unwritten(tmp_path, out, capsys):
    # /proc accepts no new files even for root; the failure comes only when writing, after the run
    if not Path("/proc/self").exists():
        pytest.skip("needs /proc")
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--json", out / "r.json",
                                    "--dot", "/proc/mesocircuit-test.dot"])
    assert_bad_input(code, err, ["/proc/mesocircuit-test.dot"], out)


def test_an_existing_output_is_replaced_whole(tmp_path, out, capsys):
    target = out / "r.json"
    target.write_text("old")
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--json", target])
    assert code == 0, err
    assert json.loads(target.read_text())["schema"] == "mesocircuit.report/1"
    assert _files(out) == ["r.json"]


# ------------------------------------------------------------------ the check command

def test_check_rejects_malformed_graph_files(tmp_path, out, capsys):
    good = tmp_path / "g.json"
    code, _, err = run_cli(capsys, ["compile", _spec(tmp_path, SMALL), "--quiet", "--graph-json", good])
    assert code == 0, err
    doc = json.loads(good.read_text())
    text = good.read_text()
    variants = {"garbage": ("not json", "garbage.json"), "list": ("[1, 2]", "schema"),
                "truncated": (text[: len(text) // 2], "truncated.json")}
    for key, value in (("n_states", 10**30), ("method", "foo"), ("state_node", [0])):
        edited = json.loads(text)
        edited["meta"][key] = value
        variants[f"meta.{key}"] = (json.dumps(edited), f"meta.{key}")
    edited = json.loads(text)
    edited["blocks"]["node"] = [99] * len(edited["blocks"]["node"])
    variants["blocks.node"] = (json.dumps(edited), "blocks.node")
    edited = json.loads(text)
    edited["edges"]["src"][0] = edited["blocks"]["count"]
    variants["edges.src"] = (json.dumps(edited), "edge 0, field 'src'")
    for name, (body, names) in variants.items():
        path = tmp_path / f"{name}.json"
        path.write_text(body)
        code, _, err = run_cli(capsys, ["check", path, "--json", out / "c.json"])
        assert_bad_input(code, err, [names], out)


# ------------------------------------------------------------------ as a user runs it

def _subprocess(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize("args,names", [
    (["compile", "--plant", "ring", "--nodes", "0"], ["plant.nodes"]),
    (["compile", "--plant", "ring", "--actuated", "x"], ["--actuated"]),
    (["compile", "--plant", "ring", "--horizon", "x"], ["--horizon"]),
])
def test_subprocess_bad_input_prints_no_traceback(args, names, out):
    proc = _subprocess(*args, "--quiet", *_outputs(out))
    assert_bad_input(proc.returncode, proc.stderr, names, out)


def test_subprocess_malformed_spec_and_output_path(tmp_path, out):
    proc = _subprocess("compile", _spec(tmp_path, SMALL.replace("nodes = 8", "nodes = 8.5")), *_outputs(out))
    assert_bad_input(proc.returncode, proc.stderr, ["plant.nodes"], out)
    proc = _subprocess("compile", _spec(tmp_path, SMALL), "--json", out)
    assert_bad_input(proc.returncode, proc.stderr, ["--json"], out)


def test_subprocess_internal_error_is_one_line(tmp_path, out):
    text = BEYOND_64_BITS["spectral_radius"][0]
    proc = _subprocess("compile", _spec(tmp_path, text), *_outputs(out))
    assert proc.returncode in (1, 2) and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert _files(out) == []


# ------------------------------------------------------------------ random flag combinations

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_FLAG_VALUES = {
    "--plant": ["ring", "chain", "grid", "graph", "x"],
    "--nodes": ["0", "2", "3", "8", "x", "-1", "1e3", str(10**9)],
    "--rows": ["0", "2", "3", "x"],
    "--cols": ["1", "3", "-2"],
    "--spectral-radius": ["0", "0.5", "1.8", "nan", "inf", "-1", "x"],
    "--actuated": ["all", "even", "odd", "0", "0,2", "99", "x", "", "1,1", "-1"],
    "--method": ["sls", "mdesign", "lqr", "pid"],
    "--locality": ["0", "1", "2", "none", "-1", "1.5", "x", "nan"],
    "--comm-speed": ["0", "0.5", "1", "2", "inf", "-1", "x", "nan"],
    "--act-delay": ["0", "1", "-1", "x"],
    "--horizon": ["-3", "0", "1", "3", "6", "x", str(10**9)],
    "--input-weight": ["1e-6", "1", "0", "-1", "nan"],
    "--state-weight": ["1", "0", "-1", "inf"],
    "--tol": ["0", "1e-10", "0.5", "1", "-1", "nan"],
    "--jobs": ["1", "0", "x"],
    "--solver": ["auto", "columnwise", "magic"],
}
_SWITCHES = ["--fir", "--no-fir", "--causal", "--no-causal"]


@st.composite
def flag_lists(draw):
    flags = []
    for flag in draw(st.lists(st.sampled_from(sorted(_FLAG_VALUES)), unique=True, max_size=6)):
        flags += [flag, draw(st.sampled_from(_FLAG_VALUES[flag]))]
    flags += draw(st.lists(st.sampled_from(_SWITCHES), unique=True, max_size=2))
    return flags


@settings(max_examples=80, database=None, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(flags=flag_lists())
def test_random_flag_combinations(flags, tmp_path_factory, capsys):
    folder = tmp_path_factory.mktemp("flags")
    # small defaults keep every accepted combination quick; the drawn flags come after and win
    argv = ["compile", "--quiet", "--plant", "ring", "--nodes", "6", "--horizon", "4", "--locality", "1", *flags,
            *_outputs(folder)]
    code, stdout, err = run_cli(capsys, argv)
    assert "Traceback" not in err
    assert code in (0, 2, 3, 4, 5), (code, err)
    if code == 0:
        assert set(_files(folder)) == {"r.json", "r.dot", "m.npz", "g.json"}
    elif code in (2, 3, 5):
        assert _files(folder) == [], (flags, _files(folder))
        assert err.startswith("mesocircuit: error:"), err


@pytest.mark.parametrize("radius", ["0", "0.5"])
def test_zero_state_weight_reports_no_normalized_cost(radius, out, capsys):
    code, _, err = run_cli(capsys, ["compile", "--quiet", "--plant", "ring", "--nodes", "6", "--horizon", "4",
                                    "--locality", "2", "--state-weight", "0", "--spectral-radius", radius,
                                    "--json", out / "r.json"])
    assert code == 0, err
    normalized = json.loads((out / "r.json").read_text())["cost"]["normalized"]
    assert normalized is None or normalized >= 0
