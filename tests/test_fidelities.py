"""The fidelities have one home (weatherfit.fidelities): no other module spells their names."""
from __future__ import annotations

import ast
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("weatherfit", "training", "evaluation", "reports")
HOME = REPO / "weatherfit" / "fidelities.py"


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py"))


def _spelled(source: str, name: str) -> list[str]:
    """``name:line: value`` of every string literal in ``source`` that is a fidelity's name."""
    from weatherfit.fidelities import FIDELITIES

    return [f"{name}:{node.lineno}: {node.value!r}" for node in ast.walk(ast.parse(source, name))
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in FIDELITIES]


def test_no_module_but_the_home_spells_a_fidelity():
    modules = _modules()
    assert HOME in modules and len(modules) > 100  # the walk found the project's modules
    found = [hit for path in modules if path != HOME
             for hit in _spelled(path.read_text(), str(path.relative_to(REPO)))]
    assert not found, "fidelity names outside weatherfit/fidelities.py:\n" + "\n".join(found)


def test_the_walk_sees_a_spelled_fidelity_and_not_prose():
    source = 'def f(df):\n    """Rows at 1h."""\n    return df[df["fidelity"] == "15min"], {"1h": 0}\n'
    assert sorted(_spelled(source, "m.py")) == ["m.py:3: '15min'", "m.py:3: '1h'"]


def test_names_steps_and_order_keep_their_on_disk_values():
    from weatherfit import fidelities as f

    # The results' column values and the --fidelity spellings, unchanged.
    assert f.FIDELITIES == {"1h": 1, "15min": 4} and list(f.FIDELITIES) == ["1h", "15min"]
    assert (f.TRAINING_FIDELITY, f.SIM2REAL_FIDELITY) == ("1h", "15min")
    assert [f.display_rank(n) for n in ("1h", "15min", "5min", None)] == [0, 1, 2, 2]
    assert f.slowest_first(["1h", "15min", "1h"]) == ["15min", "1h"]
    assert f.name_of_steps(4) == "15min" and f.name_of_steps(2) is None
    with pytest.raises(ValueError, match=r"unknown fidelity '5min'; choose from \['1h', '15min'\]"):
        f.get_fidelity("5min")


def test_the_project_uses_the_home():
    import evaluation.cli
    import evaluation.schema
    import training.cli
    from weatherfit.fidelities import FIDELITIES

    assert evaluation.schema.FIDELITIES is FIDELITIES
    run = next(a for a in evaluation.cli.build_parser()._subparsers._group_actions[0].choices["run"]._actions
               if a.dest == "fidelity")
    assert run.choices == list(FIDELITIES) and run.default == list(FIDELITIES)
    simulate = next(a for a in training.cli.build_parser()._subparsers._group_actions[0].choices["simulate"]._actions
                    if a.dest == "timesteps_per_hour")
    assert list(simulate.choices) == list(FIDELITIES.values())


def test_reports_show_the_training_fidelity_first_and_evaluations_start_with_the_slowest():
    from evaluation.agents import AgentSpec
    from evaluation.runner import plan_tasks
    from reports.tables import per_scenario_rewards
    from weatherfit.scenarios import load_scenarios

    phi0 = load_scenarios(["phi0"])
    tasks = plan_tasks([AgentSpec("rbc", "rbc", None)], phi0, ["1h", "15min"], [0])
    assert [t.fidelity for t in tasks] == ["15min", "1h"]
    rows = pd.DataFrame([{"algo": "rbc", "train_seed": None, "agent": "rbc", "scenario_set": "phi0",
                          "scenario": "phi0", "weather": "ou", "fidelity": fid, "eval_seed": 0,
                          "reward_mean": r} for fid, r in (("15min", -2.0), ("1h", -1.0))])
    assert list(per_scenario_rewards(rows)["fidelity"]) == ["1h", "15min"]
