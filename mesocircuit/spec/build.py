"""From the raw tables of a spec (as TOML gives them, or as flags and `with_values` change them) to a
frozen `Spec`: every value is checked by its key's type and the library's own check for that key alone,
so a refusal is reported at the key that caused it, with its line (or with the flag that gave it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Iterable, Mapping

from mesocircuit.core.display import one_line
from mesocircuit.core.errors import SpecError
from mesocircuit.core.methods import Method
from mesocircuit.spec.key_context import WITHIN_HORIZON, KeyContext
from mesocircuit.spec.schema import PLANT_KINDS, SCHEMA, TABLES, Key, applies, default_for, key, keys_of, lookup
from mesocircuit.spec.table_checks import (check_synthesis_choices, outputs_inside_spec, plant_values_of,
                                           refine_problem, refuse_before_building, refuse_file_only_keys,
                                           relative_to_spec)
from mesocircuit.spec.values import close_match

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

    def __repr__(self) -> str:  # one line (core/display.py); .values holds every key
        from mesocircuit.synthesis.display import problem_repr   # here: the synthesis package is heavy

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


def build(tables: Mapping[str, Mapping[str, Any]], source: str, locator, given_by: Mapping[str, str]) -> Spec:
    """The Spec of raw `tables` from `source`: every key read and checked where it is (`locator` finds its
    line, `given_by` what gave it), the plant built, the problem, settings, tolerance and outputs."""
    from mesocircuit.spec.plants import build_plant
    from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem
    from mesocircuit.synthesis.scale import check_growth

    ctx = KeyContext(locator, given_by, source)
    tables = {name: dict(tables.get(name, {})) for name in TABLES}
    refuse_file_only_keys(tables, given_by, ctx)
    values: dict[str, Any] = {}
    kind, plant_values = plant_values_of(tables["plant"], ctx)
    relative_to_spec(plant_values, source, given_by)
    values["plant.kind"] = kind
    values.update({f"plant.{n}": v for n, v in plant_values.items()})
    refuse_before_building(kind, plant_values, tables["synthesis"], ctx)
    plant = build_plant(kind, plant_values, lambda name: ctx.blame("plant", name))

    chosen = {name: ctx.read(key(f"synthesis.{name}"), raw) for name, raw in tables["synthesis"].items()}
    by_field = {"SynthesisProblem": {}, "RunSettings": {}, "Spec": {}}
    for name, value in chosen.items():
        by_field[key(f"synthesis.{name}").field.split(".")[0]][name] = value
    horizon = by_field["SynthesisProblem"].get("horizon", default_for(key("synthesis.horizon")))
    for name in WITHIN_HORIZON:
        if name in chosen:
            with ctx.blame("synthesis", name):
                SynthesisProblem(horizon=horizon, **{name: chosen[name]})
    problem = SynthesisProblem(**by_field["SynthesisProblem"])
    if problem.method != Method.LQR:  # LQR's loop is stable: nothing grows over its listed horizon
        with ctx.blame("synthesis", "horizon"):
            check_growth(plant.A, problem.T)
    settings = RunSettings(**by_field["RunSettings"])
    check_synthesis_choices(chosen, plant, problem, ctx)
    for k in keys_of("synthesis"):
        values[k.dotted] = chosen.get(k.name, default_for(k))

    refine = refine_problem(tables["refine"], problem, chosen, ctx)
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
    outputs_inside_spec(outputs, source, ctx)
    values.update({k.dotted: outputs.get(k.name) for k in keys_of("output")})
    frozen = MappingProxyType({name: MappingProxyType(t) for name, t in tables.items()})
    return Spec(plant=plant, problem=problem, settings=settings, compile_tol=float(tol),
                outputs=MappingProxyType(outputs), source=source, values=MappingProxyType(values), tables=frozen,
                given_by=MappingProxyType(dict(given_by)), _locator=locator, refine=refine)
