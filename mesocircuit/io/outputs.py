"""The files a command writes: their paths checked before any work (each named by the flag or spec key
that gave it; no two the same file, none of the files the run reads: `run_inputs`) and written as one
unit (all or none).
Every command module (cli.py, experiments/commands.py, experiments/compare.py) uses these, so none of
them imports another for it."""

from __future__ import annotations

import os
from pathlib import Path

from mesocircuit.core.display import display_path
from mesocircuit.core.errors import InputError

__all__ = ["check_outputs", "write_all", "run_inputs", "spec_folder_outputs"]


def write_all(payloads: dict, inside: dict | None = None) -> None:
    """Write every output only after all of them were produced, as one unit (all or none); `inside`
    (path -> folder) names the outputs that must stay in a folder (a spec's), checked again at the move."""
    from mesocircuit.io.atomic import atomic_write_all

    atomic_write_all(payloads, inside=inside)


def spec_folder_outputs(spec, keys) -> dict:
    """The spec's [output] keys among `keys` that came from the spec file itself (not from a flag or an
    override), each mapped to the spec's folder: those must stay inside it (real locations compared)."""
    if not spec.source or not Path(spec.source).is_file():
        return {}
    folder = Path(spec.source).parent
    return {key: folder for key in spec.outputs if key in keys and f"output.{key}" not in spec.given_by}


def check_outputs(outputs: dict, labels: dict | None = None, inputs: dict | None = None,
                  inside: dict | None = None) -> None:
    """Refuse unwritable or clashing output paths before any work, each named by its flag (or by
    the spec key it came from, in `labels`), any output that is one of the run's `inputs`
    (label -> path: the spec, plant and edge files, a graph JSON), and any output (by key in `inside`)
    whose real location leaves the folder given for it."""
    from mesocircuit.io.output_paths import check_output_path, refuse_inputs

    seen = {}
    named = {}
    for key, path in outputs.items():
        flag = (labels or {}).get(key, f"--{key.replace('_', '-')}")
        check_output_path(path, what=flag, inside=(inside or {}).get(key))
        where = os.path.abspath(path)
        if where in seen:
            raise InputError(f"{seen[where]} and {flag} both write {display_path(path)}; give each output its own "
                             f"file")
        seen[where] = flag
        named[flag] = path
    if inputs:
        refuse_inputs(named, inputs)


# the plant keys that name files a run reads (spec/schema.py)
_INPUT_KEYS = (("plant.file", "plant file"), ("plant.edges_file", "edge file"), ("plant.edges", "edge file"))


def run_inputs(spec) -> dict[str, Path]:
    """The files a run of `spec` reads, by what they are: the spec file and every plant data file it
    names (resolved as the run resolves them). No output may be one of them."""
    inputs = {}
    if spec.source and Path(spec.source).is_file():
        inputs["spec"] = Path(spec.source)
    for dotted, what in _INPUT_KEYS:
        value = spec.values.get(dotted)
        if isinstance(value, Path) or (isinstance(value, str) and dotted != "plant.edges"):
            inputs[f"{what} ({dotted})"] = Path(value)
    return inputs
