"""What a run may write, and how: only regular files are replaced (never a device, a FIFO, a symbolic
link or one of the run's inputs), a spec's [output] paths stay in its folder, a run's files are
replaced as one unit, killed writers leave no temporary files and no worker processes, and file names
are printed escaped."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mesocircuit.io import atomic as atomic_io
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


@pytest.fixture
def spec(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def _exit_2(capsys, argv, *words):
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    return err


# ------------------------------------------------------------------ what may be replaced

def test_a_fifo_a_socket_and_a_symlink_are_never_replaced(spec, tmp_path, capsys):
    # (a device such as /dev/null takes the same path; it is not used here: on a build without the
    # check, run as root, the test itself would replace the machine's /dev/null)
    import socket

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(tmp_path / "sock"))
    target = tmp_path / "real.json"
    target.write_text("keep")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    dot = tmp_path / "r.dot"
    try:
        for bad, word in ((fifo, "FIFO"), (tmp_path / "sock", "socket"), (link, "symbolic link")):
            _exit_2(capsys, ["compile", spec, "--dot", dot, "--json", bad], "--json", word)
            assert not dot.exists()  # refused before any work: no other output either
        assert fifo.is_fifo() and (tmp_path / "sock").is_socket() and link.is_symlink()
        assert target.read_text() == "keep"
    finally:
        sock.close()


def test_a_device_is_refused_by_the_check_alone():
    from mesocircuit.io.output_paths import check_output_path

    # only the check runs (it writes nothing, whatever the build): /dev/null is never at risk here
    with pytest.raises(InputError, match="character device"):
        check_output_path(os.devnull, what="--json")
    assert Path(os.devnull).is_char_device()


def test_an_output_that_is_an_input_is_refused(spec, tmp_path, capsys):
    before = spec.read_bytes()
    _exit_2(capsys, ["compile", spec, "--json", spec], "--json", "input spec")
    # the same file by another name (a hard link) is still the input
    alias = tmp_path / "alias.toml"
    os.link(spec, alias)
    _exit_2(capsys, ["compile", spec, "--svg", alias], "--svg", "input spec")
    edges = tmp_path / "edges.csv"
    edges.write_text("0,1\n1,2\n2,0\n")
    _exit_2(capsys, ["compile", "--plant", "graph", "--edges-file", edges, "--actuated", "all", "--json", edges],
            "--json", "edge file")
    assert spec.read_bytes() == before and edges.read_text() == "0,1\n1,2\n2,0\n"


def test_check_does_not_overwrite_the_graph_it_reads(spec, tmp_path, capsys):
    graph = tmp_path / "g.json"
    assert main(["compile", str(spec), "--graph-json", str(graph)]) == 0
    before = graph.read_bytes()
    capsys.readouterr()  # the compile's own output and progress lines
    _exit_2(capsys, ["check", graph, "--json", graph], "--json", "graph JSON")
    assert graph.read_bytes() == before


def test_spec_outputs_resolve_inside_the_spec_folder(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "project"
    (folder / "out").mkdir(parents=True)
    spec = folder / "s.toml"
    spec.write_text(SMALL + '\n[output]\njson = "out/r.json"\n')
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["compile", str(spec)]) == 0
    assert json.loads((folder / "out" / "r.json").read_text())["plant"]["nodes"] == 6
    assert not (elsewhere / "out").exists()
    capsys.readouterr()
    for bad in ('"../escape.json"', f'"{tmp_path / "abs.json"}"'):
        spec.write_text(SMALL + f"\n[output]\njson = {bad}\n")
        _exit_2(capsys, ["compile", spec], "output.json", "spec's folder")
    assert not (tmp_path / "escape.json").exists() and not (tmp_path / "abs.json").exists()
    # the command line may still name any path
    spec.write_text(SMALL)
    assert main(["compile", str(spec), "--json", str(tmp_path / "abs.json")]) == 0
    assert (tmp_path / "abs.json").exists()


# ------------------------------------------------------------------ one unit, nothing left behind

def _no_temporaries(folder):
    return [p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp")] == []


def test_a_failed_move_puts_back_the_files_already_moved(tmp_path, monkeypatch):
    a, b = tmp_path / "a.json", tmp_path / "b.html"
    a.write_text("old a")
    real_replace, calls = os.replace, []

    def failing_second(src, dst, **kw):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real_replace(src, dst, **kw)

    monkeypatch.setattr(atomic_io.os, "replace", failing_second)
    with pytest.raises(InputError, match="No space left"):
        atomic_write_all({a: b"new a", b: b"new b"})
    monkeypatch.setattr(atomic_io.os, "replace", real_replace)
    assert a.read_text() == "old a" and not b.exists() and _no_temporaries(tmp_path)


def test_a_live_writers_files_are_left_alone_and_a_killed_writers_removed(tmp_path):
    writer = ("import sys; from pathlib import Path; from mesocircuit.io.atomic import atomic_write_all; "
              "atomic_write_all({Path(p): b'new' for p in sys.argv[1:]})")
    target = tmp_path / "r.json"
    flag = tmp_path / "paused"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]),
               **{atomic_io.PAUSE_ENV: f"prepared:{flag}"})
    proc = subprocess.Popen([sys.executable, "-c", writer, str(target)], env=env)
    try:
        deadline = time.monotonic() + 60
        while not flag.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        staged = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
        assert staged and remove_stale_temps(tmp_path) == []   # its writer is alive: nothing is touched
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == staged
    finally:
        proc.kill()
        proc.wait()
    assert sorted(remove_stale_temps(tmp_path)) == sorted(staged) and not target.exists()
    assert _no_temporaries(tmp_path) and remove_stale_temps(tmp_path) == []


def test_a_writer_waits_for_the_set_another_is_replacing(tmp_path):
    import fcntl

    target = tmp_path / "r.json"
    fd = os.open(tmp_path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another run is moving its set into place
    writer = threading.Thread(target=atomic_write_all, args=({target: b"mine"},))
    writer.start()
    time.sleep(0.5)
    assert not target.exists()  # staged, but not moved while the other set is half replaced
    os.close(fd)
    writer.join(10)
    assert target.read_bytes() == b"mine" and _no_temporaries(tmp_path)


def test_a_failing_sweep_writes_none_of_its_files(spec, tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    csv = tmp_path / "s.csv"
    code = main(["sweep", str(spec), "--vary", "locality=1,2", "--workers", "1", "--csv", str(csv),
                 "--figure", str(blocker / "figs")])
    assert code == 2, capsys.readouterr().err
    assert not csv.exists()


def _children(pid):
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry))
    return kids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_a_killed_sweep_leaves_no_worker_running(tmp_path):
    # points slow enough (tens of seconds each) that the workers are busy when the sweep is killed
    proc = subprocess.Popen([sys.executable, "-m", "mesocircuit.cli", "sweep", "--plant", "ring", "--nodes", "300",
                             "--horizon", "25", "--vary", "locality=3,4,5,6", "--workers", "2", "--quiet",
                             "--csv", str(tmp_path / "s.csv")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            kids = _children(proc.pid)
            if len(kids) >= 2:
                break
            time.sleep(0.1)
        assert proc.poll() is None and len(kids) >= 2, "the sweep started no workers"
        time.sleep(0.5)
        kids = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert not [k for k in kids if _alive(k)], "workers outlived the killed sweep"
        assert not (tmp_path / "s.csv").exists() and _no_temporaries(tmp_path)
    finally:
        for k in kids:  # never leave them running, even when the test fails
            try:
                os.kill(k, signal.SIGKILL)
            except OSError:
                pass
        if proc.poll() is None:
            proc.kill()


# ------------------------------------------------------------------ names printed escaped

def test_file_names_are_printed_escaped(spec, tmp_path, capsys):
    name = "a\x1b]0;owned\x07\nmesocircuit report: forged.json"
    assert main(["compile", str(spec), "--json", str(tmp_path / name)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out
    assert not any(line.startswith("mesocircuit report: forged") for line in out.splitlines())
    assert "wrote" in out and "\\x1b]0;owned\\x07\\nmesocircuit report" in out
    assert (tmp_path / name).exists()
    err = _exit_2(capsys, ["compile", spec, "--json", tmp_path / "no\x1b[2Jfolder" / "r.json"], "--json")
    assert "\x1b" not in err and "\\x1b[2J" in err
