"""Episode metrics by hand, and the CLI's argument handling (no episodes run here)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from evaluation.cli import main, select_scenarios
from evaluation.metrics import episode_traces
from training.env.metrics import episode_metrics


def info(month, day, hour, power, ppd, occ, e, c):
    return dict(power_w=power, ppd=ppd, occupants=occ, energy_term=e, comfort_term=c,
                comfort_violation=bool(occ > 0 and ppd > 20), month=month, day=day, hour=hour,
                heating_setpoint=20.0, cooling_setpoint=25.0, zone_temp=22.0, outdoor_temp=30.0)


def test_episode_metrics_by_hand():
    infos = [
        info(1, 31, 22, 1000.0, 30.0, 0, -0.05, 0.0),  # unoccupied: PPD 30 is no violation
        info(1, 31, 23, 3000.0, 25.0, 5, -0.15, -1.25),  # violation on Jan 31
        info(2, 1, 0, 0.0, 10.0, 5, 0.0, 0.0),
        info(2, 1, 1, 2000.0, 40.0, 5, -0.10, -2.0),  # violation on Feb 1
        info(2, 1, 2, 2000.0, 50.0, 5, -0.10, -2.5),  # same day again
    ]
    rewards = [i["energy_term"] + i["comfort_term"] for i in infos]
    m = episode_metrics(rewards, infos)
    assert m["steps"] == 5
    assert m["reward_sum"] == pytest.approx(-6.15)
    assert m["reward_mean"] == pytest.approx(-6.15 / 5)
    assert m["energy_kwh"] == pytest.approx(8.0)  # 8000 W x 1 h
    assert m["mean_power_w"] == pytest.approx(1600.0)
    assert m["power_penalty_mean"] == pytest.approx(-0.4 / 5)
    assert m["comfort_penalty_mean"] == pytest.approx(-5.75 / 5)
    assert m["comfort_violation_pct"] == pytest.approx(75.0)  # 3 of 4 occupied steps
    assert m["comfort_violation_days"] == 2
    assert m["ppd_mean_occupied"] == pytest.approx((25 + 10 + 40 + 50) / 4)
    assert (m["first_month"], m["first_day"]) == (1, 31)


def test_the_simulate_command_reports_the_evaluation_metrics():
    # ``python -m training simulate`` and the results table share one definition of energy
    # and comfort (training.env.metrics): its days add up to the episode's metrics.
    import pandas as pd

    from training.cli import daily_summary

    infos = [info(1 + d // 40, 1 + d % 28, d % 24, 500.0 + 37.0 * d, (d * 7) % 45, d % 3, -0.01, -0.1)
             for d in range(90)]
    rewards = [-0.11] * len(infos)
    m = episode_metrics(rewards, infos)
    table = daily_summary(pd.DataFrame([{**i, "reward": r} for i, r in zip(infos, rewards, strict=True)]))
    assert table["energy_kwh"].sum() == pytest.approx(m["energy_kwh"], rel=1e-12)
    assert int(table["violation_hours"].sum()) == sum(i["comfort_violation"] for i in infos) > 0
    assert int((table["violation_hours"] > 0).sum()) == m["comfort_violation_days"]
    assert table["reward_sum"].sum() == pytest.approx(m["reward_sum"])


def test_episode_metrics_unoccupied_and_errors():
    infos = [info(1, 1, h, 100.0, 5.0, 0, -0.005, 0.0) for h in range(3)]
    m = episode_metrics([-0.005] * 3, infos)
    assert math.isnan(m["comfort_violation_pct"]) and math.isnan(m["ppd_mean_occupied"])
    assert m["comfort_violation_days"] == 0
    with pytest.raises(ValueError, match="2 rewards but 3 infos"):
        episode_metrics([0.0, 0.0], infos)
    with pytest.raises(KeyError, match="power_w"):
        episode_metrics([0.0], [{"ppd": 1.0}])


def test_traces_table():
    infos = [info(1, 1, h, 100.0 * h, 5.0, 0, -0.01 * h, 0.0) for h in range(4)]
    ident = dict(key="0" * 16, agent="rbc", scenario="phi0", fidelity="1h", eval_seed=0)
    t = episode_traces(ident, [-0.01 * h for h in range(4)], infos, [np.array([0.5, -0.5])] * 4).to_pandas()
    assert list(t["step"]) == [0, 1, 2, 3] and list(t["power_w"]) == [0, 100, 200, 300]
    assert (t["action_0"] == 0.5).all() and (t["agent"] == "rbc").all()


def test_select_scenarios():
    sc = select_scenarios(["phi0", "extreme"])
    assert [s.name for s in sc] == ["phi0", "drought", "wet_windy", "humid_heatwave", "cold_snap", "erratic"]
    assert [s.name for s in select_scenarios(["cold_snap", "phi0", "cold_snap"])] == ["cold_snap", "phi0"]
    us = select_scenarios(["us120"])
    assert len(us) == 120 and {s.scenario_set for s in us} == {"us120"}
    with pytest.raises(ValueError, match="unknown scenarios"):
        select_scenarios(["atlantis"])


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert main(["run", "--agents", "ppo", "--out", str(tmp_path / "r"), "--scenarios", "phi0"]) == 2
    assert "neither a baseline" in capsys.readouterr().err
    assert main(["run", "--agents", "rbc", "--out", str(tmp_path / "r"), "--scenarios", "phi0",
                 "--start-day", "10"]) == 2
    assert "--start-day needs --episode-days" in capsys.readouterr().err
    assert main(["run", "--agents", "rbc", "--out", str(tmp_path / "r"), "--scenarios", "nowhere"]) == 2
    assert main(["summary", str(tmp_path / "none")]) == 2
    with pytest.raises(SystemExit):
        main(["run", "--agents", "rbc", "--out", "x", "--fidelity", "30min"])
    assert not (tmp_path / "r").exists()  # nothing written on bad input


def test_summary_check_exits_1_while_an_episode_is_failed(tmp_path, capsys):
    from evaluation.store import ResultStore

    st = ResultStore(tmp_path / "r")
    row = dict(agent="rbc", algo="rbc", scenario_set="phi0", scenario="phi0", fidelity="1h", eval_seed=0,
               episode_days=1, start_day=1, weather="ou", reward_aggregation="mean", steps=24,
               reward_mean=-1.0, energy_kwh=1.0, comfort_violation_days=0.0, status="ok")
    st.write_episode(row)
    st.write_episode(dict(row, eval_seed=1, status="failed", reward_mean=None, error="EnergyPlusError: x"))
    assert main(["summary", str(st.root)]) == 0  # a summary alone reports, it does not judge
    assert main(["summary", str(st.root), "--check"]) == 1
    assert f"1 episode(s) of {st.root} failed" in capsys.readouterr().err
    st.write_episode(dict(row, eval_seed=1))  # the retry passed
    assert main(["summary", str(st.root), "--check"]) == 0
