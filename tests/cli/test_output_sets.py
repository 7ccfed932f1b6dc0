"""A run's set of outputs under attack and under SIGKILL: a spec's [output] never leaves the spec's real
folder (a symbolic link on the way included, also when one appears between the check and the move), a
set killed at any point of its commit appears whole or not at all once the next write into its folders
has run, and recovery removes only files a journal proves this tool made."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mesocircuit.io import atomic as atomic_io
from mesocircuit.io import sweeper
from mesocircuit.io.temp_files import TEMP_TAG, host_tag
from mesocircuit.io.atomic import atomic_write_all
from mesocircuit.io.sweeper import remove_stale_temps
from mesocircuit.cli import main
from mesocircuit.core.errors import InputError

SMALL = """\
[plant]
kind = "ring"
nodes = 6

[synthesis]
horizon = 8
locality = 2
quiet = true
"""
ROOT = Path(__file__).resolve().parents[2]


def _exit_2(capsys, argv, *words):
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    return err


def _hidden(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------ a spec's outputs stay in its real folder

def test_a_spec_output_through_a_symlinked_folder_is_refused(tmp_path, capsys):
    project, outside = tmp_path / "proj", tmp_path / "outside"
    project.mkdir()
    outside.mkdir()
    (outside / "target.txt").write_text("keep")
    (project / "results").symlink_to("../outside")
    spec = project / "s.toml"
    spec.write_text(SMALL + '\n[output]\njson = "results/target.txt"\n')
    _exit_2(capsys, ["compile", spec], "output.json", "outside the spec's folder", "command line")
    assert (outside / "target.txt").read_text() == "keep" and _hidden(outside) == []
    # a link that stays inside the folder is fine
    (project / "real").mkdir()
    (project / "inner").symlink_to("real")
    spec.write_text(SMALL + '\n[output]\njson = "inner/r.json"\n')
    assert main(["compile", str(spec)]) == 0
    assert (project / "real" / "r.json").is_file()


def test_the_output_check_compares_real_locations(tmp_path):
    from mesocircuit.io.output_paths import check_output_path

    (tmp_path / "proj").mkdir()
    (tmp_path / "outside").mkdir()
    (tmp_path / "proj" / "results").symlink_to("../outside")
    with pytest.raises(InputError, match=r"output\.json in the spec.*outside the spec's folder"):
        check_output_path(tmp_path / "proj" / "results" / "r.json", what="output.json in the spec",
                          inside=tmp_path / "proj")
    assert check_output_path(tmp_path / "proj" / "r.json", inside=tmp_path / "proj")


def test_a_folder_swapped_for_a_link_after_the_check_is_refused_at_the_move(tmp_path, monkeypatch):
    project, outside = tmp_path / "proj", tmp_path / "outside"
    (project / "results").mkdir(parents=True)
    outside.mkdir()
    (outside / "target.txt").write_text("keep")
    target = project / "results" / "target.txt"
    real_sweep = atomic_io.remove_stale_temps

    def swap_then_sweep(folder):   # runs after the paths were checked, before anything is staged
        os.rmdir(project / "results")
        (project / "results").symlink_to(outside)
        return real_sweep(folder)

    monkeypatch.setattr(atomic_io, "remove_stale_temps", swap_then_sweep)
    with pytest.raises(InputError, match="moved or replaced|outside the spec's folder"):
        atomic_write_all({target: b"evil"}, inside={target: project})
    assert (outside / "target.txt").read_text() == "keep" and _hidden(outside) == []


def test_two_outputs_that_are_one_file_through_a_link_are_refused(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to("real")
    with pytest.raises(InputError, match="same file"):
        atomic_write_all({tmp_path / "real" / "r.json": b"a", tmp_path / "alias" / "r.json": b"b"})
    assert not (tmp_path / "real" / "r.json").exists()


# ------------------------------------------------------------------ the sweeper removes only what it made

def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_user_file_named_like_a_temporary_survives(tmp_path):
    host, dead = host_tag(), _dead_pid()
    lookalikes = [f".r.json.{TEMP_TAG}-{host}-{dead}-0a1b2c3d.tmp",
                  f".r.json.{TEMP_TAG}-{host}-{dead}-{'ab' * 16}-0.tmp.tmp",
                  f".{TEMP_TAG}-{host}-{dead}-{'cd' * 16}.commit"]
    for name in lookalikes:
        (tmp_path / name).write_text("the user's own file")
    # a journal that names a file of another folder cannot make us touch it
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    victim = elsewhere / "notes.txt"
    victim.write_text("mine")
    stem = f".{TEMP_TAG}-{host}-{dead}-{'ef' * 16}"
    (tmp_path / f"{stem}.set").write_text(
        f'{{"token": "{stem}", "primary": "{elsewhere}", "folders": ["{elsewhere}", "{tmp_path}"]}}\n'
        f'{{"i": 0, "folder": "{elsewhere}", "target": "notes.txt", "tmp": ".notes.txt{stem}-0.tmp.tmp", '
        f'"existed": false}}\n{{"i": 0, "ino": {victim.stat().st_ino}}}\n')
    (elsewhere / f"{stem}.abort").write_text("")
    atomic_write_all({tmp_path / "r.json": b"{}"})
    assert all((tmp_path / name).read_text() == "the user's own file" for name in lookalikes)
    assert victim.read_text() == "mine" and (tmp_path / "r.json").read_bytes() == b"{}"


# ------------------------------------------------------------------ all or nothing under SIGKILL

_WRITER = ("import sys; from pathlib import Path; from mesocircuit.io.atomic import atomic_write_all; "
           "atomic_write_all({Path(p): b'new' for p in sys.argv[1:]})")


def _kill_at(point, argv, tmp_path, env_extra=None):
    """Run argv with the writer paused at `point`, SIGKILL it there, and return once it is dead."""
    flag = tmp_path / f"paused-{point}"
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg",
               **{atomic_io.PAUSE_ENV: f"{point}:{flag}"}, **(env_extra or {}))
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while not flag.exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the writer never reached the pause point"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.parametrize("point, after", [("created", "old"), ("prepared", "old"), ("committed", "new"),
                                          ("moved-1", "new"), ("moved-2", "new"), ("moved-3", "new"),
                                          ("cleaning", "new")])
def test_a_set_killed_at_any_point_appears_whole_or_not_at_all(tmp_path, point, after):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    targets = [a / "r.json", a / "r.svg", b / "r.html"]
    targets[0].write_bytes(b"old")
    targets[1].write_bytes(b"old")   # r.html did not exist before
    _kill_at(point, [sys.executable, "-c", _WRITER, *map(str, targets)], tmp_path)
    seen = [t.read_bytes() if t.exists() else None for t in targets]
    if point == "moved-1":   # the window this protects: one file moved, the others not yet
        assert seen == [b"new", b"old", None]
    # the next run that writes into one of the set's folders (here b) finishes the set first
    atomic_write_all({b / "other.txt": b"x"})
    seen = [t.read_bytes() if t.exists() else None for t in targets]
    assert seen == ([b"old", b"old", None] if after == "old" else [b"new", b"new", b"new"])
    assert _hidden(a) == [] and _hidden(b) == []   # no staged copy, backup, journal or mark is left


def test_a_failed_move_after_a_kill_cannot_mix_sets(tmp_path):
    # a set killed half way, then an abort (a move failed and the undo was killed): the old set returns
    a = tmp_path / "a"
    a.mkdir()
    targets = [a / "x.json", a / "y.json"]
    for t in targets:
        t.write_bytes(b"old")
    _kill_at("moved-1", [sys.executable, "-c", _WRITER, *map(str, targets)], tmp_path)
    (mark,) = [p for p in a.iterdir() if p.name.endswith(".commit")]
    mark.rename(mark.with_suffix(".abort"))
    assert sorted(remove_stale_temps(a)) != []
    assert [t.read_bytes() for t in targets] == [b"old", b"old"] and _hidden(a) == []


def test_a_killed_compile_leaves_its_outputs_whole_after_the_next_run(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SMALL)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "r.json").write_text("old")
    (b / "r.dot").write_text("old")
    _kill_at("moved-1", [sys.executable, "-m", "mesocircuit", "compile", str(spec), "--json", str(a / "r.json"),
                         "--dot", str(b / "r.dot")], tmp_path)
    assert (a / "r.json").read_text() != "old" and (b / "r.dot").read_text() == "old"   # half a set
    assert main(["compile", str(spec), "--json", str(b / "next.json")]) == 0
    capsys.readouterr()
    assert (a / "r.json").read_text().startswith("{") and (b / "r.dot").read_text().startswith("digraph")
    assert _hidden(a) == [] and _hidden(b) == []


def test_a_dead_writers_set_is_finished_even_when_its_pid_was_reused(tmp_path, monkeypatch):
    # the writer's flock on its journal, not its pid, says whether it still runs
    a = tmp_path / "a"
    a.mkdir()
    targets = [a / "x.json", a / "y.json"]
    _kill_at("moved-1", [sys.executable, "-c", _WRITER, *map(str, targets)], tmp_path)
    monkeypatch.setattr(sweeper, "_pid_alive", lambda pid: True)
    atomic_write_all({a / "z.json": b"z"})
    assert [t.read_bytes() for t in targets] == [b"new", b"new"] and _hidden(a) == []
