"""`check` on a hand-edited graph JSON: every field of a sensing-delay (SENSE) block is checked against its
sensor and the metadata, and every integer is bounded before any arithmetic reads it, so a tampered file
gets one line and exit 2 naming the block or key, never a wrapped int64, a silent acceptance or a crash."""

import copy
import json

import pytest

from mesocircuit.cli import main

HUGE = "1" + "0" * 5000   # beyond Python's int-str conversion limit (4300 digits)


@pytest.fixture(scope="module", params=["state", "output"])
def graph(request, tmp_path_factory):
    # state feedback: a SENSE block per state, fed by its sensor; output feedback: one per measurement y_q
    path = tmp_path_factory.mktemp("sense") / "g.json"
    output = ["--feedback", "output", "--sensed", "all"] if request.param == "output" else []
    assert main(["compile", "--plant", "ring", "--nodes", "6", "--horizon", "8", "--locality", "3", "--actuated",
                 "all", "--sense-delay", "1", "--quiet", "--graph-json", str(path), *output]) == 0
    return json.loads(path.read_text())


def _code(d, enum, name):
    return d["enums"][enum].index(name)


def _senses(d):
    return [b for b, c in enumerate(d["blocks"]["kind"]) if c == _code(d, "kind", "SENSE")]


def _into(d, b):
    return d["edges"]["dst"].index(b)


def _set(column, value, which=0):
    def tamper(d):
        d["blocks"][column][_senses(d)[which]] = value(d) if callable(value) else value
    return tamper


def _meta(key, value):
    def tamper(d):
        d["meta"][key] = value
    return tamper


def _fed_by_sense(d):
    first, second = _senses(d)[:2]
    d["edges"]["src"][_into(d, first)] = second


def _summer_port(port):
    def tamper(d):
        summer = _code(d, "kind", "SUMMER")
        e = next(e for e, b in enumerate(d["edges"]["dst"]) if d["blocks"]["kind"][b] == summer)
        d["edges"]["dst_port"][e] = port
    return tamper


CASES = {
    "latency 1e308": (_set("value", 1e308), ["blocks.value", "latency", "0..32767"]),
    "latency 1e12": (_set("value", 1e12), ["blocks.value", "0..32767"]),
    "latency disagrees with meta": (_set("value", 2.0), ["blocks.value", "meta.sense_delay"]),
    "meta sense_delay disagrees": (_meta("sense_delay", 2), ["field 'value'", "meta.sense_delay says s = 2"]),
    "meta sense_delay 0": (_meta("sense_delay", 0), ["field 'value'", "s = 0"]),
    "moved to another node": (_set("node", lambda d: (d["blocks"]["node"][_senses(d)[0]] + 1) % 6),
                              ["blocks.node", "sensor's own node"]),
    "fed by another SENSE": (_fed_by_sense, ["the edge into block", "fed by a sensor"]),
    "role NONE": (_set("role", lambda d: _code(d, "role", "NONE")), ["blocks.role", "role NONE"]),
    "role LINK": (_set("role", lambda d: _code(d, "role", "LINK")), ["blocks.role", "role LINK"]),
    "kind LINK": (_set("kind", lambda d: _code(d, "kind", "LINK")), ["blocks.kind", "kind LINK"]),
    "kind DELAY": (_set("kind", lambda d: _code(d, "kind", "DELAY")), ["blocks.kind", "kind DELAY"]),
    "source of another state": (_set("source", lambda d: (d["blocks"]["source"][_senses(d)[0]] + 1) % 6),
                                ["blocks.source", "its sensor"]),
    "index set": (_set("index", 0), ["blocks.index", "none (-1)"]),
    "lag set": (_set("lag", 3), ["blocks.lag", "none (-1)"]),
    "value true": (_set("value", True), ["blocks.value", "true"]),
    "5001-digit lag": (_set("lag", "HUGE"), ["more than 4300 digits", "64 bits"]),
    "5001-digit meta horizon": (_meta("horizon", "HUGE"), ["more than 4300 digits", "64 bits"]),
    "meta horizon beyond the limit": (_meta("horizon", 10**6), ["meta.horizon", "32767"]),
    "meta sense_delay beyond the horizon": (_meta("sense_delay", 100), ["meta.sense_delay", "horizon 8"]),
    "meta act_delay beyond the horizon": (_meta("act_delay", 9), ["meta.act_delay", "horizon 8"]),
    "summer port at int32 max": (_summer_port(2**31 - 1), ["edges.dst_port", "2147483647"]),
    "negative summer port": (_summer_port(-7), ["edges.dst_port", "-7"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_check_refuses_a_tampered_graph(graph, tmp_path, capsys, case):
    tamper, words = CASES[case]
    d = copy.deepcopy(graph)
    tamper(d)
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(d).replace('"HUGE"', HUGE))
    capsys.readouterr()
    code = main(["check", str(path)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert all(w in err for w in words), err
    assert len(err) < 600, err


def test_the_untouched_graph_checks(graph, tmp_path, capsys):
    path = tmp_path / "g.json"
    path.write_text(json.dumps(graph))
    assert main(["check", str(path)]) == 0
    assert "memory     " in capsys.readouterr().out
