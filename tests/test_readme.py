"""The README's shown outputs are what the program prints: every indented block that starts with a
`$ mesocircuit ...` (or `$ python -m ...`) line and shows output is run from an empty folder that is
not the repository (as an installed user would run it; `mesocircuit` becomes `python -m mesocircuit`)
and its output compared line by line, every number to the digits shown. Only wall times ("in 0.02 s",
"(20.9 s)") and round-off-scale numbers (below 1e-12 in e-notation: "2.2e-16") are normalized; progress lines on stderr ("mesocircuit: synthesis done in ...") are not
part of a shown output. Blocks whose command takes more than a few seconds on a 2-core machine are
checked when MESOCIRCUIT_README_SLOW=1 (the swing grid, the sweep); the others always.

`python tests/test_readme.py` prints each block's actual output (to refresh the README by hand)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# commands slower than a few seconds: checked with MESOCIRCUIT_README_SLOW=1
SLOW = ("swing_grid", "sweep ")
_TIME = re.compile(r"\b\d+(?:\.\d+)? s\b")
# numbers at round-off scale (below 1e-12: e-13 and smaller, in e-notation) differ between machines' BLAS and CPUs:
# a shown output may read 2.2e-16 where another machine prints 4.4e-16; only their being that small counts
_ROUNDOFF = re.compile(r"(?<![\w.])-?\d(?:\.\d+)?e-(?:1[3-9]|[2-9]\d|\d{3})\b")
_PROGRESS = re.compile(r"^mesocircuit: (?!error|internal error).* in \d+\.\d+ s$")


def shown_blocks(text: str) -> list[tuple[list[str], list[str]]]:
    """(commands, output lines) of every indented block whose first line is `$ ...` and that shows
    output; a block may hold several `$` lines, each followed by its own output."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        line = lines[i]
        if re.match(r"^ {4}\$ ", line) and (i == 0 or not lines[i - 1].startswith("    ")):
            block = []
            while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                if not lines[i].strip():
                    if i + 1 < len(lines) and lines[i + 1].startswith("    "):
                        block.append("")
                        i += 1
                        continue
                    break
                block.append(lines[i][4:])
                i += 1
            steps, cur = [], None
            for b in block:
                if b.startswith("$ "):
                    cur = [b[2:], []]
                    steps.append(cur)
                elif cur is not None:
                    cur[1].append(b)
            for cmd, out in steps:
                while out and not out[-1].strip():
                    out.pop()
                if out:
                    blocks.append((cmd, out))
        i += 1
    return blocks


def argv_of(command: str) -> list[str]:
    command = re.sub(r"\s+#.*$", "", command).strip()
    argv = shlex.split(command)
    if argv[0] in ("mesocircuit", ".venv/bin/mesocircuit"):
        return [sys.executable, "-m", "mesocircuit", *argv[1:]]
    if argv[0] in ("python", "python3", ".venv/bin/python"):
        return [sys.executable, *argv[1:]]
    raise AssertionError(f"README command {command!r} is neither mesocircuit nor python")


def _fixtures(folder: Path, argv: list[str]) -> None:
    """Input files a shown command names that the README describes instead of shipping."""
    if "bad.npz" in argv:  # "A has 1 NaN or inf entry (first at (0, 1))"
        A = np.eye(3) * 0.5
        A[0, 1] = np.nan
        np.savez(folder / "bad.npz", A=A, B=np.eye(3)[:, :1])


def normalize(lines) -> list[str]:
    return [_ROUNDOFF.sub("<round-off>", _TIME.sub("<t> s", line.rstrip())) for line in lines]


def run_shown(command: str, folder: Path) -> list[str]:
    argv = argv_of(command)
    _fixtures(folder, argv)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=folder, env=env, timeout=600)
    err = [line for line in proc.stderr.splitlines() if not _PROGRESS.match(line)]
    return proc.stdout.splitlines() + err


BLOCKS = shown_blocks(README.read_text(encoding="utf-8"))


def test_the_readme_shows_checked_outputs():
    commands = [cmd for cmd, _ in BLOCKS]
    assert any(c.startswith("mesocircuit compile paper_ring") for c in commands), commands
    assert len(BLOCKS) >= 5, commands


@pytest.mark.parametrize("command,shown", BLOCKS, ids=[c[:60] for c, _ in BLOCKS])
def test_readme_output_is_what_the_program_prints(command, shown, tmp_path):
    if any(s in command for s in SLOW) and not os.environ.get("MESOCIRCUIT_README_SLOW"):
        pytest.skip("slow README command (set MESOCIRCUIT_README_SLOW=1)")
    actual = normalize(run_shown(command, tmp_path))
    assert actual == normalize(shown), "\n".join(["README shows:", *shown, "", "the program prints:", *actual])


def rewrite(text: str, only=()) -> str:
    """The README with each shown output replaced by what the program prints now (for a human to
    review with git diff; the test is the check)."""
    import tempfile

    lines, out, i = text.splitlines(), [], 0
    wanted = {cmd for cmd, _ in shown_blocks(text) if not only or any(o in cmd for o in only)}
    while i < len(lines):
        line = lines[i]
        out.append(line)
        i += 1
        if line.startswith("    $ ") and line[6:] in wanted:
            while i < len(lines) and lines[i].startswith("    ") and not lines[i].startswith("    $ "):
                i += 1  # the old output
            with tempfile.TemporaryDirectory() as folder:
                out += [f"    {ln}".rstrip() for ln in run_shown(line[6:], Path(folder))]
    return "\n".join(out) + "\n"


if __name__ == "__main__":  # print the actual outputs, or (--write) put them into README.md
    import tempfile

    args = sys.argv[1:]
    if args[:1] == ["--write"]:
        README.write_text(rewrite(README.read_text(encoding="utf-8"), args[1:]), encoding="utf-8")
        sys.exit(0)
    for cmd, _ in BLOCKS:
        if args and not any(o in cmd for o in args):
            continue
        with tempfile.TemporaryDirectory() as folder:
            print(f"    $ {cmd}")
            for line in run_shown(cmd, Path(folder)):
                print(f"    {line}")
            print()
