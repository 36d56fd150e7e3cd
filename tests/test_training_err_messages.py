"""Which EnergyPlus Severe messages fail a run (training.env.simulation.err_problems)."""
import textwrap

import pytest

from training.env.simulation import TOLERATED_SEVERE, err_problems, err_warnings

# The .err of a full-year 5Zone run on the OU surrogate of USA_UT_Ogden-Hill.AFB.725755_TMY3
# (eval seed 0): EnergyPlus completed, the zone temperatures converged, a cooling peak did not.
WARMUP = """\
   ** Severe  ** CheckWarmupConvergence: Loads Initialization, Zone="PLENUM-1" did not converge after 25 warmup days.
   **   ~~~   ** See Warmup Convergence Information in .eio file for details.
   **   ~~~   ** ...Environment(RunPeriod)="EPISODE"
   **   ~~~   ** ..Max Temp Comparison = 0.14 vs Temperature Convergence Tolerance=0.40 - Pass Convergence
   **   ~~~   ** ..Min Temp Comparison = 4.84E-002 vs Temperature Convergence Tolerance=0.40 - Pass Convergence
   **   ~~~   ** ..Max Heat Load Comparison = 5.9088E-003 vs Loads Convergence Tolerance=4.00E-002 - Pass Convergence
   **   ~~~   ** ..Max Cool Load Comparison = 6.6445E-002 vs Loads Convergence Tolerance=4.00E-002 - Fail Convergence
   ** Severe  ** CheckWarmupConvergence: Loads Initialization, Zone="SPACE1-1" did not converge after 25 warmup days.
   **   ~~~   ** ...Environment(RunPeriod)="EPISODE"
   **   ~~~   ** ..Max Temp Comparison = 0.26 vs Temperature Convergence Tolerance=0.40 - Pass Convergence
   **   ~~~   ** ..Min Temp Comparison = 2.65E-002 vs Temperature Convergence Tolerance=0.40 - Pass Convergence
   **   ~~~   ** ..Max Heat Load Comparison = 1.0852E-003 vs Loads Convergence Tolerance=4.00E-002 - Pass Convergence
   **   ~~~   ** ..Max Cool Load Comparison = 0.2127 vs Loads Convergence Tolerance=4.00E-002 - Fail Convergence
"""
HEADER = "Program Version,EnergyPlus, Version 25.2.0\n   ** Warning ** Weather file location will be used\n"
DONE = ("   ************* EnergyPlus Completed Successfully-- 3 Warning; 2 Severe Errors; "
        "Elapsed Time=00hr 00min  3.89sec\n")


def _err(tmp_path, body: str):
    path = tmp_path / "eplusout.err"
    path.write_text(HEADER + textwrap.dedent(body) + DONE)
    return path


def test_an_unconverged_cooling_peak_with_settled_temperatures_is_tolerated(tmp_path):
    path = _err(tmp_path, WARMUP)
    count, excerpt = err_problems(path)
    assert count == 0
    assert excerpt.count("CheckWarmupConvergence") == 2  # still shown, e.g. in a failure's excerpt
    warnings = err_warnings(path)
    assert warnings is not None
    assert 'Zone="SPACE1-1"' in warnings and "Fail Convergence" in warnings
    assert warnings.endswith("2 Severe Errors; Elapsed Time=00hr 00min  3.89sec")


def test_a_warmup_whose_temperatures_did_not_settle_fails(tmp_path):
    body = WARMUP.replace("0.26 vs Temperature Convergence Tolerance=0.40 - Pass Convergence",
                          "0.61 vs Temperature Convergence Tolerance=0.40 - Fail Convergence")
    path = _err(tmp_path, body)
    assert err_problems(path)[0] == 1  # SPACE1-1's message; PLENUM-1's is still tolerated
    assert 'Zone="PLENUM-1"' in err_warnings(path) and 'Zone="SPACE1-1"' not in err_warnings(path)


def test_a_warmup_message_without_its_comparisons_fails(tmp_path):
    body = WARMUP.splitlines()[0] + "\n   **   ~~~   ** ...Environment(RunPeriod)=\"EPISODE\"\n"
    path = _err(tmp_path, body)
    assert err_problems(path)[0] == 1
    assert err_warnings(path) is None


def test_other_severe_messages_still_fail_beside_a_tolerated_one(tmp_path):
    body = WARMUP + "   ** Severe  ** CalcHeatBalanceInsideSurf: Zone=\"SPACE1-1\" has view factor enclosure issues\n" \
                    "   **  Fatal  ** Program terminates\n"
    count, excerpt = err_problems(_err(tmp_path, body))
    assert count == 2
    assert "CalcHeatBalanceInsideSurf" in excerpt and "Program terminates" in excerpt


def test_a_clean_run_has_neither(tmp_path):
    path = _err(tmp_path, "")
    assert err_problems(path)[0] == 0
    assert err_warnings(path) is None
    assert err_warnings(tmp_path / "missing.err") is None
    assert set(TOLERATED_SEVERE) == {"CheckWarmupConvergence:"}


OGDEN = "USA_UT_Ogden-Hill.AFB.725755_TMY3"


@pytest.mark.energyplus
def test_the_ogden_year_that_hit_the_warmup_cap_is_an_ok_episode_with_its_warning():
    # The episode every agent of the zoo failed before the tolerance existed: full year from
    # 1 January, eval seed 0, the station's OU surrogate, real EnergyPlus.
    from evaluation.agents import resolve_agent
    from evaluation.episode import EpisodeTask, run_episode
    from weatherfit.scenarios import get_scenario

    # On the zoo's building, the Sinergym 3.5.1 model (the 2.1.3 model's warm-up converges there).
    task = EpisodeTask(agent=resolve_agent("rbc"), scenario=get_scenario(OGDEN), fidelity="1h", eval_seed=0,
                       building="5zone-sinergym3.5.1")
    row = run_episode(task).row
    assert row["status"] == "ok", row.get("error")
    assert row["steps"] == 8760
    assert -1.0 < row["reward_mean"] < 0.0
    assert "CheckWarmupConvergence" in row["err_excerpt"] and 'Zone="SPACE1-1"' in row["err_excerpt"]


@pytest.mark.energyplus
def test_a_converged_year_records_no_warning():
    from evaluation.agents import resolve_agent
    from evaluation.episode import EpisodeTask, run_episode
    from weatherfit.scenarios import get_scenario

    task = EpisodeTask(agent=resolve_agent("rbc"), scenario=get_scenario("phi0"), fidelity="1h", eval_seed=0,
                       episode_days=2, start_day=1)
    row = run_episode(task).row
    assert row["status"] == "ok" and row["err_excerpt"] is None
