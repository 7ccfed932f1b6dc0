"""The command line's spec flags, generated from the schema: one flag per key (booleans as --x/--no-x,
everything else as text read by the key's type, exactly as `Spec.with_values` reads it), and the Spec a
command's flags and optional spec file describe. A key with an environment variable (`Key.env`: the Dask
scheduler's MESOCIRCUIT_SCHEDULER) takes its value from there when the flag is absent. Standard library only (`mesocircuit --help`)."""

from __future__ import annotations

import argparse
import os

from mesocircuit.spec.schema import PLANT_KINDS, SCHEMA, TABLES, Key, default_text
from mesocircuit.spec.values import Boolean, Word

__all__ = ["add_spec_flags", "spec_from_args", "flag_keys"]

_GROUPS = {"plant": "plant", "synthesis": "synthesis", "refine": "controller refinement", "compile": "compile",
           "output": "output files"}


def flag_keys(command: str) -> tuple[Key, ...]:
    """The keys that `command` ("compile", "figures", ...) takes as flags."""
    return tuple(k for k in SCHEMA if k.flag and (k.commands is None or command in k.commands))


def _help(k: Key) -> str:
    kinds = f", {'/'.join(k.kinds)} only" if k.kinds and k.table == "plant" and len(k.kinds) < 4 else ""
    value = "" if isinstance(k.type, (Boolean, Word)) else f"{k.type.doc}; "
    default = "" if k.table == "output" else f"default {default_text(k)}; "
    return f"{k.help} ({value}{default}spec key {k.dotted}{kinds})".replace("%", "%%")


def add_spec_flags(parser: argparse.ArgumentParser, command: str) -> None:
    """Add the flags of every schema key `command` takes, grouped by table; each dest is the key name."""
    keys = flag_keys(command)
    for table in TABLES:
        group = None
        for k in (k for k in keys if k.table == table):
            group = group or parser.add_argument_group(_GROUPS[table])
            if isinstance(k.type, Boolean):
                group.add_argument(k.flag, dest=k.dest, action=argparse.BooleanOptionalAction, default=None,
                                   help=_help(k))
            else:
                metavar = "{" + ",".join(k.type.options) + "}" if isinstance(k.type, Word) else None
                group.add_argument(k.flag, dest=k.dest, metavar=metavar, help=_help(k))


def spec_from_args(args: argparse.Namespace, command: str, spec_path=None):
    """The Spec of a command line: the spec file (if any; a shipped example's name such as
    "paper_ring" where no file of that name exists) with the flags' values on top, each text read
    as `Spec.with_values` reads it. A refusal names the key and the flag ("value given by --horizon")."""
    from mesocircuit.core.errors import InputError
    from mesocircuit.spec.build import IMPLIES_KIND, apply, blank, read_texts
    from mesocircuit.spec.parse import load_spec

    texts, switches, given_by = {}, {}, {}
    for k in flag_keys(command):
        value, phrase = getattr(args, k.dest, None), f"by {k.flag}"
        if value is None and k.env and os.environ.get(k.env, "").strip():
            value, phrase = os.environ[k.env].strip(), f"by the environment variable {k.env}"
        if value is None:
            if k.cli_default is None:
                continue
            value = k.cli_default
        given_by[k.dest] = phrase
        (texts if isinstance(value, str) else switches)[k.dest] = value
    if not spec_path and "kind" not in texts and not any(name in texts for name in IMPLIES_KIND):
        # the kind is required (--help, and [plant] in a spec file): never run a default ring silently
        cmd = getattr(args, "command", None) or command
        raise InputError(f"no plant given: name a spec file or a shipped example (e.g. 'mesocircuit {cmd} "
                         f"paper_ring'; 'mesocircuit examples' lists them), or give --plant "
                         f"{{{','.join(PLANT_KINDS)}}}")
    if spec_path:
        from mesocircuit.examples import resolve_spec_path

        spec_path = resolve_spec_path(spec_path)  # a file that exists wins, else a shipped example's name
    base = load_spec(spec_path) if spec_path else blank("<flags>")
    return apply(base, {**read_texts(texts), **switches}, given_by)
