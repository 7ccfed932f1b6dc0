"""The README's and the documentation's shown outputs are what the program prints, and the claims
their prose makes about the program's output hold.

Which files: README.md and every Markdown page of the docs site (docs/**/*.md) except the executed
tutorials (docs/tutorials/: Sphinx runs them, and a failing cell fails `make docs`).

1. Shown outputs. Every indented block that starts with a `$ mesocircuit ...` (or `$ python -m ...`)
   line and shows output is run from an empty folder that is not the repository (as an installed user
   would run it; `mesocircuit` becomes `python -m mesocircuit`, and `"$(mesocircuit examples --path
   NAME)"` the path of the shipped data file) and its output compared line by line, every number to
   the digits shown. Only wall times ("in 0.02 s", "(20.9 s)") and round-off-scale numbers (below
   1e-12 in e-notation: "2.2e-16") are normalized; progress lines on stderr ("mesocircuit: synthesis
   done in ...") are not part of a shown output. Blocks whose command takes more than a few seconds on
   a 2-core machine are checked when MESOCIRCUIT_README_SLOW=1 (the swing grid, the sweeps); the
   others always.
2. Claims in prose (issue 29, section 3), each kind checked wherever it appears:
   - "gives the paper ring's report": the command named in that paragraph (in backticks, or the `$`
     line of the block right after it) prints `mesocircuit compile paper_ring`'s report, line for line
     but the title (which names the plant);
   - a quoted message after "exit N" (`exit 3, "the sensing delay ... "`): its text, with `...` for
     what is left out, is part of a shown output on the same page (and shown outputs are checked by 1);
   - a drawing's size in points ("579 × 780 pt"): the line that states it names the command that
     draws it (`mesocircuit compile ... --svg FILE`); that command is run and the SVG's width and
     height must be the ones stated. A size in pt with no command beside it is refused.
3. The README stays a README: at most 300 lines, the two set-up commands, the worked example; neither
   the README nor the docs point to files a clone or a pip user does not have (`../shared`,
   DESIGN.md; the conventions ship as docs/conventions.md). The tool's own output may still name
   DESIGN.md until its messages cite the conventions page; shown outputs are what it prints.

`python tests/test_readme.py [WORDS]` prints each block's actual output (to refresh a page by hand);
`python tests/test_readme.py --write [WORDS]` puts them into the files (review with git diff)."""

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
DOCS = ROOT / "docs"
# pages whose code Sphinx executes itself (myst-nb), and build outputs
_NOT_CHECKED_HERE = ("tutorials", "_build", "generated", "jupyter_execute", ".jupyter_cache")


def documents() -> list[Path]:
    pages = [p for p in sorted(DOCS.rglob("*.md"))
             if not any(part in _NOT_CHECKED_HERE for part in p.relative_to(DOCS).parts)]
    return [README, *pages]


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT))


# commands slower than a few seconds: checked with MESOCIRCUIT_README_SLOW=1
SLOW = ("swing_grid", "sweep ")
_TIME = re.compile(r"\b\d+(?:\.\d+)? s\b")
# numbers at round-off scale (below 1e-12: e-13 and smaller, in e-notation) differ between machines' BLAS and CPUs:
# a shown output may read 2.2e-16 where another machine prints 4.4e-16; only their being that small counts
_ROUNDOFF = re.compile(r"(?<![\w.])-?\d(?:\.\d+)?e-(?:1[3-9]|[2-9]\d|\d{3})\b")
_PROGRESS = re.compile(r"^mesocircuit: (?!error|internal error).* in \d+\.\d+ s$")
_EXAMPLE_PATH = re.compile(r"""["']?\$\(mesocircuit examples --path ([\w.\-]+)\)["']?""")


def shown_blocks(text: str) -> list[tuple[str, list[str]]]:
    """(command, output lines) of every indented block whose first line is `$ ...` and that shows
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


def prose(text: str) -> list[str]:
    """The page's paragraphs outside code: fenced blocks, indented blocks and HTML comments left out."""
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    paragraphs, cur, fenced = [], [], False
    for line in text.splitlines():
        if line.lstrip().startswith(("```", ":::")):
            fenced = not fenced
            continue
        if fenced or line.startswith("    ") or line.startswith("\t"):
            continue
        if line.strip():
            cur.append(line)
        elif cur:
            paragraphs.append("\n".join(cur))
            cur = []
    if cur:
        paragraphs.append("\n".join(cur))
    return paragraphs


