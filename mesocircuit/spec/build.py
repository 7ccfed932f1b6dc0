"""From the raw tables of a spec (as TOML gives them, or as flags and `with_values` change them) to a
frozen `Spec`: every value is checked by its key's type and the library's own check for that key alone,
so a refusal is reported at the key that caused it, with its line (or with the flag that gave it)."""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Iterable, Mapping

from mesocircuit.core.errors import InputError, SpecError
from mesocircuit.core.methods import Method
from mesocircuit.spec.schema import (PLANT_KINDS, REQUIRED, SCHEMA, TABLES, Key, applies, default_for, key,
                                     keys_of, lookup)
from mesocircuit.spec.values import KeyProblem, check_64_bits, close_match

if TYPE_CHECKING:  # the heavy types are imported only when a spec is built
    from mesocircuit.spec.locate import Locator
    from mesocircuit.synthesis.plant import Plant
    from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem
    from mesocircuit.synthesis.refine import RefineProblem

__all__ = ["Spec", "build", "apply", "blank", "read_texts", "spec_from_options", "route", "parse_assignments"]

OVERRIDE = "as an override"


@dataclass(frozen=True, eq=False)
class Spec:
    """A validated spec: the plant, the synthesis problem, the run settings, the compile tolerance
    (relative to the largest gain) and the requested output paths (``json``, ``dot``, ``svg``,
    ``maps``; a spec file's are relative to its folder, a flag's to the working directory). `source` says where it came from;
    `values` holds every key's checked value (given or default), by dotted name."""

    plant: "Plant"
    problem: "SynthesisProblem"
    settings: "RunSettings"
    compile_tol: float
    outputs: Mapping[str, Path]
    source: str
    values: Mapping[str, Any] = field(repr=False, default_factory=lambda: MappingProxyType({}))
    tables: Mapping[str, Mapping[str, Any]] = field(repr=False, default_factory=lambda: MappingProxyType({}))
    given_by: Mapping[str, str] = field(repr=False, default_factory=lambda: MappingProxyType({}))
    _locator: "Locator | None" = field(repr=False, default=None)
    refine: "RefineProblem | None" = None    # the [refine] table: controller refinement, None when off

    @property
    def realization(self) -> str | None:
        """The spec's synthesis.realization (None: the method's default; patch for SLS)."""
        return self.values.get("synthesis.realization")

    def __repr__(self) -> str:  # one line (mesocircuit.notebook); .values holds every key
        from mesocircuit.notebook import one_line, problem_repr

        if self.plant is None:
            return one_line("Spec", [repr(self.source), "not built"])
        outputs = ", ".join(sorted(self.outputs)) or "none"
        problem = problem_repr(self.problem)[len("SynthesisProblem("):-1]
        return one_line("Spec", [repr(self.source), self.plant.name, problem, f"tol {self.compile_tol:g}",
                                 f"outputs {outputs}"])

    def with_overrides(self, **overrides) -> "Spec":
        """A new Spec with some values replaced by Python values (a CLI's flags win over the file). Keys
        are the spec's key names, short ("horizon") or dotted ("synthesis.horizon"); ``compile_tol`` is
        ``tol``. None means "not given": the spec's value stays; to lift a bound write locality="none"
        or comm_speed="inf". Changing `kind` keeps only the plant keys the new kind understands."""
        return apply(self, overrides)

    def with_values(self, values: Mapping[str, str] | Iterable[str], given_by: Mapping[str, str] | None = None
                    ) -> "Spec":
        """A new Spec with values given as text, read exactly as the command line reads its flags:
        ``spec.with_values({"locality": "3", "comm_speed": "inf"})`` or ``with_values(["locality=3"])``.
        `given_by` says where each value came from, for error messages (e.g. {"locality": "by --vary"});
        by default a refusal says the value was given as an override."""
        texts = parse_assignments(values) if not isinstance(values, Mapping) else values
        return apply(self, read_texts(texts), given_by or {})


