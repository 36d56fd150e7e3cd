# weatherfit — `make install` then `make test` set everything up and test it.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
SOURCE ?=
DATASET_DIR ?= data/us_tmy3_ou

.PHONY: zoo zoo-v3 evaluate-zoo milestone milestone-full install browser lint test test-slow test-original docs dataset evaluate benchmark report clean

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

# Regenerating data/reference from a mirror of the original repository (ORIGINAL_MIRROR=path).
# Not in `make test`: CI has no mirror, and under CI=true a skipped test fails the run.
test-original:
	$(PY) -m pytest -q -m original_mirror

# The documentation site (MkDocs + mkdocstrings, mkdocs.yml): strict, every warning an error;
# -> build/docs (open build/docs/index.html). tests/test_docs.py builds it too, so CI does.
docs:
	$(PY) -m mkdocs build --strict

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

# The reproduction at a stated budget (docs/reproduction.md): train the zoo, evaluate it, build
# the report. Each step is resumable: rerun to continue. Training uses the default schedule
# (the original code's: 3 envs x full years = 26,280 transitions per PPO update, 40 epochs
# of minibatch 128, lr 5e-5) for ZOO_TIMESTEPS per run: 1,051,200 = 40 updates, the budget
# of the committed runs/zoo (the paper: 3 M; ZOO_TIMESTEPS=3153600 extends them toward it);
# ZOO_DAYS=D trains on D-day windows instead. A run folder that exists resumes with the
# settings its run.json records. (The gamma ablation in runs/zoo: runs/zoo/README.md.)
ZOO_TIMESTEPS ?= 1051200
ZOO_DAYS ?=
ZOO_OUT ?= runs/zoo
ZOO_TRAIN_ARGS ?= --eval-every 15 --checkpoint-every 3
ZOO_RUNS = $(patsubst %/run.json,%,$(wildcard $(ZOO_OUT)/*/run.json))
zoo:
	$(PY) -m training sweep --algos vanilla dr rplr activerl activeplr --seeds 0 1 2 \
		--timesteps $(ZOO_TIMESTEPS) $(if $(ZOO_DAYS),--episode-days $(ZOO_DAYS),) --out $(ZOO_OUT) \
		-- $(ZOO_TRAIN_ARGS)
# The paper's evaluation protocol on the zoo (docs/reproduction.md): the runs under ZOO_OUT and
# both baselines, full-year episodes from 1 January (EVAL_DAYS=D for D-day test episodes), into
# ZOO_RESULTS. Resumable: rerun to continue (add EVAL_ARGS=--retry-failed after failures).
#  1. phi0 + the 5 extremes, 1 h and 15 min, eval seeds 0 1 2, deterministic actions, the
#     15 min mean convention, then the original's last-sub-step convention (15 min only:
#     at 1 h both are the same episode);
#  2. the same with the original's stochastic actions (trained runs only: the RBC and random
#     controllers act the same in both modes, the report takes theirs from step 1);
#  3. the runs' untrained policies (RUN/initial) on phi0 at 1 h, eval seeds 0 1 2,
#     deterministic (the policy mean: a fixed thermostat), then with sampled actions (as the
#     original's untrained agent acted): the report's learning proof in both action modes
#     (the final policies and the baselines played the same episodes in steps 1 and 2);
#  4. US-120 at 1 h, eval seed 0, every agent;
#  5. US-120 with each station's real EPW at 1 h, eval seed 0: vanilla, ActivePLR, ActiveRL,
#     RBC and random (the OU surrogate against real weather).
ZOO_RESULTS ?= results/zoo
ZOO_REPORT ?= reports/out/zoo
# Empty: full years. (A leftover `EVAL_DAYS ?= 14` of the first zoo once preceded this line
# and, `?=` keeping the first value, made every step 14-day episodes; a test pins it now.)
EVAL_DAYS ?=
# The runs' untrained policies (saved by training as RUN/initial).
INITIAL_RUNS = $(patsubst %/run.json,%,$(wildcard $(addsuffix /initial/run.json,$(ZOO_RUNS))))
# The real-weather set is the issue's three algorithms only: `activerl-s%`, not `activerl-%`,
# so the labelled gamma ablation (`activerl-gamma0.005-s*`, 360 more annual episodes) is left out.
REAL_WEATHER_RUNS = $(filter $(ZOO_OUT)/vanilla-s% $(ZOO_OUT)/activeplr-s% $(ZOO_OUT)/activerl-s%,$(ZOO_RUNS))
ZOO_EVAL = $(PY) -m evaluation run --out $(ZOO_RESULTS) $(if $(EVAL_DAYS),--episode-days $(EVAL_DAYS),) $(EVAL_ARGS)
HANDCRAFTED = --scenarios phi0 extreme --seeds 0 1 2
# A step that ends 1 (some episodes failed; they are recorded, see ZOO_RESULTS/errors/) lets
# the later steps run, so one weather that EnergyPlus cannot simulate does not hold up the
# rest; any other status (2 bad input, 130 interrupted) stops. The last line ends 1 while any
# episode of the folder is failed (rerun with EVAL_ARGS=--retry-failed).
NEXT_STEP_ON_FAILED = || { rc=$$?; [ $$rc -eq 1 ] || exit $$rc; }
# Steps 1-3 of the protocol, shared by evaluate-zoo and milestone-full (a canned recipe):
# $(1) the evaluation command with its --out, $(2) the trained agents, $(3) their untrained
# policies, $(4) the fidelities of the mean-convention steps ("1h 15min" for the whole
# protocol; "1h" for a milestone, which plays 15 min with the last-sub-step convention only).
define PHI0_EXTREMES
	$(1) --agents $(2) rbc random $(HANDCRAFTED) --fidelity $(4) $(NEXT_STEP_ON_FAILED)
	$(1) --agents $(2) rbc random $(HANDCRAFTED) --fidelity 15min --reward-aggregation last $(NEXT_STEP_ON_FAILED)
	$(1) --agents $(2) $(HANDCRAFTED) --fidelity $(4) --actions stochastic $(NEXT_STEP_ON_FAILED)
	$(1) --agents $(2) $(HANDCRAFTED) --fidelity 15min --reward-aggregation last --actions stochastic $(NEXT_STEP_ON_FAILED)
	$(if $(3),$(1) --agents $(3) --scenarios phi0 --fidelity 1h --seeds 0 1 2 $(NEXT_STEP_ON_FAILED),@echo "make $@: no RUN/initial under ZOO_OUT=$(ZOO_OUT): the report will have no learning proof")
	$(if $(3),$(1) --agents $(3) --scenarios phi0 --fidelity 1h --seeds 0 1 2 --actions stochastic $(NEXT_STEP_ON_FAILED),)
endef
evaluate-zoo:
	@test -n "$(ZOO_RUNS)" || { echo "make evaluate-zoo: no run folders (*/run.json) under ZOO_OUT=$(ZOO_OUT)" >&2; exit 2; }
	$(call PHI0_EXTREMES,$(ZOO_EVAL),$(ZOO_RUNS),$(INITIAL_RUNS),1h 15min)
	$(ZOO_EVAL) --agents $(ZOO_RUNS) rbc random --scenarios us120 --fidelity 1h --seeds 0 $(NEXT_STEP_ON_FAILED)
	$(ZOO_EVAL) --agents $(REAL_WEATHER_RUNS) rbc random --scenarios us120 --fidelity 1h --seeds 0 --weather real $(NEXT_STEP_ON_FAILED)
	$(PY) -m evaluation summary $(ZOO_RESULTS) --check

# A milestone of the zoo (the report rebuilt at 250 k, 500 k and 1 M steps per run): once every
# run under ZOO_OUT has at least MILESTONE thousand steps, evaluate each run's latest checkpoint
# on phi0 and the 5 extremes, full years at 1 h, eval seed 0, with the original's sampled
# actions (RBC and random: deterministic, they act the same either way), into
# results/zoo-<MILESTONE>k, and build reports/out/zoo-<MILESTONE>k from it. A cheap
# subset of `make evaluate-zoo` (120 annual episodes), so each landing shows where the
# reproduction stands; resumable like it.
MILESTONE ?= 250
MILESTONE_RESULTS ?= results/zoo-$(MILESTONE)k
MILESTONE_REPORT ?= reports/out/zoo-$(MILESTONE)k
MILESTONE_EVAL = $(PY) -m evaluation run --out $(MILESTONE_RESULTS) --scenarios phi0 extreme --seeds 0 \
	--fidelity 1h $(EVAL_ARGS)
milestone:
	@test -n "$(ZOO_RUNS)" || { echo "make milestone: no run folders (*/run.json) under ZOO_OUT=$(ZOO_OUT)" >&2; exit 2; }
	$(PY) -m training status $(ZOO_OUT) --require-timesteps $(MILESTONE)000
	$(MILESTONE_EVAL) --agents $(ZOO_RUNS) --actions stochastic $(NEXT_STEP_ON_FAILED)
	$(MILESTONE_EVAL) --agents rbc random $(NEXT_STEP_ON_FAILED)
	$(PY) -m reports build $(MILESTONE_RESULTS) --out $(MILESTONE_REPORT) $(REPORT_ARGS)
	$(PY) -m evaluation summary $(MILESTONE_RESULTS) --check

# Reproduction v3 (issue 30, docs/reproduction.md): the five curricula x seeds 0 1 2 on the
# paper's building at the paper's budget, V3_TIMESTEPS = 3,153,600 steps per run (120 updates),
# into runs/zoo-v3; and the anchoring ablation, ActiveRL and ActivePLR with the original's
# `--anchor first-observation`, 3 seeds x 1,051,200 steps, into runs/zoo-v3-firstobs (a folder
# of its own, so `training status runs/zoo-v3 --require-timesteps 3153600` gates the main runs).
# Resumable: rerun to continue. Trained in stages (V3_TIMESTEPS=1051200, then 2102400, then
# 3153600) so that each milestone's models are the runs' final ones when it is evaluated.
V3_OUT ?= runs/zoo-v3
V3_ABLATION_OUT ?= runs/zoo-v3-firstobs
V3_TIMESTEPS ?= 3153600
V3_ABLATION_TIMESTEPS ?= 1051200
zoo-v3:
	$(PY) -m training sweep --algos vanilla dr rplr activerl activeplr --seeds 0 1 2 \
		--timesteps $(V3_TIMESTEPS) --out $(V3_OUT) -- $(ZOO_TRAIN_ARGS)
	$(PY) -m training sweep --algos activerl activeplr --seeds 0 1 2 --anchor first-observation \
		--timesteps $(V3_ABLATION_TIMESTEPS) --out $(V3_ABLATION_OUT) -- $(ZOO_TRAIN_ARGS)

# A full milestone of v3 (issue 30): once every run under ZOO_OUT has MILESTONE thousand steps,
# the runs' models and both baselines on phi0 + the 5 extremes at 1 h and at 15 min (the
# original's last-sub-step convention), eval seeds 0 1 2, deterministic, then the runs with
# the original's stochastic actions; the untrained policies on phi0 at 1 h in both action modes
# (the learning proof); into results/<zoo>-<MILESTONE>k and reports/out/<zoo>-<MILESTONE>k.
#   make milestone-full ZOO_OUT=runs/zoo-v3 MILESTONE=1000 MILESTONE_EXTRA=runs/zoo-v3-firstobs/*
# MILESTONE_EXTRA: more agents for the same episodes (the ablation's runs at 1 M).
MILESTONE_EXTRA ?=
MILESTONE_NAME = $(notdir $(patsubst %/,%,$(ZOO_OUT)))-$(MILESTONE)k
FULL_RESULTS ?= results/$(MILESTONE_NAME)
FULL_REPORT ?= reports/out/$(MILESTONE_NAME)
FULL_AGENTS = $(ZOO_RUNS) $(patsubst %/run.json,%,$(wildcard $(addsuffix /run.json,$(MILESTONE_EXTRA))))
FULL_INITIAL = $(patsubst %/run.json,%,$(wildcard $(addsuffix /initial/run.json,$(FULL_AGENTS))))
FULL_EVAL = $(PY) -m evaluation run --out $(FULL_RESULTS) $(EVAL_ARGS)
milestone-full:
	@test -n "$(ZOO_RUNS)" || { echo "make milestone-full: no run folders (*/run.json) under ZOO_OUT=$(ZOO_OUT)" >&2; exit 2; }
	$(PY) -m training status $(ZOO_OUT) --require-timesteps $(MILESTONE)000
	$(call PHI0_EXTREMES,$(FULL_EVAL),$(FULL_AGENTS),$(FULL_INITIAL),1h)
	$(PY) -m reports build $(FULL_RESULTS) --out $(FULL_REPORT) $(REPORT_ARGS)
	$(PY) -m evaluation summary $(FULL_RESULTS) --check

benchmark:
	$(PY) benchmarks/bench_dataset.py
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_agents.py
	$(PY) benchmarks/bench_training.py
	$(PY) benchmarks/bench_evaluation.py

# HTML + Markdown report of the zoo's evaluation (ZOO_RESULTS from `make evaluate-zoo`) with the
# paper's protocol: stochastic actions where evaluated, the original's 15 min convention (the
# mean one beside), the paper's ratios of means deciding the verdicts. REPORT_ARGS for e.g.
# `--actions deterministic`.
REPORT_RESULTS ?= $(ZOO_RESULTS)
REPORT_OUT ?= $(ZOO_REPORT)
REPORT_ARGS ?=
report:
	$(PY) -m reports build $(REPORT_RESULTS) --out $(REPORT_OUT) $(REPORT_ARGS)

clean:
	rm -rf .pytest_cache build *.egg-info