def _example_file(name: str) -> str:
    from mesocircuit.examples import example_path

    return str(example_path(name))


def argv_of(command: str) -> list[str]:
    command = re.sub(r"\s+#.*$", "", command).strip()
    command = _EXAMPLE_PATH.sub(lambda m: shlex.quote(_example_file(m.group(1))), command)
    argv = shlex.split(command)
    if argv[0] in ("mesocircuit", ".venv/bin/mesocircuit"):
        return [sys.executable, "-m", "mesocircuit", *argv[1:]]
    if argv[0] in ("python", "python3", ".venv/bin/python"):
        return [sys.executable, *argv[1:]]
    raise AssertionError(f"documented command {command!r} is neither mesocircuit nor python")


def _fixtures(folder: Path, argv: list[str]) -> None:
    """Input files a shown command names that the page describes instead of shipping."""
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


def _slow(command: str) -> bool:
    return any(s in command for s in SLOW) and not os.environ.get("MESOCIRCUIT_README_SLOW")


TEXTS = {path: path.read_text(encoding="utf-8") for path in documents()}
BLOCKS = [(path, cmd, out) for path, text in TEXTS.items() for cmd, out in shown_blocks(text)]


# ---------------------------------------------------------------- 1. shown outputs

def test_the_readme_shows_checked_outputs():
    commands = [cmd for path, cmd, _ in BLOCKS if path == README]
    assert any(c.startswith("mesocircuit compile paper_ring") for c in commands), commands
    # the 22 blocks the 1,490-line README showed moved into the guide and stay checked there
    assert len(BLOCKS) >= 25, [cmd for _, cmd, _ in BLOCKS]


@pytest.mark.parametrize("path,command,shown", BLOCKS, ids=[f"{_name(p)}: {c[:60]}" for p, c, _ in BLOCKS])
def test_readme_output_is_what_the_program_prints(path, command, shown, tmp_path):
    if _slow(command):
        pytest.skip("slow documented command (set MESOCIRCUIT_README_SLOW=1)")
    actual = normalize(run_shown(command, tmp_path))
    assert actual == normalize(shown), "\n".join([f"{_name(path)} shows:", *shown, "", "the program prints:", *actual])


# ---------------------------------------------------------------- 2. claims in prose

_SAME_REPORT = re.compile(r"(?:gives|prints|produces|is)\s+the\s+paper\s+ring'?s\s+report")
_QUOTE = re.compile(r"""exit \d+[^"\n]{0,20}?"([^"]+)\"""")
_SIZE = re.compile(r"(\d+(?:\.\d+)?)\s*[×x]\s*(\d+(?:\.\d+)?)\s*pt\b")
_BACKTICK = re.compile(r"`([^`]+)`")


def _following_block_commands(text: str, paragraph: str) -> list[str]:
    """The `$` commands of the indented block right after the paragraph (if one follows)."""
    lines = text[text.index(paragraph) + len(paragraph):].splitlines()[1:]
    while lines and not lines[0].strip():
        lines.pop(0)
    block = []
    for line in lines:
        if line.strip() and not line.startswith("    "):
            break
        block.append(line)
    return [line.strip()[2:] for line in block if line.startswith("    $ ")]


def _same_report_claims():
    claims = []
    for path, text in TEXTS.items():
        for paragraph in prose(text):
            if _SAME_REPORT.search(paragraph):
                named = [c for c in _BACKTICK.findall(paragraph) if c.startswith("mesocircuit compile")]
                claims.append((path, paragraph, named + _following_block_commands(text, paragraph)))
    return claims


def _quote_claims():
    return [(path, quote) for path, text in TEXTS.items() for paragraph in prose(text)
            for quote in _QUOTE.findall(paragraph)]


def _size_claims():
    claims = []
    for path, text in TEXTS.items():
        for paragraph in prose(text):
            for line in paragraph.splitlines():
                for m in _SIZE.finditer(line):
                    commands = [c for c in _BACKTICK.findall(line) if c.startswith("mesocircuit") and "--svg" in c]
                    claims.append((path, line.strip(), commands, (float(m.group(1)), float(m.group(2)))))
    return claims


SAME_REPORT, QUOTES, SIZES = _same_report_claims(), _quote_claims(), _size_claims()


def test_the_claim_kinds_are_found_where_the_docs_make_them():
    # the three cases of issue 29 section 3: the edge-list plant, the sensing-delay refusal, the drawings
    assert any("edges" in " ".join(cmds) for _, _, cmds in SAME_REPORT), SAME_REPORT
    assert any("sensing delay" in q for _, q in QUOTES), QUOTES
    assert len(SIZES) >= 4, SIZES


