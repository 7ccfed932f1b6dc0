"""How many examples a property test runs (issue 21): one place that knows the Hypothesis profiles.

`make test` runs the "quick" profile (the default: a small share of every test's budget, so the
suite stays fast on a laptop); `.ci/run` runs the property tests again under HYPOTHESIS_PROFILE=ci,
the full budgets. A test states its full budget once and reads the profile's share of it:

    from _budget import budget

    @settings(max_examples=budget(600))     # 600 under "ci", 30 under "quick"
    @given(...)

(`max_examples` in a test's own @settings wins over the loaded profile, which is why the budget is
scaled here rather than left to the profile.) tests/conftest.py registers both profiles with the
reproducibility settings they share: no example database, derandomized generation, no deadline.
"""

from __future__ import annotations

import os

ENV = "HYPOTHESIS_PROFILE"
SHARES = {"quick": 0.05, "ci": 1.0}      # the fraction of each test's full budget a profile runs
MIN_EXAMPLES = 5                          # even "quick" tries a few examples of every property


def profile() -> str:
    """The profile named by $HYPOTHESIS_PROFILE ("quick" when unset)."""
    name = os.environ.get(ENV, "").strip() or "quick"
    if name not in SHARES:
        raise ValueError(f"{ENV}={name!r} is not a test profile; use one of {', '.join(SHARES)}")
    return name


def budget(full: int) -> int:
    """max_examples for a property test whose full (CI) budget is `full` examples."""
    if full < 1:
        raise ValueError(f"a property test's budget must be at least 1 example, got {full}")
    share = SHARES[profile()]
    return full if share >= 1.0 else min(full, max(MIN_EXAMPLES, round(full * share)))
