PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TESTSTAMP := $(VENV)/.installed-test
DOCSTAMP := $(VENV)/.installed-docs
DOCS_HTML := docs/_build/html

.PHONY: demo test test-properties test-slow test-browser docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $@

$(TESTSTAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP)

$(DOCSTAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[docs]'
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

# the documentation site, warnings as errors; every tutorial (docs/tutorials/*.md) is executed and a
# failing cell fails the build (about 2 minutes on 2 cores); -E re-reads every page, so every
# notebook runs again on every build and no output is left from an older version of the code
docs: $(DOCSTAMP)
	MPLBACKEND=Agg $(PY) -m sphinx -W --keep-going -E -b html docs $(DOCS_HTML)

# the viewer and the documentation site in headless Chromium (Debian: apt-get install chromium
# chromium-driver; .ci/run does it); it builds the site first, so nothing is skipped
test-browser: $(TESTSTAMP) docs
	MPLBACKEND=Agg $(PY) -m pytest -m browser -s tests/viewer tests/test_docs_site.py

clean:
	rm -rf $(VENV) out docs/_build docs/generated docs/jupyter_execute docs/.jupyter_cache