@pytest.mark.parametrize("path,paragraph,commands", SAME_REPORT, ids=[f"{_name(p)}: {' '.join(c)[:60]}" for p, _, c in SAME_REPORT])
def test_a_command_said_to_give_the_paper_rings_report_gives_it(path, paragraph, commands, tmp_path):
    assert commands, f"{_name(path)}: a paragraph says a command gives the paper ring's report but names none:\n{paragraph}"
    reference = normalize(run_shown("mesocircuit compile paper_ring --quiet", tmp_path))
    for command in commands:
        actual = normalize(run_shown(command, tmp_path))
        assert actual[1:] == reference[1:], "\n".join(
            [f"{_name(path)} says `{command}` gives the paper ring's report; it prints:", *actual, "",
             "mesocircuit compile paper_ring prints:", *reference])


@pytest.mark.parametrize("path,quote", QUOTES, ids=[f"{_name(p)}: {q[:50]}" for p, q in QUOTES])
def test_a_quoted_message_is_the_tools(path, quote):
    shown = ["\n".join(out) for p, _, out in BLOCKS if p == path]
    parts = [re.escape(part.strip()) for part in re.split(r"\.\.\.|…", quote) if part.strip()]
    pattern = re.compile(r"[\s\S]*?".join(parts))
    assert any(pattern.search(out) for out in shown), (
        f"{_name(path)} quotes {quote!r}, which no shown output on that page contains "
        f"(show the command that prints it, checked above, and quote its words)")


@pytest.mark.parametrize("path,line,commands,size", SIZES, ids=[f"{_name(p)}: {' '.join(c)[:50]}" for p, _, c, _ in SIZES])
def test_a_stated_drawing_size_is_the_drawings(path, line, commands, size, tmp_path):
    assert len(commands) == 1, (f"{_name(path)} states a drawing's size without the one command that draws it "
                                f"(`mesocircuit ... --svg FILE` on the same line): {line}")
    argv = argv_of(commands[0])
    svg = argv[argv.index("--svg") + 1]
    run_shown(commands[0] + " --quiet", tmp_path)
    head = (tmp_path / svg).read_text(encoding="utf-8")[:2000]
    m = re.search(r'<svg width="([\d.]+)pt" height="([\d.]+)pt"', head)
    assert m, head
    assert (float(m.group(1)), float(m.group(2))) == size, (
        f"{_name(path)} says {size[0]:g} x {size[1]:g} pt; `{commands[0]}` draws {m.group(1)} x {m.group(2)} pt: {line}")


# ---------------------------------------------------------------- 3. what a README is

def test_the_readme_is_a_readme():
    text = TEXTS[README]
    assert len(text.splitlines()) <= 300, len(text.splitlines())
    assert "make demo" in text and "make test" in text


_GENERATED = re.compile(r"<!-- spec-table:start -->.*?<!-- spec-table:end -->", flags=re.S)


def test_no_page_points_to_files_a_user_does_not_have():
    outputs = {line for _, _, out in BLOCKS for line in out}
    for path, text in TEXTS.items():
        # the parameter table is generated from the code's schema (python -m mesocircuit.spec), like an output
        text = _GENERATED.sub(lambda m: "\n" * m.group(0).count("\n"), text)
        for n, line in enumerate(text.splitlines(), 1):
            if line[4:] in outputs:
                continue  # the tool's own output, as it prints it
            assert "../shared" not in line and "DESIGN.md" not in line, f"{_name(path)}:{n}: {line}"


# ---------------------------------------------------------------- refreshing a page by hand

def rewrite(text: str, only=()) -> str:
    """The page with each shown output replaced by what the program prints now (for a human to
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


if __name__ == "__main__":  # print the actual outputs, or (--write) put them into the pages
    import tempfile

    args = sys.argv[1:]
    if args[:1] == ["--write"]:
        for path, text in TEXTS.items():
            new = rewrite(text, args[1:])
            if new != text:
                path.write_text(new, encoding="utf-8")
        sys.exit(0)
    for path, cmd, _ in BLOCKS:
        if args and not any(o in cmd for o in args):
            continue
        with tempfile.TemporaryDirectory() as folder:
            print(f"    $ {cmd}")
            for line in run_shown(cmd, Path(folder)):
                print(f"    {line}")
            print()
