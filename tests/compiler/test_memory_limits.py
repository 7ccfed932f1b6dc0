"""Issue 29 section 2: the size guards read the memory this process may still allocate, not only the machine's:
available_memory() honours RLIMIT_AS (minus the address space in use) and the cgroup's memory.max (v2) or
memory.limit_in_bytes (v1); compare, approximate localization and output feedback check an estimate before
they allocate. Under a lowered RLIMIT_AS each is refused by estimate (exit 2, one line), where it ended in a
MemoryError ("a bug in mesocircuit", exit 1)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from mesocircuit.realizations.size import available_memory

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc are Linux's")

# the child imports the package, then lowers its own RLIMIT_AS to its address space now + HEADROOM bytes
_LIMITED = textwrap.dedent("""
    import resource, sys
    import mesocircuit.cli
    from mesocircuit.realizations.size import available_memory

    def vm():
        for line in open("/proc/self/status"):
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024

    headroom, argv = int(sys.argv[1]), sys.argv[2:]
    resource.setrlimit(resource.RLIMIT_AS, (vm() + headroom, resource.getrlimit(resource.RLIMIT_AS)[1]))
    if argv == ["--available"]:
        print(available_memory())
        sys.exit(0)
    sys.exit(mesocircuit.cli.main(argv))
""")


def _limited(headroom: int, *argv):
    return subprocess.run([sys.executable, "-c", _LIMITED, str(headroom), *argv], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, MPLBACKEND="Agg"))


def test_available_memory_honours_the_address_space_limit():
    proc = _limited(2**28, "--available")
    assert proc.returncode == 0, proc.stderr
    assert 0 <= int(proc.stdout) <= 2**28 < available_memory()


def test_cgroup_limits_v2_and_v1_are_read(tmp_path):
    from mesocircuit.core.memory import cgroup_headroom

    (tmp_path / "grp").mkdir()
    (tmp_path / "grp" / "memory.max").write_text("4000000000\n")
    (tmp_path / "grp" / "memory.current").write_text("1000000000\n")
    (tmp_path / "v2").write_text("0::/grp\n")
    assert cgroup_headroom(str(tmp_path), str(tmp_path / "v2")) == 3_000_000_000
    (tmp_path / "grp" / "memory.max").write_text("max\n")
    assert cgroup_headroom(str(tmp_path), str(tmp_path / "v2")) is None
    # v1, and a group path not mounted inside the container: the mount's top counts
    (tmp_path / "memory").mkdir()
    (tmp_path / "memory" / "memory.limit_in_bytes").write_text("2000000000\n")
    (tmp_path / "memory" / "memory.usage_in_bytes").write_text("500000000\n")
    (tmp_path / "v1").write_text("4:memory:/not/mounted/here\n3:cpuset:/\n")
    assert cgroup_headroom(str(tmp_path), str(tmp_path / "v1")) == 1_500_000_000
    (tmp_path / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712\n")   # v1's "unlimited"
    assert cgroup_headroom(str(tmp_path), str(tmp_path / "v1")) is None
    assert cgroup_headroom(str(tmp_path), str(tmp_path / "missing")) is None


def _refused(proc, *words):
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, err[-600:])
    assert len(err.splitlines()) == 1 and "internal error" not in err, err
    for word in words:
        assert word in err, (word, err)


@pytest.mark.parametrize("argv, headroom, words", [
    (["compare", "paper_ring", "--nodes", "20000"], 300 * 2**20, ["memory available", "GiB"]),
    (["compile", "paper_ring", "--nodes", "20000", "--feedback", "output"], 2**30,
     ["output-feedback synthesis", "memory available", "unknowns"]),
    (["compile", "paper_ring", "--nodes", "20000", "--approx-locality", "100"], 300 * 2**20,
     ["approx_locality", "at least 380,000 unknowns"]),
])
def test_big_problems_under_an_address_space_limit_are_refused_by_estimate(argv, headroom, words):
    _refused(_limited(headroom, *argv, "--quiet"), *words)
