"""Parameter sweeps: one spec run over the cartesian product of values of any spec keys (or over
an explicit list of points), one row per point: feasibility (and the cause when infeasible), costs,
pathway counts allowed and realized, memory and timing. Points run in parallel (joblib) behind a
progress bar; a point that fails becomes a row with feasible = false and never loses the others.

Row columns, in order (the contract of the CSV and JSON files): the varied keys, then
`feasible`, `cause` (a stable code: the diagnosis' cause such as "locality", or the error's type),
`reason` (the one-sentence explanation; both empty when feasible), `h2`, `normalized`, `forward`, `predictive_ifp`, `communicative_ifp` (realized),
`allowed_communicative_ifp`, `memory_total`, `seconds`; then `ratio` (realized IFPs per forward path),
`allowed_ratio`, `allowed_forward`, `allowed_predictive_ifp`, `realization_error`, `spectral_radius`, `stable`
and `normalized_meaningful` (the implemented loop's health; an unstable loop's normalized cost is not
meaningful, and the first such point gets remedies re-solved and checked: `SweepResult.advice`), and, when
`tol` is varied,
`implemented_h2` and `implemented_cost_ratio` (the H2 of the implemented loop at that tolerance over
that of all gains: the price of the tolerance); when the design chose its actuators (`rfd`, synthesis/rfd.py),
`actuators_kept`, `kept_nodes` and `penalized_h2` (h2 is then the re-solved design's).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Mapping, Sequence

from mesocircuit.core.errors import InfeasibleError, InputError, MesocircuitError
from mesocircuit.experiments.display import sweep_html, sweep_repr

__all__ = ["SweepResult", "sweep", "tolerance_price", "evaluate_point", "parse_vary", "rows_to_csv", "rows_to_json", "COLUMNS", "EXTRA_COLUMNS"]

COLUMNS = ("feasible", "cause", "reason", "h2", "normalized", "forward", "predictive_ifp", "communicative_ifp",
           "allowed_communicative_ifp", "memory_total", "seconds")
EXTRA_COLUMNS = ("ratio", "allowed_ratio", "allowed_forward", "allowed_predictive_ifp", "realization_error")
# the implemented loop's health (numerical_health of the point's graph, as compile reports it); an unstable
# loop's normalized cost is not meaningful (normalized_meaningful false)
HEALTH_COLUMNS = ("spectral_radius", "stable", "normalized_meaningful")
PRICE_COLUMNS = ("implemented_h2", "implemented_cost_ratio")
RFD_COLUMNS = ("actuators_kept", "kept_nodes", "penalized_h2")
# the implemented loop's H2 (dense spectral elements) is computed up to this many states
PRICE_MAX_STATES = 400


@dataclass(frozen=True, eq=False)
class SweepResult:
    """`keys`: the varied spec keys; `rows`: one dict per point, in the order of the product (or of
    the given points), columns as in the module docstring; `seconds`: wall time of the sweep."""

    keys: tuple
    rows: list
    seconds: float
    # the first point whose implemented loop is unstable: {"point": its values, and checked_warning's fields
    # (warning, finding, advice)}; None when every loop is stable (experiments/stability.py)
    advice: dict | None = None

    def __repr__(self) -> str:  # one line (experiments/display.py); the rows are in .rows
        return sweep_repr(self)

    def _repr_html_(self) -> str:
        return sweep_html(self)


def parse_vary(items: Sequence[str]) -> dict[str, list[str]]:
    """["locality=1,2", "actuated=[0,4],even"] -> {"locality": ["1", "2"], "actuated": ["[0,4]", "even"]}:
    values split at commas outside brackets; each value is read later exactly as its flag reads it."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise InputError(f"--vary '{item}' must be KEY=V1,V2,... (for example --vary locality=1,2,3)")
        if key in grid:
            raise InputError(f"--vary names '{key}' twice; give all its values in one --vary {key}=V1,V2,...")
        values, depth, cur = [], 0, ""
        for ch in text:
            depth += (ch == "[") - (ch == "]")
            if ch == "," and depth == 0:
                values.append(cur.strip())
                cur = ""
            else:
                cur += ch
        values.append(cur.strip())
        if any(not v for v in values):
            raise InputError(f"--vary '{item}' has an empty value; separate values with single commas")
        grid[key] = values
    return grid


# a sweep of more points than this is refused unless asked for (max_points, --max-points): each point is a
# whole synthesis and compile (the paper's ring: about a second each; a sweep of 1000 points ~ 15 minutes)
MAX_SWEEP_POINTS = 1000


