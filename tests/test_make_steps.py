"""The multi-step Makefile targets: an episode failure lets later steps run, bad input stops.

`make evaluate-zoo` and `make milestone` run with PY pointing at a stand-in that logs its
arguments and exits with a chosen status (the evaluation itself is tested elsewhere); this
pins down the recipe's control flow with the real make.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


@pytest.fixture
def fake_py(tmp_path):
    script = tmp_path / "py"
    script.write_text(textwrap.dedent("""\
        #!/bin/sh
        echo "$*" >> "$FAKE_LOG"
        case "$*" in
          *"evaluation run"*) exit "${FAKE_RC_RUN:-0}" ;;
          *"evaluation summary"*) exit "${FAKE_RC_SUMMARY:-0}" ;;
        esac
        exit 0
        """))
    script.chmod(0o755)
    runs = tmp_path / "zoo"
    for name in ("vanilla-s0", "activeplr-s0", "activerl-s0", "activerl-gamma0.005-s0", "dr-s0"):
        (runs / name).mkdir(parents=True)
        (runs / name / "run.json").write_text("{}")
    for name in ("vanilla-s0", "dr-s0"):  # two runs saved their untrained policy
        (runs / name / "initial").mkdir()
        (runs / name / "initial" / "run.json").write_text("{}")
    return script, runs


def _make(target, fake_py, tmp_path, *make_vars, **rc):
    script, runs = fake_py
    log = tmp_path / f"{target}-{'-'.join([*make_vars, *(f'{k}{v}' for k, v in rc.items())])}.log"
    env = {k: v for k, v in os.environ.items() if k not in ("EVAL_DAYS", "EVAL_ARGS", "MAKEFLAGS")}
    env = {**env, "FAKE_LOG": str(log), **{k: str(v) for k, v in rc.items()}}
    p = subprocess.run(["make", "-s", "-C", str(REPO), target, f"PY={script}", f"ZOO_OUT={runs}",
                        f"ZOO_RESULTS={tmp_path / 'res'}", f"MILESTONE_RESULTS={tmp_path / 'ms'}",
                        f"MILESTONE_REPORT={tmp_path / 'ms-report'}", *make_vars],
                       env=env, capture_output=True, text=True, timeout=60)
    calls = log.read_text().splitlines() if log.exists() else []
    return p.returncode, calls


def test_evaluate_zoo_goes_on_past_failed_episodes_and_ends_failed(fake_py, tmp_path):
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path)
    assert rc == 0 and len(calls) == 9 and calls[-1].endswith("--check")
    assert sum("evaluation run" in c for c in calls) == 8
    # every step ends 1 (some episodes failed): all eight still run, the check decides
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path, FAKE_RC_RUN=1, FAKE_RC_SUMMARY=1)
    assert rc != 0 and len(calls) == 9 and "--weather real" in calls[7]
    # bad input (2) stops at the first step
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path, FAKE_RC_RUN=2)
    assert rc != 0 and len(calls) == 1


def test_evaluate_zoo_and_milestone_play_full_years_unless_eval_days_is_given(fake_py, tmp_path):
    for target in ("evaluate-zoo", "milestone"):
        rc, calls = _make(target, fake_py, tmp_path)
        runs = [c for c in calls if "evaluation run" in c]
        assert rc == 0 and runs and not any("--episode-days" in c for c in runs), (target, runs)
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path, "EVAL_DAYS=1")
    runs = [c for c in calls if "evaluation run" in c]
    assert rc == 0 and len(runs) == 8 and all(" --episode-days 1 " in f"{c} " for c in runs)


def _agents(call):
    args = call.split()
    start = args.index("--agents") + 1
    end = next(i for i in range(start, len(args)) if args[i].startswith("--"))
    return [Path(a).name for a in args[start:end]]


def test_evaluate_zoo_takes_every_run_to_us120_and_the_three_algorithms_to_real_weather(fake_py, tmp_path):
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path)
    us120 = [c for c in calls if "us120" in c]
    assert rc == 0 and len(us120) == 2 and "--weather real" in us120[1]
    assert sorted(_agents(us120[0])) == sorted(["vanilla-s0", "activeplr-s0", "activerl-s0",
                                                "activerl-gamma0.005-s0", "dr-s0", "rbc", "random"])
    # the labelled ablation and DR are not in the real-weather set
    assert sorted(_agents(us120[1])) == ["activeplr-s0", "activerl-s0", "random", "rbc", "vanilla-s0"]


def test_milestone_builds_its_report_after_failed_episodes_and_stops_on_bad_input(fake_py, tmp_path):
    rc, calls = _make("milestone", fake_py, tmp_path, FAKE_RC_RUN=1, FAKE_RC_SUMMARY=1)
    steps = [c.split()[1] for c in calls]
    assert rc != 0 and steps == ["training", "evaluation", "evaluation", "reports", "evaluation"]
    assert calls[-1].endswith("--check")
    rc, calls = _make("milestone", fake_py, tmp_path)
    assert rc == 0 and len(calls) == 5
    rc, calls = _make("milestone", fake_py, tmp_path, FAKE_RC_RUN=2)
    assert rc != 0 and len(calls) == 2  # the status check, then the first step


def test_evaluate_zoo_plays_the_untrained_policies_on_phi0_for_the_learning_proof(fake_py, tmp_path):
    script, runs = fake_py
    rc, calls = _make("evaluate-zoo", fake_py, tmp_path)
    initial = [c for c in calls if "/initial" in c]
    assert rc == 0 and len(initial) == 2  # the policy mean, then sampled actions (the original's)
    for call in initial:
        agents = call.split("--agents", 1)[1].split(" --")[0].split()
        assert sorted(agents) == sorted([str(runs / "dr-s0" / "initial"), str(runs / "vanilla-s0" / "initial")])
        assert " --scenarios phi0 --fidelity 1h --seeds 0 1 2" in call
    assert "--actions" not in initial[0] and initial[1].rstrip().endswith("--actions stochastic")
    # no RUN/initial at all: the step says so and the others run
    for name in ("vanilla-s0", "dr-s0"):
        (runs / name / "initial" / "run.json").unlink()
    p = subprocess.run(["make", "-s", "-C", str(REPO), "evaluate-zoo", f"PY={script}", f"ZOO_OUT={runs}",
                        f"ZOO_RESULTS={tmp_path / 'res2'}"],
                       env={**os.environ, "FAKE_LOG": str(tmp_path / "none.log")},
                       capture_output=True, text=True, timeout=60)
    calls = (tmp_path / "none.log").read_text().splitlines()
    assert p.returncode == 0 and sum("evaluation run" in c for c in calls) == 6
    assert "no RUN/initial under ZOO_OUT=" in p.stdout and not any("/initial" in c for c in calls)


def test_milestone_full_plays_the_protocols_phi0_and_extremes_steps_with_the_extra_agents(fake_py, tmp_path):
    # milestone-full and evaluate-zoo share their phi0 + extremes steps (one canned recipe);
    # a milestone plays 15 min with the original's last-sub-step convention only.
    script, runs = fake_py
    extra = tmp_path / "ablation" / "activerl-s0"
    (extra / "initial").mkdir(parents=True)
    (extra / "run.json").write_text("{}")
    (extra / "initial" / "run.json").write_text("{}")
    log = tmp_path / "milestone-full.log"
    p = subprocess.run(["make", "-s", "-C", str(REPO), "milestone-full", f"PY={script}", f"ZOO_OUT={runs}",
                        "MILESTONE=1000", f"MILESTONE_EXTRA={extra.parent}/*", f"FULL_RESULTS={tmp_path / 'full'}",
                        f"FULL_REPORT={tmp_path / 'full-report'}"],
                       env={**{k: v for k, v in os.environ.items() if k not in ("EVAL_ARGS", "MAKEFLAGS")},
                            "FAKE_LOG": str(log)}, capture_output=True, text=True, timeout=60)
    rc, calls = p.returncode, log.read_text().splitlines()
    steps = [c.split()[1] for c in calls]
    assert rc == 0 and steps == ["training"] + ["evaluation"] * 6 + ["reports", "evaluation"]
    assert calls[0].endswith(f"status {runs} --require-timesteps 1000000")
    def agents_of(call):
        args = call.split()
        start = args.index("--agents") + 1
        return args[start:next(i for i in range(start, len(args)) if args[i].startswith("--"))]

    runs_calls = [c for c in calls if "evaluation run" in c]
    assert all(f"--out {tmp_path / 'full'}" in c for c in runs_calls)
    trained, initial = runs_calls[:4], runs_calls[4:]
    for call in trained:
        agents = agents_of(call)
        assert str(extra) in agents and str(runs / "vanilla-s0") in agents
        assert "--scenarios phi0 extreme --seeds 0 1 2" in call
        fidelity = call.split("--fidelity ", 1)[1].split(" --")[0].split()
        assert fidelity == (["15min"] if "--reward-aggregation last" in call else ["1h"])
    assert [("rbc" in agents_of(c), "--actions stochastic" in c) for c in trained] == \
        [(True, False), (True, False), (False, True), (False, True)]
    for call in initial:
        trained_dirs = (runs / "dr-s0", runs / "vanilla-s0", extra)
        assert sorted(agents_of(call)) == sorted(str(p / "initial") for p in trained_dirs)
    assert calls[-2].split()[:3] == ["-m", "reports", "build"] and calls[-1].endswith("--check")