def read_texts(texts: Mapping[str, str]) -> dict[str, Any]:
    """Text values (flags, KEY=VALUE) as the values a TOML file would hold, each read by its key's type."""
    raw = {}
    for name, text in texts.items():
        k = _known(name)
        if not isinstance(text, str):
            raise SpecError(f"a text value is needed for {name}, got {text!r}; use with_overrides for Python "
                            f"values", key=k.dotted)
        raw[name] = k.type.from_text(text)
    return raw


def apply(base: "Spec", raw: Mapping[str, Any], given_by: Mapping[str, str] | None = None) -> "Spec":
    """`base` with the values in `raw` (by key name; None: not given) on top. `given_by` (by key name)
    says where a value came from ("by --horizon"); unnamed ones were given as an override."""
    changes = route(raw)
    if not any(changes.values()) and base.plant is not None:
        return base
    tables = {name: dict(base.tables.get(name, {})) for name in TABLES}
    _merge(tables, changes)
    phrases = dict(base.given_by)
    named = {_known(n).dotted: phrase for n, phrase in (given_by or {}).items()}
    for table, values in changes.items():
        for name in values:
            dotted = f"{table}.{name}"
            phrases[dotted] = named.get(dotted, f"{OVERRIDE}, not in {base.source}")
    return build(tables, base.source, base._locator, phrases)


def parse_assignments(items: Iterable[str]) -> dict[str, str]:
    """["locality=3", "comm_speed=inf"] -> {"locality": "3", "comm_speed": "inf"}."""
    out = {}
    for item in items:
        name, sep, text = str(item).partition("=")
        if not sep or not name.strip():
            raise SpecError(f"'{item}' is not KEY=VALUE (for example locality=3)")
        out[name.strip()] = text.strip()
    return out


def _known(name: str) -> Key:
    k = lookup(name)
    if k is None:
        known = [k.name for k in SCHEMA] + ["compile_tol"]
        raise SpecError(f"unknown option '{name}'{close_match(name, known)}; options are the spec keys: "
                        f"{', '.join(k.name for k in SCHEMA)}", key=name)
    return k


