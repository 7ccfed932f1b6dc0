"""Reading one spec key: its value checked by the key's type and by the library's own check for that
key alone, and any problem turned into a SpecError at that key, with its line in the spec file or with
what gave it (a flag, an override)."""

from __future__ import annotations

import contextlib
from typing import Mapping

from mesocircuit.core.errors import InputError, SpecError
from mesocircuit.spec.schema import Key
from mesocircuit.spec.values import KeyProblem, check_64_bits

__all__ = ["KeyContext", "library_check", "WITHIN_HORIZON"]


class KeyContext:
    """Turns a problem at (table, key) into a SpecError with the key's line, or with what gave it;
    `locator` finds a key's line in the spec file, `given_by` says what gave a value (by dotted key)."""

    def __init__(self, locator, given_by: Mapping[str, str], source: str):
        self.locator, self.given_by, self.source = locator, given_by, source

    def error(self, table: str, name: str, message: str) -> SpecError:
        """The SpecError of `message` at key `table`.`name`: with what gave the value, else its line."""
        dotted = f"{table}.{name}"
        if dotted in self.given_by:
            return SpecError(f"{message} (value given {self.given_by[dotted]})", key=dotted)
        line = None if self.locator is None else self.locator.key_line(table, name)
        return SpecError(message, key=dotted, line=line)

    @contextlib.contextmanager
    def blame(self, table: str, name: str):
        """Within it, a KeyProblem or InputError becomes the SpecError at key `table`.`name`."""
        try:
            yield
        except SpecError:
            raise
        except (KeyProblem, InputError) as exc:
            raise self.error(table, name, str(exc)) from None

    def read(self, k: Key, raw):
        """The checked value of one key: 64-bit integers, its type, then the library's check of it alone."""
        with self.blame(k.table, k.name):
            check_64_bits(k.name, raw)
            value = k.type.read(k.name, raw)
            library_check(k, value)
            return value


# keys bounded by the horizon (0 <= a, s <= T): checked alone first, then against the spec's horizon
WITHIN_HORIZON = ("act_delay", "sense_delay")


def library_check(k: Key, value) -> None:
    """The library's own check of key `k`'s `value` alone (the dataclass or function that takes it)."""
    if k.field.startswith("SynthesisProblem."):
        from mesocircuit.synthesis.problem import SynthesisProblem

        alone = {k.name: value}
        if k.name in WITHIN_HORIZON and isinstance(value, int) and value >= 1:
            alone["horizon"] = value  # the real horizon is known once every key is read (build)
        SynthesisProblem(**alone)
    elif k.field.startswith("RunSettings."):
        from mesocircuit.synthesis.problem import RunSettings

        RunSettings(**{k.name: value})
    elif k.dotted == "compile.tol":
        from mesocircuit.realizations.compile import check_tol

        check_tol(value)  # an InputError, reported at the key by KeyContext.blame
