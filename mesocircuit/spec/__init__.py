"""TOML spec files: one file names the plant, the synthesis problem and its run settings, the compile
tolerance and the output paths; `load_spec` / `parse_spec` turn it into a frozen `Spec`.

The keys are declared once in `schema.SCHEMA` (see docs/SPEC.md); the parser, the command line's flags
and the README's parameter table are read from it. Every complaint is a SpecError naming the key
(``table.key``) and the line it sits on, or the flag that gave the value. A CLI that mixes a spec with
flags calls `Spec.with_values` (text, read as flags are) or `Spec.with_overrides` (Python values).
Importing this package is light (no networkx, scipy or solvers); they load when a spec is built.
"""

from mesocircuit.spec.build import Spec, parse_assignments, spec_from_options
from mesocircuit.spec.parse import load_spec, parse_spec
from mesocircuit.spec.schema import PLANT_KINDS, SCHEMA, Key, parameter_table

__all__ = ["Spec", "load_spec", "parse_spec", "spec_from_options", "parse_assignments", "MAX_NODES",
           "PLANT_KINDS", "SCHEMA", "Key", "parameter_table"]


def __getattr__(name):
    if name == "MAX_NODES":  # lives with the plant builders (the synthesis stack), loaded on first use
        from mesocircuit.spec.plants import MAX_NODES

        return MAX_NODES
    raise AttributeError(f"module 'mesocircuit.spec' has no attribute {name!r}")
