# hqp-bench: `make run` runs the experiments headlessly, `make test` runs the test suite.
# Both create the virtual environment first when it is missing or older than pyproject.toml.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test bench golden clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,ray,bench]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/hqp-bench experiments --out logs

# The suite runs on every core (pytest-xdist); `make test TEST_WORKERS=0` runs it in one process.
TEST_WORKERS ?= auto

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS)

bench: $(STAMP)
	$(VENV)/bin/hqp-bench bench

# Regenerate the regression goldens (tests/golden/) on purpose, after an intended change.
golden: $(STAMP)
	$(VENV)/bin/hqp-bench golden

clean:
	rm -rf $(VENV) logs .pytest_cache .hypothesis *.egg-info
