"""The documentation's sources keep their promises without building the site (`make docs` builds
it, warnings as errors; tests/test_docs_site.py opens the built site in Chromium): the API reference
lists exactly `mesocircuit.__all__`, the conventions keep their section numbers 1-9 (messages cite
"conventions §N"), every tutorial is a notebook Sphinx executes, and a failing cell fails the build."""

from __future__ import annotations

import re
from pathlib import Path

import mesocircuit

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_api_reference_lists_every_public_name():
    text = (DOCS / "api.md").read_text(encoding="utf-8")
    listed = re.findall(r"^ {3}(\w+)$", text.split(":nosignatures:", 1)[1], flags=re.M)
    assert listed == list(mesocircuit.__all__), "docs/api.md's autosummary must list mesocircuit.__all__"


def test_the_conventions_keep_their_section_numbers():
    text = (DOCS / "conventions.md").read_text(encoding="utf-8")
    numbers = [int(n) for n in re.findall(r"^\(conventions-(\d)\)=\n## \1\. ", text, flags=re.M)]
    assert numbers == list(range(1, 10)), numbers


def test_every_tutorial_is_an_executed_notebook():
    index = (DOCS / "tutorials" / "index.md").read_text(encoding="utf-8")
    listed = re.findall(r"^([\w-]+)$", index.split(":maxdepth: 1", 1)[1], flags=re.M)
    assert len(listed) >= 6, listed
    for name in listed:
        page = (DOCS / "tutorials" / f"{name}.md").read_text(encoding="utf-8")
        assert page.startswith("---\njupytext:") and "kernelspec:" in page.split("---", 2)[1], name
        assert "```{code-cell}" in page, name
    conf = (DOCS / "conf.py").read_text(encoding="utf-8")
    assert re.search(r"^nb_execution_raise_on_error = True$", conf, flags=re.M)
    assert re.search(r'^nb_execution_mode = "force"$', conf, flags=re.M)


def test_the_guide_index_takes_new_pages_by_glob():
    index = (DOCS / "guide" / "index.md").read_text(encoding="utf-8")
    assert ":glob:" in index and re.search(r"^\*$", index, flags=re.M)
