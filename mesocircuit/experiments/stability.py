"""Checked advice for an implemented loop that is not internally stable (conventions section 7): the spec's
problem is re-solved with one change at a time (a longer horizon, FIR, one more hop of locality, a larger
rob_coeff for approximate localization), each change compiled with the spec's tolerance and its implemented
loop's health computed from the compiled graph as the report computes it; only what was re-solved and
checked is proposed. Shared by every command that reports health (compile, compare, sweep, ablate), state
and output feedback alike, with the one note that marks the normalized cost of such a loop as not
meaningful."""

from __future__ import annotations

from dataclasses import dataclass

from mesocircuit.analysis.health import radius_text
from mesocircuit.realizations.health import UNCHECKED_HINT
from mesocircuit.core.errors import MesocircuitError

__all__ = ["CheckedRemedy", "StabilityAdvice", "stability_advice", "NOT_MEANINGFUL", "ADVICE_MAX_STATES",
           "unstable_warning", "warning_block", "outfb_finding", "checked_warning", "UNCHECKED_HINT"]

# the normalized cost of an unstable implemented loop, in text and JSON
NOT_MEANINGFUL = ("not meaningful: the implemented loop is not internally stable, so the controller that runs "
                  "has an infinite cost whatever the designed maps' H2 over k = 0..T says")
# remedies are re-solved up to this many states (each is one more synthesis and compile)
ADVICE_MAX_STATES = 400
# the longer horizons tried, as multiples of the spec's
_HORIZON_FACTORS = (2, 4)
_ROB_FACTORS = (10.0, 100.0)


@dataclass(frozen=True)
class CheckedRemedy:
    """One re-solve: `parameter` set to `value` (`flag` says how on the command line); `stable`: the
    implemented loop's verdict (None: not solved, `detail` says why); `radius`: its spectral radius."""

    parameter: str
    value: object
    flag: str
    stable: bool | None
    radius: float | None
    detail: str

    @property
    def label(self) -> str:
        return f"{self.detail} ({self.flag})"

    def to_dict(self) -> dict:
        return {"parameter": self.parameter, "value": self.value, "flag": self.flag, "stable": self.stable,
                "spectral_radius": self.radius, "detail": self.detail}


@dataclass(frozen=True)
class StabilityAdvice:
    """The remedies tried, in order; `skipped`: why none was tried (None when they were)."""

    remedies: tuple
    skipped: str | None = None

    @property
    def working(self) -> tuple:
        return tuple(r for r in self.remedies if r.stable is True)

    @property
    def text(self) -> str:
        if self.skipped:
            return f"no remedy was checked ({self.skipped})"
        good = [r.label for r in self.working]
        bad = [r.label for r in self.remedies if r.stable is not True]
        parts = []
        if good:
            parts.append("checked, each alone gives a stable implemented loop: " + "; ".join(good))
        if bad:
            parts.append("tried without success: " + "; ".join(bad))
        if not good:
            parts.insert(0, "no single change checked here stabilizes it")
        return "; ".join(parts)

    def to_dict(self) -> dict:
        return {"remedies": [r.to_dict() for r in self.remedies], "skipped": self.skipped,
                "working": [r.flag for r in self.working]}


def unstable_warning(fact: str, advice: StabilityAdvice) -> str:
    """The WARNING of an unstable implemented loop: the fact (HealthReport.warning), that its normalized cost
    is not meaningful, and the checked advice."""
    return f"{fact}; its normalized cost is not meaningful; {advice.text}"


def warning_block(h: dict, head: str = "  WARNING    ", indent: str = "             ") -> list:
    """The WARNING of a report's health: one line, or for an unstable loop with checked advice a block (the
    finding, that the normalized cost is not meaningful, each remedy re-solved and its verdict)."""
    advice = h.get("advice")
    if not advice:
        return [f"{head}{h['warning']}"]
    lines = [f"{head}{h['finding']}", f"{indent}its normalized cost is not meaningful (the loop that runs has an "
                                      f"infinite cost)"]
    if advice.get("skipped"):
        return lines + [f"{indent}no remedy was checked ({advice['skipped']})"]
    working = [r for r in advice["remedies"] if r["stable"] is True]
    lines.append(f"{indent}checked remedies (each re-solved alone, compiled and its loop's health computed):"
                 if working else f"{indent}no single change checked here stabilizes it:")
    for r in advice["remedies"]:
        mark = "works" if r["stable"] is True else "fails"
        lines.append(f"{indent}  {mark}: {r['detail']} ({r['flag']})")
    return lines


