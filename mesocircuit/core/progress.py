"""Progress of long jobs, one rule for every command: on a terminal a tqdm bar over the job's stages
(the stage named in the bar, the fraction = stages done of all); elsewhere (a pipe, a log file, CI)
one line per finished stage on stderr with its wall time ("mesocircuit: synthesis done in 0.12 s").
Inside a long stage, `Progress` counts the work (columns solved, ADMM iterations) with an estimate of
the time left: the bar on a terminal, elsewhere a line every PROGRESS_INTERVAL_S seconds; and once the
first part of the work says the whole will take more than ESTIMATE_THRESHOLD_S, one line with that
estimate. `--quiet` (RunSettings.quiet) silences all of it; stdout stays the report alone."""

from __future__ import annotations

import sys
import time

__all__ = ["Stages", "stage_line", "Progress", "duration_text", "PROGRESS_INTERVAL_S", "ESTIMATE_THRESHOLD_S"]

# off a terminal, a progress line at most this often (seconds); the first one after the first update
PROGRESS_INTERVAL_S = 10.0
# a job whose projected duration passes this (seconds) gets one line with the estimate
ESTIMATE_THRESHOLD_S = 60.0


def stage_line(text: str, seconds: float | None = None, stream=None) -> None:
    """One progress line on stderr (or `stream`): 'mesocircuit: TEXT in 0.12 s'."""
    stream = sys.stderr if stream is None else stream
    timing = "" if seconds is None else f" in {seconds:.2f} s"
    print(f"mesocircuit: {text}{timing}", file=stream, flush=True)


class Stages:
    """`with Stages(["size check", "synthesis", ...], quiet=q) as st: st.start("synthesis"); ...`.
    Each `start` ends the previous stage (its line is printed when not on a terminal); leaving the
    block ends the last one. `prefix` names the job in the lines ("compile: synthesis done in ...")."""

    def __init__(self, names, quiet: bool = False, prefix: str = "", stream=None):
        self.names = list(names)
        self.quiet = bool(quiet)
        self.prefix = f"{prefix}: " if prefix else ""
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar = None
        self._current = None
        self._t0 = None

    def __enter__(self):
        if not self.quiet and self.tty:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=len(self.names), unit="stage", leave=False, file=self.stream)
        return self

    def start(self, name: str) -> None:
        self._finish()
        self._current, self._t0 = name, time.perf_counter()
        if self._bar is not None:
            self._bar.set_description(f"{self.prefix}{name}")

    def _finish(self) -> None:
        if self._current is None:
            return
        seconds = time.perf_counter() - self._t0
        if self._bar is not None:
            self._bar.update()
        elif not self.quiet:
            stage_line(f"{self.prefix}{self._current} done", seconds, self.stream)
        self._current = None

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self._finish()
        if self._bar is not None:
            self._bar.close()
        return False


def duration_text(seconds: float) -> str:
    """'0.4 s', '42 s', '3.5 min', '2.1 h'."""
    if seconds < 10:
        return f"{seconds:.1f} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class Progress:
    """Progress of the work inside one stage: `with Progress(total, "synthesis", "columns", quiet=q) as p:
    p.update(done)`. `total` None: an iteration without a known end (ADMM); then `update(done, left=...)`
    gives the estimated units left (from the convergence rate) and `detail` what the line adds (a residual).
    On a terminal a tqdm bar (its own rate and time left); elsewhere a line on stderr every `interval`
    seconds, the first after `interval` ("mesocircuit: synthesis: 1,200 of 5,000 columns (24 %) in 3.1 s, about
    9.8 s left"). When the
    projected duration first passes `threshold` seconds, one line says so before the bulk of the work."""

    def __init__(self, total: int | None, what: str, unit: str, quiet: bool = False, stream=None,
                 interval: float | None = None, threshold: float | None = None):
        self.total = None if total is None else int(total)
        self.what, self.unit, self.quiet = what, unit, bool(quiet)
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = PROGRESS_INTERVAL_S if interval is None else float(interval)
        self.threshold = ESTIMATE_THRESHOLD_S if threshold is None else float(threshold)
        self.done = 0
        self._bar = None
        self._t0 = time.perf_counter()
        self._last = None
        self._warned = False
        self._first = None

    def __enter__(self):
        self._t0 = self._last = time.perf_counter()   # the first line after `interval`: short jobs print none
        if not self.quiet and self.tty:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, desc=self.what, unit=self.unit.rstrip("s") or self.unit, leave=False,
                             file=self.stream)
        return self

    def __exit__(self, exc_type, exc, tb):
        if self._bar is not None:
            self._bar.close()
        return False

    def _left(self, now: float, left_units: float | None) -> float | None:
        """Seconds left at the rate since the first update (so a setup before the first unit is not
        counted as work); before there is a rate, at the average so far."""
        if self.done <= 0:
            return None
        if left_units is None:
            if self.total is None:
                return None
            left_units = self.total - self.done
        t1, d1 = self._first
        if self.done > d1 and now > t1:
            per_unit = (now - t1) / (self.done - d1)
        else:
            per_unit = (now - self._t0) / self.done
        return per_unit * max(0.0, float(left_units))

    def update(self, done: int, left: float | None = None, detail: str = "") -> None:
        """`done` units finished in all (not an increment); `left`: units still to go where `total` is unknown."""
        if self.quiet:
            return
        step = int(done) - self.done
        self.done = int(done)
        now = time.perf_counter()
        elapsed = now - self._t0
        if self._first is None:
            self._first = (now, self.done)
        remaining = self._left(now, left)
        if self._bar is not None:
            self._bar.update(step)
            if detail:
                self._bar.set_postfix_str(detail, refresh=False)
        if not self._warned and remaining is not None and elapsed + remaining > self.threshold:
            self._warned = True
            self._emit(f"{self.what}: expected to take about {duration_text(elapsed + remaining)} in all "
                       f"(estimated from the first {self.done:,} {self.unit}"
                       + (f" of {self.total:,}" if self.total is not None else "") + ")")
        if self._bar is None and now - self._last >= self.interval:
            self._last = now
            count = f"{self.done:,} of {self.total:,} {self.unit} ({100.0 * self.done / max(1, self.total):.0f} %)" \
                if self.total is not None else f"{self.done:,} {self.unit}"
            tail = f", about {duration_text(remaining)} left" if remaining is not None else ""
            self._emit(f"{self.what}: {count} in {duration_text(elapsed)}{tail}" + (f"; {detail}" if detail else ""))

    def advance(self, count: int, detail: str = "") -> None:
        """`count` more units finished."""
        self.update(self.done + int(count), detail=detail)

    def _emit(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(f"mesocircuit: {text}", file=self.stream)
        else:
            stage_line(text, stream=self.stream)
