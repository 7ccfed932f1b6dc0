"""Progress of long jobs, one rule for every command: on a terminal a tqdm bar over the job's stages
(the stage named in the bar, the fraction = stages done of all); elsewhere (a pipe, a log file, CI)
one line per finished stage on stderr with its wall time ("mesocircuit: synthesis done in 0.12 s").
`--quiet` (RunSettings.quiet) silences both; stdout stays the report alone."""

from __future__ import annotations

import sys
import time

__all__ = ["Stages", "stage_line"]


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