def outfb_finding(health) -> str:
    """What an unstable output-feedback loop's WARNING states (its advice is re-solved: checked_warning)."""
    return (f"the implemented closed loop is NOT internally stable (spectral radius "
            f"{radius_text(health.spectral_radius, *health.bounds, health.exact)} >= 1): the output-feedback "
            f"controller's loop over s = [x; beta] with the plant has a pole outside the unit circle (the truncated "
            f"tails of R, M, N, L feed back)")


def checked_warning(spec, health, fact: str | None = None, meas=None, advice: StabilityAdvice | None = None) -> dict:
    """The health fields of an unstable loop of the SLS recursion: `warning` (one line: the finding, the cost not
    meaningful, the checked advice), `finding`, `advice` (StabilityAdvice.to_dict with its `text`). `fact`: the
    finding (default health.finding); `advice`: remedies already checked for this design (compare shares them
    between realizations); `meas`: output feedback's Measurement."""
    fact = (health.finding if fact is None else fact).replace(UNCHECKED_HINT, "")
    if advice is None:
        advice = stability_advice(spec, meas=meas)
    return {"warning": unstable_warning(fact, advice), "finding": fact,
            "advice": {**advice.to_dict(), "text": advice.text}}


def _candidates(problem) -> list:
    """(parameter, value, flag, changes) one at a time, mildest first per axis."""
    from mesocircuit.realizations.size import MAX_HORIZON

    out = []
    T = int(problem.T)
    if problem.approx_locality is not None:
        rob = float(problem.approx_locality)
        out += [("approx_locality", rob * f, f"--approx-locality {rob * f:g}", {"approx_locality": rob * f})
                for f in _ROB_FACTORS]
    if not problem.fir:
        out += [("horizon", T * f, f"--horizon {T * f}", {"horizon": T * f}) for f in _HORIZON_FACTORS
                if T * f <= MAX_HORIZON]
        out.append(("fir", True, "--fir", {"fir": True}))
    if problem.locality is not None:
        d = int(problem.locality) + 1
        out.append(("locality", d, f"--locality {d}", {"locality": d}))
    return out


def _describe(parameter: str, value) -> str:
    return {"horizon": f"horizon T = {value}", "fir": "fir (a finite response)",
            "locality": f"locality d = {value}", "approx_locality": f"rob_coeff {value:g}"}[parameter]


def stability_advice(spec, *, meas=None, problem=None) -> StabilityAdvice:
    """Re-solve `spec` (its `problem`, or the one given) with each candidate change alone, state feedback or,
    with `meas` (a Measurement), output feedback; stop on an axis at its first stable change."""
    plant = spec.plant
    problem = spec.problem if problem is None else problem
    if plant.n_states > ADVICE_MAX_STATES:
        return StabilityAdvice((), f"the network has {plant.n_states:,} states, above the {ADVICE_MAX_STATES} up "
                                   f"to which remedies are re-solved; try a longer horizon or fir yourself")
    candidates = _candidates(problem)
    if not candidates:
        return StabilityAdvice((), "no change of horizon, fir, locality or rob_coeff applies to this design (FIR "
                                   "already, no locality bound): look at the dropped gains (a smaller tol) or the "
                                   "plant")
    tried, done_axes = [], set()
    for parameter, value, flag, change in candidates:
        if parameter in done_axes:
            continue
        relaxed = problem.replace(**change)
        try:
            health = _health_of(spec, relaxed, meas)
        except MesocircuitError as exc:
            first = str(exc).splitlines()[0]
            reason = "infeasible" if type(exc).__name__ == "InfeasibleError" else f"not solved: {first[:160]}"
            tried.append(CheckedRemedy(parameter, value, flag, None, None, f"{_describe(parameter, value)}: {reason}"))
            continue
        rho = health.spectral_radius
        text = radius_text(rho, *health.bounds, health.exact)
        verdict = {True: "stable", False: "still unstable", None: "undecided"}[health.stable]
        tried.append(CheckedRemedy(parameter, value, flag, health.stable, rho,
                                   f"{_describe(parameter, value)}: {verdict}, spectral radius {text}"))
        if health.stable is True:
            done_axes.add(parameter)
    return StabilityAdvice(tuple(tried))


def _health_of(spec, problem, meas):
    """The implemented loop's HealthReport of `problem` on the spec's plant, compiled with the spec's
    tolerance: numerical_health of the compiled graph, as the report computes it."""
    from mesocircuit.analysis.health import numerical_health

    if meas is None:
        from mesocircuit.spec.controller import compile_spec

        return numerical_health(compile_spec(spec, problem=problem).graph)
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis.outfb import synthesize_output_feedback

    maps = synthesize_output_feedback(spec.plant, problem, meas)
    return numerical_health(compile_maps(maps, tol=spec.compile_tol).graph)
