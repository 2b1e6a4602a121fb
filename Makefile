# Every target creates (or reuses) its own virtual environment.
#
# `make demo` and `make test` install exactly the versions of the committed locks in requirements/
# (every package, pip and setuptools included); pyproject.toml keeps ranges for users. `make lock`
# regenerates the locks from those ranges; `make test-latest` runs the suite on the newest
# versions the ranges allow, to find upstream breakage on purpose (CI does not call it).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# A CPU build of this torch lies on the project machines' disk; other versions pull GBs of CUDA.
TORCH := torch==2.13.0
DEMO_EXTRAS := plot,progress,results,dev
TEST_EXTRAS := all,ray,syllabus,dev,jax,docs,release,wandb
LOCK_DEMO := requirements/demo.txt
LOCK_TEST := requirements/test.txt
# The build backend comes from the lock too: no isolated build environment with other versions.
INSTALL = pip install -q --no-build-isolation
LOCK_VENV := .venv-lock
LATEST_VENV := .venv-latest

.PHONY: venv venv-all demo test docs dist lint bench lock test-latest clean results results-check

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q -c $(LOCK_DEMO) pip setuptools

venv: $(BIN)/python
	$(BIN)/$(INSTALL) -c $(LOCK_DEMO) -e ".[$(DEMO_EXTRAS)]"

venv-all: $(BIN)/python
	$(BIN)/$(INSTALL) -c $(LOCK_TEST) "$(TORCH)"
	$(BIN)/$(INSTALL) -c $(LOCK_TEST) -e ".[$(TEST_EXTRAS)]"

demo: venv
	$(BIN)/spalp reproduce table1 --quick --out runs/table1-quick

# SPALP_LOCK makes tests/test_lock.py check that the installed versions are the lock's.
test: venv-all
	$(BIN)/ruff check .
	SPALP_LOCK=$(LOCK_TEST) MPLBACKEND=Agg $(BIN)/python -m pytest -q
	$(BIN)/python scripts/results_docs.py --check
	$(MKDOCS)

# The docs site in site/ (mkdocs.yml): the guide pages, the results, the API reference from the
# docstrings. --strict: a warning (a broken link, a docstring griffe cannot parse) fails the build.
MKDOCS = NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet --site-dir site
docs: venv-all
	$(MKDOCS)

# The release files in dist/ (sdist and wheel), built with the lock's setuptools, and checked.
dist: venv-all
	rm -rf dist
	$(BIN)/python -m build --no-isolation --outdir dist
	$(BIN)/twine check --strict dist/*

# The tables of docs/results from the per-run data of docs/results/data/ (scripts/results_docs.py).
results-check: venv
	$(BIN)/python scripts/results_docs.py --check

results: venv
	$(BIN)/python scripts/results_docs.py --write
	MPLBACKEND=Agg $(BIN)/python scripts/results_docs.py --figures

lint: venv
	$(BIN)/ruff check .

bench: venv
	$(BIN)/python benchmarks/teacher_overhead.py

# Resolve the pyproject ranges afresh (torch held at $(TORCH)), then pin the demo set inside it.
lock:
	rm -rf $(LOCK_VENV)
	$(PY) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/pip install -q --upgrade pip "setuptools>=77"
	$(LOCK_VENV)/bin/$(INSTALL) "$(TORCH)"
	$(LOCK_VENV)/bin/$(INSTALL) -e ".[$(TEST_EXTRAS)]"
	$(PY) scripts/write_lock.py $(LOCK_VENV)/bin/python $(LOCK_TEST) --extras $(TEST_EXTRAS)
	rm -rf $(LOCK_VENV)
	$(PY) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/pip install -q -c $(LOCK_TEST) pip setuptools
	$(LOCK_VENV)/bin/$(INSTALL) -c $(LOCK_TEST) -e ".[$(DEMO_EXTRAS)]"
	$(PY) scripts/write_lock.py $(LOCK_VENV)/bin/python $(LOCK_DEMO) --extras $(DEMO_EXTRAS)
	rm -rf $(LOCK_VENV)

test-latest:
	rm -rf $(LATEST_VENV)
	$(PY) -m venv $(LATEST_VENV)
	$(LATEST_VENV)/bin/pip install -q --upgrade pip "setuptools>=77"
	echo "$(TORCH)" > $(LATEST_VENV)/torch.txt  # torch stays: newer ones are GBs of CUDA here
	$(LATEST_VENV)/bin/$(INSTALL) -c $(LATEST_VENV)/torch.txt --upgrade --upgrade-strategy eager \
		-e ".[$(TEST_EXTRAS)]"
	$(LATEST_VENV)/bin/pip list --format=freeze
	$(LATEST_VENV)/bin/ruff check .
	MPLBACKEND=Agg $(LATEST_VENV)/bin/python -m pytest -q

clean:
	rm -rf $(VENV) $(LOCK_VENV) $(LATEST_VENV) build dist site src/*.egg-info
