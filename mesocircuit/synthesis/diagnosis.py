"""An infeasibility diagnosis as data: each relaxation tried (`Relaxation`: the parameter, its value, whether
that made the problem feasible), the stable `cause` string (one of CAUSES) and its explanation
(`Diagnosis`, carried by InfeasibleError; `explain()` words it for the CLI), and the remedy text that state
and output feedback share (`RemedyText`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Relaxation", "RemedyText", "Diagnosis", "CAUSES"]

CAUSES = ("uncontrollable_mode", "unstabilizable_mode", "front_unreachable_act_delay",
          "front_unreachable_comm_speed", "locality", "actuator_placement", "comm_speed", "act_delay",
          "sense_delay", "horizon", "unknown")
_LIMIT_TEXT = {"locality": "d = none", "comm_speed": "c = inf", "act_delay": "a = 0", "sense_delay": "s = 0",
               "actuated": "every node is actuated"}


@dataclass(frozen=True)
class Relaxation:
    """One re-solve: `parameter` set to `value` (JSON-able), and whether that made it `feasible`."""

    parameter: str       # locality, comm_speed, act_delay, sense_delay, actuated, horizon, fir
    value: object
    feasible: bool
    detail: str = ""
    skipped: bool = False      # not solved: its local problem would be too large

    @property
    def label(self) -> str:
        v = self.value
        if self.parameter == "locality":
            return "d = none" if v is None else f"d = {v}"
        if self.parameter == "comm_speed":
            return "c = inf" if v is None else f"c = {v:g}"
        if self.parameter == "act_delay":
            return f"a = {v}"
        if self.parameter == "sense_delay":
            return f"s = {v} (--sense-delay {v})"
        if self.parameter == "horizon":
            return f"T = {v}"
        if self.parameter == "fir":
            return "drop fir (truncated horizon)"
        return f"actuators also at nodes {list(v)}"

    def to_dict(self) -> dict:
        value = list(self.value) if isinstance(self.value, tuple) else self.value
        return {"parameter": self.parameter, "value": value, "feasible": self.feasible, "detail": self.detail,
                "skipped": self.skipped}


class RemedyText:
    """What every infeasibility diagnosis (state and output feedback) says about its relaxations: the
    checked-feasible ones are the remedies; `tried` holds objects with `label` and `feasible`."""

    @property
    def remedies(self) -> tuple:
        return tuple(r for r in self.tried if r.feasible)

    def remedy_text(self) -> str:
        if not self.remedies:
            return "no single relaxation made it feasible; relax several constraints at once"
        return ", or ".join(f"{r.label} (checked: {getattr(r, 'checked', 'feasible')})" for r in self.remedies)


@dataclass(frozen=True)
class Diagnosis(RemedyText):
    cause: str                  # one of CAUSES: stable, for sweeps to record
    explanation: str
    column: int
    node: int
    tried: tuple = ()
    at_limit: tuple = ()        # parameters not relaxed because they are already at their limit

    def explain(self) -> str:
        lines = [f"cause [{self.cause}]: {self.explanation}", f"try: {self.remedy_text()}"]
        failed = {}
        for r in self.tried:
            if not r.feasible and not r.skipped:
                failed.setdefault(r.parameter, []).append(r.label)
        if failed:
            groups = [labels[0] + "".join(", " + lab.split(" = ", 1)[-1] for lab in labels[1:])
                      if all(" = " in lab for lab in labels) else ", ".join(labels) for labels in failed.values()]
            lines.append("tried without success: " + "; ".join(groups))
        skipped = [r.label for r in self.tried if r.skipped]
        if skipped:
            lines.append("not tried (local problem too large): " + ", ".join(skipped))
        if self.at_limit:
            lines.append("already at the limit: " + ", ".join(_LIMIT_TEXT[p] for p in self.at_limit))
        return "\n  ".join(lines)

    def to_dict(self) -> dict:
        return {"cause": self.cause, "explanation": self.explanation, "column": self.column, "node": self.node,
                "remedies": [r.to_dict() for r in self.remedies], "tried": [r.to_dict() for r in self.tried],
                "at_limit": list(self.at_limit)}