def route(options: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Python values by key name -> {table: {key: value}}; None values are dropped ("not given")."""
    out: dict[str, dict[str, Any]] = {name: {} for name in TABLES}
    for name, value in options.items():
        k = _known(name)
        if value is not None:
            out[k.table][k.name] = value
    return out


# plant keys that only one kind understands: giving one without a kind implies that kind
# (--matrices FILE is a matrices plant, --edges a graph), so no one is told to remove the key they meant
IMPLIES_KIND = {"file": "matrices", "edges": "graph", "edges_file": "graph"}


def _implied_kind(tables: Mapping[str, Mapping[str, Any]], changes: Mapping[str, Mapping[str, Any]]) -> str | None:
    plant = changes["plant"]
    if "kind" in plant:
        return None
    implied = {IMPLIES_KIND[n] for n in plant if n in IMPLIES_KIND}
    current = tables["plant"].get("kind")
    if len(implied) != 1 or current in implied:
        return None
    return implied.pop()


def _merge(tables: dict[str, dict[str, Any]], changes: dict[str, dict[str, Any]]) -> None:
    implied = _implied_kind(tables, changes)
    if implied is not None:
        changes = {**changes, "plant": {**changes["plant"], "kind": implied}}
    new_kind = changes["plant"].get("kind")
    if isinstance(new_kind, str):
        new_kind = new_kind.strip().lower()
    if new_kind is not None and new_kind != tables["plant"].get("kind"):
        tables["plant"] = {n: v for n, v in tables["plant"].items() if new_kind in PLANT_KINDS
                           and applies(key(f"plant.{n}"), new_kind)}
    for name, values in changes.items():
        tables[name].update(values)


def spec_from_options(source: str = "<options>", **options) -> Spec:
    """A Spec from keyword options alone, starting from the paper's ring and the default problem.

    The options are the spec's key names, as `Spec.with_overrides` takes them (e.g. ``kind``,
    ``nodes``, ``actuated``, ``method``, ``horizon``, ``locality``, ``comm_speed``, ``tol``);
    None values are ignored. Every value is checked as a spec file's would be.

    Parameters
    ----------
    source : str, default "<options>"
        Where the spec came from, for messages and reports.
    **options
        Spec keys and their Python values (short names such as ``horizon`` or dotted ones such
        as ``synthesis.horizon``).

    Returns
    -------
    Spec
        The validated spec, as `load_spec` returns it; its ``source`` is `source`.

    Raises
    ------
    SpecError
        An unknown option, or a value of the wrong type or out of range (the message names the
        key).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> spec = mc.spec_from_options(horizon=10, locality=1, comm_speed=1)
    >>> spec.plant.name, spec.problem.horizon, spec.problem.locality
    ('ring8', 10, 1)
    >>> mc.spec_from_options(kind="chain", nodes=5).plant.n_nodes
    5
    """
    return apply(blank(source), options)


def blank(source: str) -> Spec:
    """An unbuilt stand-in whose tables hold only kind = "ring": the base that `apply` builds on."""
    tables = MappingProxyType({"plant": MappingProxyType({"kind": "ring"})})
    return Spec(plant=None, problem=None, settings=None, compile_tol=0.0, outputs=MappingProxyType({}),
                source=source, tables=tables)


# ---------------------------------------------------------------- building

class _Context:
    """Turns a problem at (table, key) into a SpecError with the key's line, or with what gave it."""

    def __init__(self, locator, given_by: Mapping[str, str], source: str):
        self.locator, self.given_by, self.source = locator, given_by, source

    def error(self, table: str, name: str, message: str) -> SpecError:
        dotted = f"{table}.{name}"
        if dotted in self.given_by:
            return SpecError(f"{message} (value given {self.given_by[dotted]})", key=dotted)
        line = None if self.locator is None else self.locator.key_line(table, name)
        return SpecError(message, key=dotted, line=line)

    @contextlib.contextmanager
    def blame(self, table: str, name: str):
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
            _library_check(k, value)
            return value


# keys bounded by the horizon (0 <= a, s <= T): checked alone first, then against the spec's horizon
_WITHIN_HORIZON = ("act_delay", "sense_delay")


def _library_check(k: Key, value) -> None:
    if k.field.startswith("SynthesisProblem."):
        from mesocircuit.synthesis.problem import SynthesisProblem

        alone = {k.name: value}
        if k.name in _WITHIN_HORIZON and isinstance(value, int) and value >= 1:
            alone["horizon"] = value  # the real horizon is known once every key is read (build)
        SynthesisProblem(**alone)
    elif k.field.startswith("RunSettings."):
        from mesocircuit.synthesis.problem import RunSettings

        RunSettings(**{k.name: value})
    elif k.dotted == "compile.tol":
        from mesocircuit.realizations.compile import check_tol

        check_tol(value)  # an InputError, reported at the key by _Context.blame


