"""Names a user controls (the plant's name, which is a file's stem, and whatever the report quotes) cannot break the viewer page: whatever they
hold, the embedded JSON parses back to the same data, as an HTML parser sees the page, and no raw
'<' sits inside a script element."""

from __future__ import annotations

import json
from html.parser import HTMLParser

import pytest

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.viewer import to_html
from mesocircuit.viewer.page import _json_for_script

HOSTILE = ["<!--<script>", "</script><script>alert(1)</script>", "<!--", "-->", "</SCRIPT >",
           "a&amp;b", "x\u2028y\u2029z", "<![CDATA[", "]]>", "\"'\\", "<script><!--</script>",
           "x$\\undefinedcmd{$y"]


class _Scripts(HTMLParser):
    """The text of each <script id=...> element exactly as a browser's tokenizer delimits it."""

    def __init__(self):
        super().__init__(convert_charrefs=False)
        self.scripts: dict[str, str] = {}
        self.open_ids: list[str] = []
        self._current: str | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "script":
            self._current = dict(attrs).get("id") or f"anon{len(self.scripts)}"
            self.open_ids.append(self._current)
            self.scripts[self._current] = ""

    def handle_endtag(self, tag):
        if tag == "script":
            self._current = None

    def handle_data(self, data):
        if self._current is not None:
            self.scripts[self._current] += data


def _scripts(page: str) -> _Scripts:
    parser = _Scripts()
    parser.feed(page)
    parser.close()
    return parser


@pytest.fixture(scope="module")
def small_compiled():
    plant = ring(6)
    return compile_maps(synthesize(plant, SynthesisProblem(horizon=6, locality=2))), plant


@pytest.mark.parametrize("name", HOSTILE)
def test_hostile_plant_name_and_labels_round_trip(name, small_compiled):
    compiled, plant = small_compiled
    labels = tuple(f"{name}{i}" for i in range(plant.topology.number_of_nodes()))
    report = {"plant": {"name": name, "labels": list(labels)}, "note": name}
    page = to_html(compiled, report=report, title=name)
    found = _scripts(page)
    # the page has exactly its own scripts: a name opened none and swallowed none
    assert found.open_ids == ["mc-data", "mc-detail", "anon2", "anon3"]
    summary = json.loads(found.scripts["mc-data"])
    assert summary["title"] == name
    assert summary["report"] == report
    assert json.loads(found.scripts["mc-detail"])  # the detail block is whole too
    for key in ("mc-data", "mc-detail"):
        text = found.scripts[key]
        for ch in "<>&\u2028\u2029":
            assert ch not in text, f"raw {ch!r} inside #{key}"


def test_script_json_escapes_every_character_that_matters():
    data = {"s": "".join(HOSTILE), "k<>&": ["\u2028", 1.5, None, True]}
    text = _json_for_script(data)
    assert json.loads(text) == data
    assert not set(text) & set("<>&\u2028\u2029")


def test_view_of_a_plant_file_named_like_markup(tmp_path):
    # the plant's name is its edge file's stem: a user can name the file anything
    from mesocircuit.cli import main

    name = "<!--<script>"
    edges = tmp_path / f"{name}.csv"
    edges.write_text("source,target\n" + "".join(f"{i},{(i + 1) % 6}\n" for i in range(6)), encoding="utf-8")
    out = tmp_path / "page.html"
    assert main(["view", "--plant", "graph", "--edges-file", str(edges), "--spectral-radius", "1.2",
                 "--horizon", "6", "--quiet", "--out", str(out)]) == 0
    found = _scripts(out.read_text(encoding="utf-8"))
    assert found.open_ids == ["mc-data", "mc-detail", "anon2", "anon3"]
    summary = json.loads(found.scripts["mc-data"])
    assert summary["title"] == name and summary["report"]["plant"]["name"] == name
    assert "<" not in found.scripts["mc-data"]
