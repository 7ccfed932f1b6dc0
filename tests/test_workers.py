"""workers.parallel_map: results in task order, progress reported in order, and a failing task
propagates its exception without loky's manager thread printing a traceback of its own."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

from mesocircuit.core.workers import parallel_map

ROOT = Path(__file__).resolve().parents[1]


def _slow_square(i: int, delay: float) -> int:
    import time

    time.sleep(delay)
    return i * i


def test_results_and_progress_come_in_task_order_when_tasks_finish_out_of_order():
    delays = [0.3, 0.0, 0.2, 0.0, 0.0, 0.1]
    seen = []
    out = parallel_map(_slow_square, [(i, d) for i, d in enumerate(delays)], 2, on_result=seen.append)
    assert out == [i * i for i in range(len(delays))]
    assert seen == out


def test_a_failing_task_raises_its_error_and_nothing_else_is_printed():
    script = textwrap.dedent("""
        import time
        from mesocircuit.core.workers import parallel_map

        def task(i):
            time.sleep(0.05)
            if i == 2:
                raise ValueError("task 2 failed")
            return i

        if __name__ == "__main__":
            try:
                parallel_map(task, [(i,) for i in range(16)], 2)
            except ValueError as exc:
                print("raised:", exc)
            time.sleep(0.5)  # the manager thread's traceback, if any, is printed by now
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert run.stdout.strip() == "raised: task 2 failed"
    assert "Traceback" not in run.stderr and "KeyError" not in run.stderr, run.stderr