def build(tables: Mapping[str, Mapping[str, Any]], source: str, locator, given_by: Mapping[str, str]) -> Spec:
    from mesocircuit.spec.plants import build_plant
    from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem
    from mesocircuit.synthesis.scale import check_growth
    from mesocircuit.synthesis.weights import weight_matrices

    ctx = _Context(locator, given_by, source)
    tables = {name: dict(tables.get(name, {})) for name in TABLES}
    _refuse_file_only_keys(tables, given_by, ctx)
    values: dict[str, Any] = {}
    kind, plant_values = _plant_values(tables["plant"], ctx)
    _relative_to_spec(plant_values, source, given_by)
    values["plant.kind"] = kind
    values.update({f"plant.{n}": v for n, v in plant_values.items()})
    _refuse_before_building(kind, plant_values, tables["synthesis"], ctx)
    plant = build_plant(kind, plant_values, lambda name: ctx.blame("plant", name))

    chosen = {name: ctx.read(key(f"synthesis.{name}"), raw) for name, raw in tables["synthesis"].items()}
    by_field = {"SynthesisProblem": {}, "RunSettings": {}, "Spec": {}}
    for name, value in chosen.items():
        by_field[key(f"synthesis.{name}").field.split(".")[0]][name] = value
    horizon = by_field["SynthesisProblem"].get("horizon", default_for(key("synthesis.horizon")))
    for name in _WITHIN_HORIZON:
        if name in chosen:
            with ctx.blame("synthesis", name):
                SynthesisProblem(horizon=horizon, **{name: chosen[name]})
    problem = SynthesisProblem(**by_field["SynthesisProblem"])
    if problem.method != Method.LQR:  # LQR's loop is stable: nothing grows over its listed horizon
        with ctx.blame("synthesis", "horizon"):
            check_growth(plant.A, problem.T)
    settings = RunSettings(**by_field["RunSettings"])
    if "realization" in chosen:   # one the method has (patch, wires, ... realize SLS only)
        from mesocircuit.core.methods import realization_of

        try:
            realization_of(chosen["realization"], problem.method, where="realization")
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
    for k in keys_of("synthesis"):
        values[k.dotted] = chosen.get(k.name, default_for(k))

    refine = _refine(tables["refine"], problem, chosen, ctx)
    for k in keys_of("refine"):
        values[k.dotted] = getattr(refine, k.name) if refine is not None else default_for(k)

    tol_key = key("compile.tol")
    tol = ctx.read(tol_key, tables["compile"]["tol"]) if "tol" in tables["compile"] else tol_key.default
    values["compile.tol"] = float(tol)
    for name in ("partitions", "workers", "graph_dir"):   # the partitioned compile (mesocircuit/partition/)
        k = key(f"compile.{name}")
        value = ctx.read(k, tables["compile"][name]) if name in tables["compile"] else None
        if name != "graph_dir" and value is not None and value < 1:
            raise ctx.error("compile", name, f"{name} must be at least 1, got {value}")
        values[k.dotted] = value
    for name in ("workers", "graph_dir"):
        if values[f"compile.{name}"] is not None and values["compile.partitions"] is None:
            raise ctx.error("compile", name, f"compile.{name} is for the partitioned compile; give compile.partitions "
                                             f"(--partitions P) too, or drop it")
    outputs = {k.name: ctx.read(k, tables["output"][k.name]) for k in keys_of("output") if k.name in tables["output"]}
    _outputs_inside_spec(outputs, source, ctx)
    values.update({k.dotted: outputs.get(k.name) for k in keys_of("output")})
    frozen = MappingProxyType({name: MappingProxyType(t) for name, t in tables.items()})
    return Spec(plant=plant, problem=problem, settings=settings, compile_tol=float(tol),
                outputs=MappingProxyType(outputs), source=source, values=MappingProxyType(values), tables=frozen,
                given_by=MappingProxyType(dict(given_by)), _locator=locator, refine=refine)


def _refine(table: Mapping[str, Any], problem, chosen: Mapping[str, Any], ctx: "_Context"):
    """The [refine] table as a RefineProblem (None when refine.order is not given), for a state-feedback SLS
    problem only; each value is checked by RefineProblem at its own key."""
    from mesocircuit.synthesis.refine import RefineProblem

    given = {name: ctx.read(key(f"refine.{name}"), raw) for name, raw in table.items()}
    if not given:
        return None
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


def _outputs_inside_spec(outputs: dict, source: str, ctx: "_Context") -> None:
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


def _refuse_file_only_keys(tables: Mapping[str, Mapping[str, Any]], given_by: Mapping[str, str], ctx) -> None:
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


def _relative_to_spec(plant_values: dict, source: str, given_by: Mapping[str, str]) -> None:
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


def _refuse_before_building(kind: str, plant_values: dict, synthesis: Mapping[str, Any], ctx) -> None:
    """The size guard (compiler/size.py) from the network's sizes and the problem, before a large built-in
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


def _plant_values(table: Mapping[str, Any], ctx: _Context) -> tuple[str, dict[str, Any]]:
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