def sweep(spec, grid: Mapping[str, Sequence] | None = None, *, points: Sequence[Mapping] | None = None,
          workers: int | None = None, progress: bool | None = None,
          max_points: int = MAX_SWEEP_POINTS) -> SweepResult:
    """Run a spec at every point of a grid of spec values: one row of results per point.

    Every point's spec is built (and checked) before any work, so a bad key or value is refused
    at once, naming it. An infeasible point is a row with ``feasible`` False and its ``cause``,
    not an error.

    Parameters
    ----------
    spec : Spec
        The base spec.
    grid : mapping of str to sequence, optional
        Spec key -> values; the points are their cartesian product. Text values are read as the
        command line reads them, others as Python values.
    points : sequence of mapping, optional
        The points themselves, each a mapping of spec keys to values (instead of `grid`).
    workers : int, optional
        Points run in parallel (joblib processes; None: all cores, 1: serial).
    progress : bool, optional
        None: a progress bar on a terminal only; True: also one line per finished point on stderr
        elsewhere (what the command line does); False: nothing.
    max_points : int, default MAX_SWEEP_POINTS
        More points than this are refused (InputError, counted before any point's spec is built).

    Returns
    -------
    SweepResult
        ``keys`` (the varied keys), ``rows`` (one dict per point, in order: the point's values,
        ``feasible``, ``h2``, ``normalized``, pathway counts, ``memory_total``, ``spectral_radius``,
        ``stable``, ``seconds``, ...), ``seconds`` and ``advice``.

    Raises
    ------
    TypeError
        `spec` is not a Spec.
    InputError
        Neither or both of `grid` and `points`, or an unknown key or bad value (a SpecError naming
        it).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> spec = mc.load_spec(mc.example_path("paper_ring.toml"))
    >>> result = mc.sweep(spec, {"locality": [1, 2]}, workers=1)
    >>> result.keys, [(row["locality"], row["feasible"]) for row in result.rows]
    (('locality',), [(1, False), (2, True)])
    """
    from mesocircuit.spec import Spec

    if not isinstance(spec, Spec):
        raise TypeError(f"sweep needs a Spec (from mesocircuit.spec.load_spec), got {type(spec).__name__}")
    if (grid is None) == (points is None):
        raise InputError("give either grid (key -> values, for a cartesian product) or points (a list of "
                         "key -> value mappings)")
    if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1:
        raise InputError(f"max_points must be a whole number >= 1 (the most points a sweep may run), got "
                         f"{max_points!r}")
    if grid is not None:
        if not grid or any(len(v) == 0 for v in grid.values()):
            raise InputError("the sweep grid needs at least one key with at least one value")
        keys = tuple(grid)
        _check_points(math.prod(len(v) for v in grid.values()), " x ".join(str(len(v)) for v in grid.values()),
                      max_points)
        points = [dict(zip(keys, combo)) for combo in itertools.product(*(list(grid[k]) for k in keys))]
    else:
        points = [dict(p) for p in points]
        keys = tuple(dict.fromkeys(k for p in points for k in p))
        if not points or not keys:
            raise InputError("the sweep needs at least one point with at least one key")
        _check_points(len(points), "given", max_points)
    specs = [_point_spec(spec, p) for p in points]
    price = "tol" in keys or "compile_tol" in keys
    start = time.perf_counter()
    rows = [{**{k: _typed(point_spec, k, point.get(k)) for k in keys}, **row}
            for point, point_spec, row in zip(points, specs, _run(specs, price, workers, progress))]
    return SweepResult(keys=keys, rows=rows, seconds=time.perf_counter() - start, advice=_advice(keys, rows, specs))


def _advice(keys, rows, specs) -> dict | None:
    """Remedies re-solved and checked for the first point whose implemented loop is unstable (one point: each
    remedy is another synthesis; its own health is recomputed here, as compile computes it)."""
    for row, point_spec in zip(rows, specs):
        if row.get("stable") is False:
            from mesocircuit.analysis.health import numerical_health
            from mesocircuit.spec.controller import compile_spec
            from mesocircuit.experiments.stability import checked_warning

            built = compile_spec(point_spec)
            health = numerical_health(built.graph, built.maps)
            point = {k: row[k] for k in keys}
            if health.delta_radius is None or health.stable is not False:   # structural advice (plant-model)
                return {"point": point, "warning": health.warning, "finding": health.warning}
            return {"point": point, **checked_warning(point_spec, health)}
    return None


def _check_points(count: int, shape: str, max_points: int) -> None:
    if count > max_points:
        raise InputError(f"this sweep has {count:,} points ({shape}), more than the {max_points:,} it runs unless "
                         f"asked: each point is a whole synthesis and compile (about a second each for the paper's "
                         f"ring, far more for large networks); vary fewer values, or raise the cap with "
                         f"--max-points {count} (max_points={count})")


