"""The checks of a spec that span keys or touch the file system, each refused at the key that caused
it (key_context.py): the plant table's keys for its kind, data files relative to the spec, keys that
may not come from a file, the size guard before a large network is built, the [synthesis] choices
that must fit each other, the [refine] table and the [output] paths kept inside the spec's folder."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.spec.key_context import KeyContext
from mesocircuit.spec.schema import PLANT_KINDS, REQUIRED, applies, default_for, key, keys_of, lookup

__all__ = ["plant_values_of", "relative_to_spec", "refuse_file_only_keys", "refuse_before_building",
           "check_synthesis_choices", "refine_problem", "outputs_inside_spec"]


def check_synthesis_choices(chosen: Mapping[str, Any], plant, problem, ctx: KeyContext) -> None:
    """The [synthesis] values that must fit each other and the plant (a realization the method has, the
    noises and sensed nodes of output feedback and only there, weights of the plant's shape, a connected
    plant without a locality bound), each refused at its own key."""
    from mesocircuit.synthesis.problem import SynthesisProblem
    from mesocircuit.synthesis.weights import weight_matrices

    if "realization" in chosen:   # one the method has (patch, wires, ... realize SLS only; a plugin's, its method)
        from mesocircuit.realizations.base import realization_for

        try:
            realization_for(problem.method, chosen["realization"])
        except ValueError as exc:
            raise ctx.error("synthesis", "realization", str(exc)) from None
    if chosen.get("measurement_noise", 0.0) < 0:
        raise ctx.error("synthesis", "measurement_noise", f"measurement_noise must be >= 0 (sigma_v; 0: exact "
                                                          f"measurements), got {chosen['measurement_noise']}")
    if chosen.get("process_noise", 1.0) <= 0:
        raise ctx.error("synthesis", "process_noise", f"process_noise must be > 0 (sigma_w), got "
                                                      f"{chosen['process_noise']}")
    for name, symbol in (("process_noise", "sigma_w"), ("measurement_noise", "sigma_v")):
        if name in chosen:   # the safe range (synthesis/scale.py), named at its key
            from mesocircuit.synthesis.scale import check_noise

            try:
                check_noise(f"{name} {symbol}", float(chosen[name]))
            except InputError as exc:
                raise ctx.error("synthesis", name, str(exc)) from None
    sensed = chosen.get("sensed")
    if isinstance(sensed, str) and sensed not in ("all", "even", "odd"):
        raise ctx.error("synthesis", "sensed", f"sensed must be \"all\", \"even\", \"odd\" or a list of 0-based "
                                               f"nodes such as [0, 2, 5], got {sensed[:40]!r}")
    if isinstance(sensed, list) and (not sensed or min(sensed) < 0 or max(sensed) >= plant.n_nodes):
        raise ctx.error("synthesis", "sensed", f"sensed must list at least one node, each in 0..{plant.n_nodes - 1} "
                                               f"(0-based), got {sensed[:8]}")
    if chosen.get("feedback", "state") != "output":
        for name in ("sensed", "measurement_noise", "process_noise", "parametrization"):
            if name in chosen:
                raise ctx.error("synthesis", name, f"{name} applies to output feedback only; set feedback = "
                                                   f"\"output\" (--feedback output) or remove it")
    for name in ("state_weight", "input_weight"):
        if name in chosen and not isinstance(chosen[name], float):
            with ctx.blame("synthesis", name):  # the shape is checked against the plant
                weight_matrices(plant, SynthesisProblem(**{name: chosen[name]}))
    if problem.method != Method.LQR and problem.locality is None and not plant.is_connected():
        try:
            plant.require_connected("synthesis without a locality bound (locality = \"none\")")
        except InputError as exc:
            raise ctx.error("synthesis", "locality", f"{exc}; or set locality to a number of hops") from None


def refine_problem(table: Mapping[str, Any], problem, chosen: Mapping[str, Any], ctx: KeyContext):
    """The [refine] table as a RefineProblem (None when refine.order is not given), for a state-feedback SLS
    problem only; each value is checked by RefineProblem at its own key."""
    given = {name: ctx.read(key(f"refine.{name}"), raw) for name, raw in table.items()}
    if not given:
        return None
    from mesocircuit.synthesis.refine import RefineProblem  # only a spec that refines loads the refinement
    if "order" not in given:
        name = sorted(given)[0]
        raise ctx.error("refine", name, f"refine.{name} sets up controller refinement, which refine.order turns on; "
                                        f"give the controller's order (--refine-order 2) or remove refine.{name}")
    if problem.method != Method.SLS or chosen.get("feedback", "state") == "output":
        raise ctx.error("refine", "order", "controller refinement starts from state-feedback SLS maps; set "
                                           "method = \"sls\" (and feedback = \"state\") or remove refine.order")
    for name in given:
        with ctx.blame("refine", name):
            RefineProblem(**{"order": given.get("order", 1), name: given[name]})
    return RefineProblem(**given)


def outputs_inside_spec(outputs: dict, source: str, ctx: KeyContext) -> None:
    """An [output] path from a spec file stays inside the spec's folder: relative to it, never absolute
    and never through '..' (a spec from elsewhere cannot write over ~/.bashrc); a flag or an override
    (recorded in given_by) may name any path, relative to the working directory."""
    spec_dir = Path(source).parent if Path(source).is_file() else None
    for name, value in outputs.items():
        if f"output.{name}" in ctx.given_by:
            continue
        if value.is_absolute() or ".." in value.parts:
            raise ctx.error("output", name, f"output.{name} = {str(value)!r} leaves the spec's folder; a spec may "
                                            f"only write inside its folder (a relative path without '..'); give "
                                            f"the path on the command line instead (--{name.replace('_', '-')})")
        if spec_dir is not None:
            outputs[name] = spec_dir / value
            real_dir = os.path.realpath(spec_dir)   # a symbolic link on the way must not lead out either
            real = os.path.join(os.path.realpath(outputs[name].parent), outputs[name].name)
            if os.path.commonpath([real_dir, real]) != real_dir:
                raise ctx.error("output", name, f"output.{name} = {str(value)!r} leads to {real!r} through a "
                                                f"symbolic link, outside the spec's folder; a spec may only write "
                                                f"inside its folder; give the path on the command line instead "
                                                f"(--{name.replace('_', '-')})")


def refuse_file_only_keys(tables: Mapping[str, Mapping[str, Any]], given_by: Mapping[str, str], ctx) -> None:
    """A key that may not come from a file (it picks a network endpoint: schema.Key.in_files) is refused
    unless the command line, the environment or Python code gave it (those are recorded in given_by)."""
    for table, values in tables.items():
        for name in values:
            k = lookup(f"{table}.{name}")
            if k is not None and k.table == table and not k.in_files and k.dotted not in given_by:
                env = f" or the environment variable {k.env}" if k.env else ""
                raise ctx.error(table, name, f"{name} cannot be given in a spec file: it picks a network endpoint, "
                                             f"and a Dask client unpickles whatever that cluster returns, so a data "
                                             f"file could make this machine run code; remove it and give the "
                                             f"address with {k.flag}{env}")


def relative_to_spec(plant_values: dict, source: str, given_by: Mapping[str, str]) -> None:
    """A relative data file named in a spec file is relative to that file (one named by a flag, to
    the working directory)."""
    spec_dir = Path(source).parent
    if not Path(source).is_file():
        return
    for name in ("file", "edges_file", "edges"):
        value = plant_values.get(name)
        if isinstance(value, Path) and not value.is_absolute() and f"plant.{name}" not in given_by:
            plant_values[name] = spec_dir / value


# a built-in network of at least this many nodes gets the size guard before it is built
_EARLY_GUARD_NODES = 10**4


def refuse_before_building(kind: str, plant_values: dict, synthesis: Mapping[str, Any], ctx) -> None:
    """The size guard (realizations/size.py) from the network's sizes and the problem, before a large built-in
    network is built (a 10^6-node grid takes minutes and GB to build). Values that do not make a problem are
    left to the checks below, which name their key."""
    from mesocircuit.realizations.size import SHAPE_KINDS, check_size_before_building
    from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem

    if kind not in SHAPE_KINDS:
        return
    size = plant_values.get("nodes") if kind != "grid" else plant_values.get("rows")
    if not isinstance(size, int) or isinstance(size, bool):
        return
    cols = plant_values.get("cols") if kind == "grid" else 1
    nodes = size * (size if cols is None else cols) if kind == "grid" else size
    from mesocircuit.spec.plants import MAX_NODES

    if not isinstance(nodes, int) or not _EARLY_GUARD_NODES <= nodes <= MAX_NODES:
        return   # small, or refused by the builder with its own message
    try:
        chosen = {name: ctx.read(key(f"synthesis.{name}"), raw) for name, raw in synthesis.items()}
        fields = {"SynthesisProblem": {}, "RunSettings": {}, "Spec": {}}
        for name, value in chosen.items():
            fields[key(f"synthesis.{name}").field.split(".")[0]][name] = value
        problem = SynthesisProblem(**fields["SynthesisProblem"])
        settings = RunSettings(**fields["RunSettings"])
    except InputError:
        return   # reported, with its key, where the problem is built
    check_size_before_building(kind, plant_values, problem, settings)


def plant_values_of(table: Mapping[str, Any], ctx: KeyContext) -> tuple[str, dict[str, Any]]:
    """(kind, {key: checked value or default}) of the [plant] table: the keys its kind understands."""
    kinds = ", ".join(repr(k) for k in PLANT_KINDS)
    if "kind" not in table:
        raise ctx.error("plant", "kind", f"[plant] needs kind = one of {kinds}")
    kind = ctx.read(key("plant.kind"), table["kind"])
    understood = [k.name for k in keys_of("plant") if k.name != "kind" and applies(k, kind)]
    for name in table:
        if name != "kind" and name not in understood:
            raise ctx.error("plant", name, f"key '{name}' does not apply to kind '{kind}' (it understands "
                                           f"{', '.join(understood)}); remove it")
    values = {}
    for name in understood:
        k = key(f"plant.{name}")
        if name in table:
            values[name] = ctx.read(k, table[name])
        elif default_for(k, kind) is REQUIRED and any(key(f"plant.{o}").instead_of == name for o in table
                                                       if o != "kind" and lookup(f"plant.{o}") is not None):
            values[name] = None  # another key stands in for it (edges_file for edges)
        elif default_for(k, kind) is REQUIRED:
            origin = f" (given {ctx.given_by['plant.kind']})" if "plant.kind" in ctx.given_by else ""
            flag = f"; on the command line: {k.flag}" if k.flag else ""
            raise ctx.error("plant", name, f"kind = '{kind}'{origin} needs {name} = <{k.type.doc}> ({k.help}){flag}")
        else:
            values[name] = default_for(k, kind)
    return kind, values
