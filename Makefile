PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TESTSTAMP := $(VENV)/.installed-test

.PHONY: demo test test-properties test-slow test-browser clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $@

$(TESTSTAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mesocircuit demo --out out

# the Hypothesis tests run a share of their budgets here (profile "quick", tests/_budget.py); one
# pytest worker per core (pytest-xdist): most tests wait on a subprocess or a solver of their own
test: $(TESTSTAMP)
	MPLBACKEND=Agg $(PY) -m pytest -n auto

# the Hypothesis tests at their full budgets (profile "ci") and the README blocks too slow for make test
# (the swing grid, the sweep); .ci/run runs it after make test
test-properties: $(TESTSTAMP)
	HYPOTHESIS_PROFILE=ci MPLBACKEND=Agg $(PY) -m pytest -n auto -m hypothesis
	MESOCIRCUIT_README_SLOW=1 MPLBACKEND=Agg $(PY) -m pytest -n auto tests/test_readme.py

# the checks marked slow (SLSpy run live, each beside its stored-numbers twin in make test); .ci/run runs it
test-slow: $(TESTSTAMP)
	MPLBACKEND=Agg $(PY) -m pytest -n auto -m slow

# the viewer in headless Chromium (Debian: apt-get install chromium chromium-driver; .ci/run does it)
test-browser: $(TESTSTAMP)
	MPLBACKEND=Agg $(PY) -m pytest -m browser -s tests/viewer

clean:
	rm -rf $(VENV) out