def _point_spec(spec, point: Mapping):
    texts = {k: v for k, v in point.items() if isinstance(v, str)}
    values = {k: v for k, v in point.items() if not isinstance(v, str)}
    out = spec
    if texts:
        where = {k: f"by the sweep value {k}={v}" for k, v in texts.items()}
        out = out.with_values(texts, given_by=where)
    if values:
        out = out.with_overrides(**values)
    return out


def _typed(spec, key: str, given):
    """The value a point's spec read for `key` (text "3" is 3, "none" is None, "true" is True), as
    plain JSON data; a Python value given as it was."""
    if isinstance(given, str):
        from mesocircuit.spec.schema import lookup

        k = lookup(key)
        if k is not None and k.dotted in spec.values:
            value = spec.values[k.dotted]
            return str(value) if isinstance(value, os.PathLike) else _plain(value)
    return _plain(given)


def _plain(v):
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    return v


def _run(specs, price: bool, workers, progress: bool | None) -> list[dict]:
    from tqdm.auto import tqdm

    show = progress is not False and sys.stderr.isatty()
    lines = progress is True and not show
    done = [0]

    def finished(row) -> None:
        bar.update()
        done[0] += 1
        if lines:
            from mesocircuit.core.progress import stage_line

            state = "feasible" if row.get("feasible") else f"infeasible [{row.get('cause')}]"
            stage_line(f"sweep: point {done[0]} of {len(specs)} done ({state})", row.get("seconds"))
    n_jobs = 1 if workers is None and len(specs) == 1 else (-1 if workers is None else int(workers))
    if n_jobs == 0:
        raise InputError("workers must be nonzero: 1 for serial, -1 (or None) for all cores")
    from mesocircuit.synthesis.problem import worker_count

    n_jobs = worker_count(n_jobs, len(specs), "workers")[0]  # never more processes than cores or points
    bar = tqdm(total=len(specs), desc="sweep", unit="point", disable=not show, leave=False)
    try:
        if n_jobs == 1:
            rows = []
            for s in specs:
                rows.append(evaluate_point(s, price))
                finished(rows[-1])
            return rows
        from mesocircuit.core.workers import parallel_map

        # worker processes that die with this one (a killed sweep leaves none running)
        workers = (os.cpu_count() or 1) if n_jobs < 0 else n_jobs
        return parallel_map(evaluate_point, [(s, price) for s in specs], workers, on_result=finished)
    finally:
        bar.close()


def evaluate_point(spec, price: bool = False) -> dict:
    """One row: synthesize, compile and count; an error at this point becomes the row's cause."""
    from mesocircuit.spec.controller import compile_spec

    t0 = time.perf_counter()
    try:
        row = _row(spec, compile_spec(spec), price)
    except Exception as exc:  # noqa: BLE001 - one failing point must not lose the others
        row = {c: None for c in COLUMNS + EXTRA_COLUMNS + HEALTH_COLUMNS + (PRICE_COLUMNS if price else ())
               + (RFD_COLUMNS if spec.problem.rfd is not None else ())}
        cause, reason = _cause(exc)
        row.update(feasible=False, cause=cause, reason=reason)
    row["seconds"] = time.perf_counter() - t0
    return row


