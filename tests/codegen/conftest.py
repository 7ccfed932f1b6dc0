"""Solved-once controllers for the C backend tests, generated in both variants and built once per
session (one make per folder, all folders built concurrently)."""

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from mesocircuit.ccode import codegen
from mesocircuit.realizations.compile import compile_maps

from codegen_cases import CASES, VARIANTS, _cases  # noqa: E402,F401


@dataclass
class Built:
    name: str
    variant: str
    maps: object
    compiled: object
    code: object
    folder: Path
    make: subprocess.CompletedProcess

    @property
    def graph(self):
        return self.compiled.graph

    @property
    def n(self) -> int:
        return self.maps.plant.n_states

    def run(self, *args, stdin=None) -> subprocess.CompletedProcess:
        return subprocess.run([str(self.folder / "closed_loop"), *map(str, args)], input=stdin,
                              capture_output=True, text=True)


@pytest.fixture(scope="session")
def cc():
    missing = [t for t in ("cc", "make", "nm") if shutil.which(t) is None]
    assert not missing, f"{missing} not installed: .ci/run installs Debian's gcc/make/binutils"
    return True


@pytest.fixture(scope="session")
def built(cc, tmp_path_factory):
    """{(case, variant): Built}, every folder compiled by one make."""
    root = tmp_path_factory.mktemp("codegen")
    out = {}
    for name, solve in _cases().items():
        maps = solve()
        compiled = compile_maps(maps, tol=0.0 if name.startswith("mdesign") else 1e-10)
        for variant in VARIANTS:
            folder = root / f"{name}-{variant}"
            out[(name, variant)] = (maps, compiled, codegen(compiled, folder, variant=variant), folder)
    procs = {key: subprocess.Popen(["make", "-C", str(v[3])], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True) for key, v in out.items()}
    result = {}
    for key, proc in procs.items():
        stdout, stderr = proc.communicate()
        maps, compiled, code, folder = out[key]
        result[key] = Built(key[0], key[1], maps, compiled, code, folder,
                            subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
    return result
