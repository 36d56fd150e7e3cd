"""The scenario definitions reproduce the numbers of issue 6 (and of the paper's original code)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from weatherfit.scenarios import base_config, get_scenario, load_scenarios
from weatherfit.variables import VARIABLE_NAMES

REPO = Path(__file__).resolve().parents[1]
SIGMA, MU, TAU = 0, 1, 2
V = {name: k for k, name in enumerate(VARIABLE_NAMES)}

# Issue 6: mu offsets of the five extremes (wind direction unchanged in all).
EXPECTED_MU = {
    "drought": {"drybulb": 20, "relhum": -50, "windspd": -3, "dirnorrad": 1000},
    "wet_windy": {"drybulb": 5, "relhum": 30, "windspd": 15, "dirnorrad": -300},
    "humid_heatwave": {"drybulb": 20, "relhum": 50, "windspd": -3, "dirnorrad": 1000},
    "cold_snap": {"drybulb": -20, "relhum": 0, "windspd": 15, "dirnorrad": 0},
    "erratic": {},
}


@pytest.fixture(scope="module")
def scenarios():
    return {s.name: s for s in load_scenarios(("phi0", "extreme", "us120"))}


def test_base_config_and_phi0(scenarios):
    base = base_config()
    assert base.shape == (5, 3)
    assert np.all(base[:, MU] == 0) and np.all(base[:, SIGMA] > 0) and np.all(base[:, TAU] > 0)
    phi0 = scenarios["phi0"]
    assert phi0.scenario_set == "phi0"
    np.testing.assert_array_equal(phi0.config, base)
    assert phi0.weather.name.startswith("USA_AZ_Davis-Monthan.AFB.722745_TMY3")


@pytest.mark.parametrize("name", list(EXPECTED_MU))
def test_extreme_offsets_relative_to_base(scenarios, name):
    base = base_config()
    sc = scenarios[name]
    assert sc.scenario_set == "extreme"
    assert sc.weather == scenarios["phi0"].weather
    expected_mu = np.zeros(5)
    for var, offset in EXPECTED_MU[name].items():
        expected_mu[V[var]] = offset
    np.testing.assert_allclose(sc.config[:, MU] - base[:, MU], expected_mu)
    assert sc.config[V["winddir"], MU] == 0
    np.testing.assert_array_equal(sc.config[:, TAU], base[:, TAU])
    if name == "erratic":
        scale = np.array([1.0 if v == "winddir" else 10.0 for v in VARIABLE_NAMES])
        for var in ("drybulb", "relhum", "windspd", "dirnorrad"):
            assert sc.config[V[var], SIGMA] == pytest.approx(10 * base[V[var], SIGMA])
        assert sc.config[V["winddir"], SIGMA] == base[V["winddir"], SIGMA]
        np.testing.assert_allclose(sc.config[:, SIGMA] / base[:, SIGMA], scale)
    else:
        np.testing.assert_array_equal(sc.config[:, SIGMA], base[:, SIGMA])


def test_us120_is_the_committed_dataset(scenarios):
    arr = np.load(REPO / "data" / "us_tmy3_ou" / "configurations.npy")
    meta = json.loads((REPO / "data" / "us_tmy3_ou" / "configurations.json").read_text())
    us = [s for s in load_scenarios(("us120",))]
    assert arr.shape == (120, 5, 3) and len(us) == 120
    assert [s.name for s in us] == meta["stations"]
    assert len({s.name for s in us}) == 120
    for k, s in enumerate(us):
        assert s.scenario_set == "us120" and s.station == meta["stations"][k]
        np.testing.assert_array_equal(s.config, arr[k])
        assert s.weather == scenarios["phi0"].weather  # the paper: base weather, station's OU
        assert -180 <= s.longitude <= -60 and 15 <= s.latitude <= 72  # US stations
    # the configurations are not the base one
    assert not np.allclose(arr[:, :, MU], 0)
    assert get_scenario(us[3].name).name == us[3].name


def test_us120_real_weather_uses_station_files(monkeypatch, shared_mirror):
    monkeypatch.setenv("WEATHERFIT_MIRROR", str(shared_mirror))
    us = load_scenarios(("us120",), weather="real")
    base = base_config()
    assert len(us) == 120
    for s in us[:5]:
        assert s.weather.name.startswith(s.station) and s.weather.is_file()
        np.testing.assert_array_equal(s.config, base)
