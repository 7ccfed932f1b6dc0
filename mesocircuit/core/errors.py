"""The exception types every layer raises; each message says what, where, and what to try."""


class MesocircuitError(Exception):
    """Base class of every error this package raises on purpose.

    Catch it to handle every failure the package reports with a message (bad input, an infeasible
    problem, a solver failure, a malformed graph); a wrong *type* of argument is a plain `TypeError`
    instead. The subclasses: `InputError` (also a `ValueError`; with `SpecError` and `SizeError`
    below it), `InfeasibleError`, `SolverError` (with `NumericalError`) and `GraphError` (also a
    `ValueError`).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> try:
    ...     mc.ring(2)
    ... except mc.MesocircuitError as exc:
    ...     print(type(exc).__name__)
    InputError
    """


class InputError(MesocircuitError, ValueError):
    """Bad input: wrong shape, NaN/inf, out-of-range index, malformed spec.

    A wrong *value* of the right type; it is a `ValueError` too, so code that catches ValueError
    catches it. Its message says what was wrong, where, and what to try. A malformed spec file
    raises the subclass `SpecError`, a problem too large for the machine the subclass `SizeError`.
    On the command line it exits with code 2.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> try:
    ...     mc.ring(8, actuated=[9])
    ... except mc.InputError as exc:
    ...     print(exc)
    actuated node 9 is out of range: the plant has nodes 0..7 (indices are 0-based)
    >>> issubclass(mc.InputError, ValueError)
    True
    """


class SpecError(InputError):
    """A malformed spec file; carries the offending key and line when known."""

    def __init__(self, message: str, key: str | None = None, line: int | None = None):
        where = []
        if key is not None:
            where.append(f"key '{key}'")
        if line is not None:
            where.append(f"line {line}")
        prefix = f"spec error at {', '.join(where)}: " if where else "spec error: "
        super().__init__(prefix + message)
        self.key = key
        self.line = line


class SizeError(InputError):
    """A problem too large for this machine, refused before any work starts."""


class InfeasibleError(MesocircuitError):
    """The synthesis problem has no solution; the message names the cause and the remedy.

    With a `diagnosis` (synthesis/diagnosis.py) `cause` is its stable short string (e.g. "locality"),
    `remedy` the relaxations that were checked feasible, and `diagnosis.to_dict()` the JSON form."""

    def __init__(self, message: str, cause: str = "", remedy: str = "", diagnosis=None):
        if diagnosis is not None:
            also = f"\n  or: {remedy}" if remedy else ""      # a caller's extra advice (e.g. figure settings)
            super().__init__(f"{message}\n  {diagnosis.explain()}{also}")
            cause, remedy = diagnosis.cause, diagnosis.remedy_text() + (f"; or {remedy}" if remedy else "")
        else:
            super().__init__(f"{message}\n  likely cause: {cause}\n  try: {remedy}")
        self.cause = cause
        self.remedy = remedy
        self.diagnosis = diagnosis


class SolverError(MesocircuitError):
    """The numerical solver did not return a usable solution; carries its status."""

    def __init__(self, message: str, status: str):
        super().__init__(f"{message} (solver status: {status})")
        self.status = status


class NumericalError(SolverError):
    """Float64 could neither solve the problem to its stated tolerance nor prove it infeasible: a numerical
    failure, not an infeasibility (its own exit code, 5, on the command line). `remedy` holds the
    relaxations that were re-solved and checked to work (empty when none was tried or none worked)."""

    def __init__(self, message: str, remedy: str = "", tried: tuple = ()):
        MesocircuitError.__init__(self, f"{message} (solver status: numerical_failure)"
                                        + (f"\n  try: {remedy}" if remedy else ""))
        self.status = "numerical_failure"
        self.remedy = remedy
        self.tried = tried


class GraphError(MesocircuitError, ValueError):
    """A malformed signal-flow graph (dangling port, bad gain, wrong block wiring, inconsistent
    metadata); `key` names the metadata field at fault when there is one (e.g. "state_node")."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key
