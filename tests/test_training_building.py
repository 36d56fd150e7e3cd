"""Model preparation: conversion, edits, design days from the EPW header."""
from pathlib import Path

import pyenergyplus
import pytest

from training.building import (MAX_WARMUP_DAYS, ZONES, ModelError, convert_idf, day_of_year_to_date,
                               design_conditions, design_days, prepare_model, run_period)
from weatherfit.basefile import base_weather_path
from weatherfit.epw import read_epw

DENVER = Path(pyenergyplus.__file__).parent / "data" / "weather" / "USA_CO_Denver-Aurora-Buckley.AFB.724695_TMY3.epw"
SOLAR_FIELDS = {"solar_model_indicator", "sky_clearness",
                "ashrae_clear_sky_optical_depth_for_beam_irradiance_taub_",
                "ashrae_clear_sky_optical_depth_for_diffuse_irradiance_taud_"}


@pytest.fixture(scope="module")
def model():
    return convert_idf()


def test_design_days_reproduce_the_prototype_from_its_own_epw(model):
    _, meta = read_epw(DENVER)
    ours = design_days(design_conditions(meta))
    theirs = model["SizingPeriod:DesignDay"]
    assert set(ours) == set(theirs)
    for name, obj in theirs.items():
        for field, value in obj.items():
            if field not in SOLAR_FIELDS:
                assert ours[name][field] == value, (name, field)


def test_prepared_model_edits(model):
    df, meta = read_epw(base_weather_path())
    out = prepare_model(model, design=design_conditions(meta), site=meta, timesteps_per_hour=4,
                        start_day=360, days=10)
    assert "RunPeriod" in model and len(model["RunPeriod"]) == 3  # the base is left alone
    (rp,) = out["RunPeriod"].values()
    assert (rp["begin_month"], rp["begin_day_of_month"], rp["end_month"], rp["end_day_of_month"]) == (12, 26, 1, 4)
    assert "day_of_week_for_start_day" not in rp
    assert out["Timestep"]["Timestep 1"]["number_of_timesteps_per_hour"] == 4
    assert out["Building"]["OfficeSmall"]["maximum_number_of_warmup_days"] == MAX_WARMUP_DAYS
    assert {p["zone_or_zonelist_or_space_or_spacelist_name"] for p in out["People"].values()} == set(ZONES)
    for p in out["People"].values():
        assert p["thermal_comfort_model_1_type"] == "Fanger"
        assert p["clothing_insulation_schedule_name"] == "CLOTHING_SCH"
    assert "Output:Table:SummaryReports" not in out and "Output:Table:Monthly" not in out
    heating = [d for d in out["SizingPeriod:DesignDay"].values() if d["day_type"] == "WinterDesignDay"][0]
    assert heating["maximum_dry_bulb_temperature"] == 0.5  # Tucson's 99.6 % heating dry-bulb
    (site,) = out["Site:Location"].values()
    assert site["latitude"] == pytest.approx(32.17)


def test_calendar_helpers():
    assert day_of_year_to_date(1) == (1, 1)
    assert day_of_year_to_date(59) == (2, 28)
    assert day_of_year_to_date(60) == (3, 1)
    assert day_of_year_to_date(365) == (12, 31)
    full = run_period(1, 365)
    assert (full["end_month"], full["end_day_of_month"]) == (12, 31)
    with pytest.raises(ValueError):
        run_period(1, 366)


def test_bad_design_conditions_header_names_the_file(model):
    _, meta = read_epw(DENVER)
    meta = dict(meta, header=list(meta["header"]), path="x.epw")
    meta["header"][1] = "DESIGN CONDITIONS,0"
    with pytest.raises(ModelError, match="x.epw"):
        design_conditions(meta)