def tolerance_price(spec, tols: Sequence[float] = tuple(10.0 ** e for e in range(-12, 0))) -> list[dict]:
    """The price of the compile tolerance: one row per tolerance, from one synthesis.

    The compile tolerance does not change the maps, only which gains are kept; each row gives the
    sweep's columns for that tolerance plus the price columns (the implemented H2 cost and its
    ratio to the tolerance-free graph's).

    Parameters
    ----------
    spec : Spec
        The spec to synthesize once.
    tols : sequence of float, default 1e-12, 1e-11, ..., 0.1
        The compile tolerances (relative to the largest gain).

    Returns
    -------
    list of dict
        One row per tolerance: ``tol``, ``feasible``, pathway counts, ``memory_total``,
        ``realization_error``, ``implemented_h2``, ``implemented_cost_ratio``, ``stable``, ...

    Raises
    ------
    TypeError
        `spec` is not a Spec.
    InputError
        A tolerance out of range.
    InfeasibleError, SolverError
        As `synthesize` raises them.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> rows = mc.tolerance_price(mc.load_spec(mc.example_path("paper_ring.toml")), tols=(1e-10, 1e-4))
    >>> [row["tol"] for row in rows]
    [1e-10, 0.0001]
    >>> rows[1]["memory_total"] < rows[0]["memory_total"]       # a coarser tolerance keeps less memory
    True
    """
    from mesocircuit.spec.controller import compile_spec, synthesize_spec
    from mesocircuit.core.methods import Method
    from mesocircuit.experiments.impulse_h2 import implemented_h2_of

    maps = synthesize_spec(spec)
    full = implemented_h2_of(compile_spec(spec, maps=maps, tol=0.0).compiled) if maps.method == Method.SLS else None
    rows = []
    for tol in tols:
        checked = spec.with_overrides(tol=float(tol)).compile_tol
        t0 = time.perf_counter()
        row = {"tol": checked, **_row(spec, compile_spec(spec, maps=maps, tol=checked), price=True, full_h2=full)}
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _row(spec, built, price: bool, full_h2: float | None = None) -> dict:
    """The columns of one compiled point (`built`: compile_spec's result for `spec`)."""
    from mesocircuit.analysis import count_pathways, memory
    from mesocircuit.core.methods import Method

    row = {c: None for c in COLUMNS + EXTRA_COLUMNS + HEALTH_COLUMNS + (PRICE_COLUMNS if price else ())}
    maps, compiled = built.maps, built.compiled
    counts = count_pathways(compiled.graph, maps)
    mem = memory(compiled.graph)
    realized, allowed = counts.realized, counts.allowed or {}
    row.update(feasible=True, cause="", reason="", h2=_finite(maps.h2_cost), normalized=_finite(maps.normalized_cost),
               forward=realized["forward"], predictive_ifp=realized["predictive_ifp"],
               communicative_ifp=realized["communicative_ifp"],
               allowed_communicative_ifp=allowed.get("communicative_ifp"), memory_total=int(mem.total),
               ratio=_ratio_value(counts.ratio.get("realized")),
               allowed_ratio=_ratio_value(counts.ratio.get("allowed")), allowed_forward=allowed.get("forward"),
               allowed_predictive_ifp=allowed.get("predictive_ifp"),
               realization_error=_finite(compiled.realization_error))
    from mesocircuit.analysis.health import numerical_health

    health = numerical_health(compiled.graph, maps)
    row.update(spectral_radius=_finite(health.spectral_radius), stable=health.stable,
               normalized_meaningful=None if row["normalized"] is None else health.stable is not False)
    if maps.rfd is not None:
        row.update(actuators_kept=int(maps.rfd.kept.size), kept_nodes=[int(v) for v in maps.rfd.kept_nodes],
                   penalized_h2=_finite(maps.rfd.penalized_h2))
    if price and maps.method == Method.SLS and maps.n_states <= PRICE_MAX_STATES:
        from mesocircuit.spec.controller import compile_spec
        from mesocircuit.experiments.impulse_h2 import implemented_h2_of   # any realization (plant-model: its own loop)

        at_tol = implemented_h2_of(compiled)
        full = full_h2 if full_h2 is not None else implemented_h2_of(compile_spec(spec, maps=maps, tol=0.0).compiled)
        row.update(implemented_h2=_finite(at_tol),
                   implemented_cost_ratio=_finite(at_tol / full) if at_tol is not None and full else None)
    return row


def _ratio_value(v):
    # inf (IFPs but no forward path) stays inf in Python rows; the files write it as "inf" / null
    return None if v is None else float(v)


def _cause(exc: Exception) -> tuple[str, str]:
    """(code, reason) of a failed point: an infeasible one's diagnosis (InfeasibleError.cause, e.g.
    "locality", and its one-sentence explanation), else the error's type and its first line."""
    first = " ".join((str(exc).splitlines() or [""])[0].split())
    if isinstance(exc, InfeasibleError) and getattr(exc, "cause", None):
        diagnosis = getattr(exc, "diagnosis", None)
        reason = getattr(diagnosis, "explanation", "") or first
        return " ".join(str(exc.cause).split()), " ".join(str(reason).split())
    code = type(exc).__name__ if not isinstance(exc, MesocircuitError) else type(exc).__name__
    return code, first


def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# ------------------------------------------------------------------ files

def _columns(rows: list[dict], keys: Sequence[str]) -> list[str]:
    rest = [c for c in (rows[0] if rows else {}) if c not in keys]
    return list(keys) + rest


def rows_to_csv(rows: list[dict], keys: Sequence[str]) -> bytes:
    """One header row, then one row per point; lists as JSON text, None as an empty cell."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    cols = _columns(rows, keys)
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_csv_cell(row.get(c)) for c in cols])
    return buf.getvalue().encode()


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def rows_to_json(rows: list[dict]) -> bytes:
    """The same rows as a JSON list of objects (keys in column order)."""
    return (json.dumps(rows, indent=1) + "\n").encode()
