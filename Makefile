# weatherfit — `make install` then `make test` set everything up and test it.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
SOURCE ?=
DATASET_DIR ?= data/us_tmy3_ou

.PHONY: install test test-slow dataset benchmark clean

install:
	test -x $(PY) || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'

test:
	$(PY) -m pytest -q

test-slow:
	$(PY) -m pytest -q -m slow

# The main job: the 120x5x3 configuration dataset (SOURCE=... to choose the EPWs).
dataset:
	$(PY) -m weatherfit dataset --n 120 --seed 0 --out $(DATASET_DIR) $(if $(SOURCE),--source $(SOURCE),)

benchmark:
	$(PY) benchmarks/bench_dataset.py
	$(PY) benchmarks/bench_env.py

clean:
	rm -rf .pytest_cache build *.egg-info
