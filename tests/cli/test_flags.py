"""The command line's spec flags: each command offers the schema's flags (and only those meant for it),
and each value lands where the parameter table says it does in the report JSON."""

import json

import pytest

from mesocircuit.cli import main
from mesocircuit.cli_parser import build_parser
from mesocircuit.pipeline import run
from mesocircuit.spec import SCHEMA
from mesocircuit.spec.flags import flag_keys, spec_from_args
from mesocircuit.spec.values import Boolean

SMALL = ["--plant", "ring", "--horizon", "5", "--quiet"]  # no locality bound: every example value is feasible


def _help(capsys, command) -> str:
    assert main([command, "--help"]) == 0
    return capsys.readouterr().out


def test_compile_and_figures_offer_the_schemas_flags(capsys):
    compile_help, figures_help = _help(capsys, "compile"), _help(capsys, "figures")
    for k in SCHEMA:
        assert (k.flag in compile_help) == (k.commands is None or "compile" in k.commands), k.flag
        assert (k.flag in figures_help) == (k.commands is None or "figures" in k.commands), k.flag
        assert k.dotted in compile_help  # the help names the spec key each flag sets
    assert "--json" not in figures_help and "--quiet" in figures_help
    # a new subcommand that calls add_spec_flags gets every plant, synthesis and compile flag (but those
    # only some commands use, such as --realization, which figures' three methods and sweeps do not take)
    assert {k.flag for k in flag_keys("sweep")} == {k.flag for k in SCHEMA if k.table != "output" and k.commands is None}
    assert "--realization" in _help(capsys, "codegen") and "--realization" not in figures_help


def _report(flags) -> dict:
    args = build_parser().parse_args(["compile", "--plant", "ring", *flags])
    return run(spec_from_args(args, "compile", None)).report


def _at(report: dict, path: str):
    for part in path.split("."):
        report = report[part]
    return report


def _flag(k, value) -> list[str]:
    if isinstance(k.type, Boolean):
        return [k.flag if value else f"--no-{k.flag[2:]}"]
    return [k.flag, value if isinstance(value, str) else json.dumps(value)]


# keys whose report entry is the value itself (the others are explained in the table's notes)
_VERBATIM = [k for k in SCHEMA if k.report and not k.report_note and (k.kinds is None or "ring" in k.kinds)]


@pytest.mark.parametrize("k", _VERBATIM, ids=[k.dotted for k in _VERBATIM])
def test_a_flags_value_shows_where_the_table_says(k):
    needs = ["--refine-order", "2"] if k.table == "refine" and k.name != "order" else []   # [refine] is off without it
    report = _report(SMALL + needs + _flag(k, k.example))
    expected = k.type.read(k.name, k.example)
    assert _at(report, k.report) == pytest.approx(expected), (k.report, _at(report, k.report))


def test_unbounded_values_and_skipped_parts_show_as_null():
    report = _report(["--horizon", "5", "--quiet", "--locality", "none", "--comm-speed", "inf",
                      "--lqr-reference", "false", "--solver", "columnwise", "--nodes", "6"])
    assert report["problem"]["locality"] is None and report["problem"]["comm_speed"] is None
    assert report["cost"]["lqr"] is None and report["cost"]["normalized"] is None
    assert report["synthesis"]["solver"] == "columnwise" and report["problem"]["causal"] is None
    assert report["plant"]["name"] == "ring6" and report["plant"]["nodes"] == 6
    lqr = _report(["--method", "lqr", "--horizon", "5", "--quiet"])
    assert lqr["problem"]["fir"] is None and lqr["synthesis"]["solver"] == "dare"


def test_every_flag_is_read_by_the_spec_not_dropped(capsys):
    # a value no key accepts, given by each flag: each one is refused naming its key and flag (exit 2)
    for k in flag_keys("compile"):
        if isinstance(k.type, Boolean):
            continue
        code = main(["compile", *SMALL, k.flag, "{a = 1}" if k.table != "output" else ""])
        err = capsys.readouterr().err
        assert code == 2 and k.dotted in err and f"by {k.flag}" in err, (k.flag, err)
