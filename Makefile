# weatherfit — `make install` then `make test` set everything up and test it.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
SOURCE ?=
DATASET_DIR ?= data/us_tmy3_ou

.PHONY: zoo evaluate-zoo install browser lint test test-slow dataset evaluate benchmark report clean

install: browser
	test -x $(PY) || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'

# Headless Chromium for the report's browser test (Debian package; needs root for apt-get).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "note: install Chromium (Debian: apt-get install chromium) for the report browser test"; fi; }

# ruff (pyproject [tool.ruff]: pycodestyle, pyflakes, bugbear, pyupgrade, complexity <= 15,
# numpy docstrings) runs first, so CI fails on a lint error before the suite starts.
lint:
	$(PY) -m ruff check .

test: lint
	$(PY) -m pytest -q

test-slow:
	$(PY) -m pytest -q -m slow

# The main job: the 120x5x3 configuration dataset (SOURCE=... to choose the EPWs).
dataset:
	$(PY) -m weatherfit dataset --n 120 --seed 0 --out $(DATASET_DIR) $(if $(SOURCE),--source $(SOURCE),)

# The standard evaluation: every trained run under runs/ (the zoo: runs/zoo/*), both
# baselines, all 126 scenarios, both fidelities, full-year episodes; resumable (rerun to
# continue), EVAL_ARGS for e.g. `--executor ray --address auto` or `--episode-days 7`.
RUNS := $(patsubst %/run.json,%,$(wildcard runs/*/run.json runs/zoo/*/run.json))
EVAL_OUT ?= results/standard
EVAL_SEEDS ?= 0 1 2
EVAL_ARGS ?=
evaluate:
	$(PY) -m evaluation run --agents $(RUNS) rbc random --scenarios phi0 extreme us120 \
		--fidelity 1h 15min --seeds $(EVAL_SEEDS) --out $(EVAL_OUT) $(EVAL_ARGS)

# The reproduction at a stated budget (README "Results"): train the zoo, evaluate it, build
# the report. Each step is resumable: rerun to continue. Training uses the default schedule
# (the original code's: 3 envs x full years = 26,280 transitions per PPO update, 40 epochs
# of minibatch 128, lr 5e-5; ZOO_TIMESTEPS=262800 is 10 updates per run); ZOO_DAYS=D
# trains on D-day windows instead. A run folder that exists resumes with the settings its
# run.json records (the committed runs/zoo: 7-day windows, 1 env, SB3's loss).
ZOO_TIMESTEPS ?= 262800
ZOO_DAYS ?=
ZOO_OUT ?= runs/zoo
ZOO_TRAIN_ARGS ?= --eval-every 30
EVAL_DAYS ?= 14
ZOO_RUNS = $(patsubst %/run.json,%,$(wildcard $(ZOO_OUT)/*/run.json))
zoo:
	$(PY) -m training sweep --algos vanilla dr rplr activerl activeplr --seeds 0 1 2 \
		--timesteps $(ZOO_TIMESTEPS) $(if $(ZOO_DAYS),--episode-days $(ZOO_DAYS),) --out $(ZOO_OUT) \
		-- $(ZOO_TRAIN_ARGS)
evaluate-zoo:
	$(PY) -m evaluation run --agents $(ZOO_RUNS) rbc random --scenarios phi0 extreme \
		--fidelity 1h 15min --seeds 0 1 2 --episode-days $(EVAL_DAYS) --out results/zoo $(EVAL_ARGS)
	$(PY) -m evaluation run --agents $(ZOO_RUNS) rbc random --scenarios us120 \
		--fidelity 1h 15min --seeds 0 --episode-days $(EVAL_DAYS) --out results/zoo $(EVAL_ARGS)

benchmark:
	$(PY) benchmarks/bench_dataset.py
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_agents.py
	$(PY) benchmarks/bench_training.py
	$(PY) benchmarks/bench_evaluation.py

# HTML + Markdown comparison report of the standard evaluation (results/zoo from `make evaluate`).
REPORT_RESULTS ?= results/zoo
REPORT_OUT ?= reports/out/zoo
report:
	$(PY) -m reports build $(REPORT_RESULTS) --out $(REPORT_OUT)

clean:
	rm -rf .pytest_cache build *.egg-info
