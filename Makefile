# Every target creates (or reuses) its own virtual environment in .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# A CPU build of this torch lies on the project machines' disk; other versions pull GBs of CUDA.
TORCH := torch==2.13.0

.PHONY: venv venv-all demo test lint bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

venv: $(BIN)/python
	$(BIN)/pip install -q -e ".[plot,progress,results,dev]"

venv-all: $(BIN)/python
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[all,ray,dev]"

demo: venv
	$(BIN)/spalp reproduce table1 --quick --out runs/table1-quick

test: venv-all
	$(BIN)/ruff check .
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check .

bench: venv
	$(BIN)/python benchmarks/teacher_overhead.py

clean:
	rm -rf $(VENV) build dist src/*.egg-info
