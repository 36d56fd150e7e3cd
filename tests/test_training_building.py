"""Model preparation: conversion, edits, design days from the EPW header."""
from pathlib import Path

import pyenergyplus
import pytest

from training.env.building import (BUILDINGS, MAX_WARMUP_DAYS, SINERGYM_MODEL_SHA256, ZONES, ZONES_5ZONE, ModelError,
                                   convert_idf, day_of_year_to_date, design_conditions, design_days, get_building,
                                   load_model, prepare_model, run_period, sinergym_model_path)
from weatherfit.provenance import sha256_file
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
                        start_day=360, days=10, building="small_office")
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
    assert "Attic" not in out["Zone"] and len(out["Zone"]) == 5
    roofs = [o for o in out["BuildingSurface:Detailed"].values() if o["surface_type"] == "Roof"]
    assert len(roofs) == 5 and all(o["outside_boundary_condition"] == "Outdoors" for o in roofs)
    assert all(o["zone_name"] != "Attic" for o in out["BuildingSurface:Detailed"].values())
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


def test_the_5zone_model_is_fetched_pinned_and_prepared_for_energyplus_25_2():
    path = sinergym_model_path(allow_download=False)  # cached by now (the env tests load it)
    assert sha256_file(path) == SINERGYM_MODEL_SHA256
    base = load_model("5zone")
    assert base["Version"]["Version 1"]["version_identifier"] == "23.1"
    df, meta = read_epw(base_weather_path())
    out = prepare_model(base, design=design_conditions(meta), site=meta, timesteps_per_hour=1, start_day=1,
                        days=365, building="5zone")
    assert out["Version"]["Version 1"]["version_identifier"] == "25.2"
    assert {p["mean_radiant_temperature_calculation_type"] for p in out["People"].values()} == {"EnclosureAveraged"}
    assert {p["zone_or_zonelist_or_space_or_spacelist_name"] for p in out["People"].values()} == set(ZONES_5ZONE)
    assert all(p["thermal_comfort_model_1_type"] == "Fanger" for p in out["People"].values())
    (rp,) = out["RunPeriod"].values()
    assert (rp["begin_month"], rp["end_month"], rp["end_day_of_month"]) == (1, 12, 31)
    # the model's own warm-up and zones are kept; nothing of the small office's edits applies
    assert out["Building"] == base["Building"] and out["Zone"] == base["Zone"]
    assert "PLENUM-1" in out["Zone"] and "Output:Table:SummaryReports" not in out
    (site,) = out["Site:Location"].values()
    assert site["latitude"] == pytest.approx(32.17)
    assert base["Version"]["Version 1"]["version_identifier"] == "23.1"  # the base is left alone


def test_the_5zone_model_comes_from_the_mirror_and_refuses_an_altered_copy(tmp_path, monkeypatch):
    good = sinergym_model_path(allow_download=False).read_bytes()
    monkeypatch.setenv("WEATHERFIT_CACHE", str(tmp_path / "cache"))
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    monkeypatch.setenv("WEATHERFIT_BUILDINGS", str(mirror))
    with pytest.raises(FileNotFoundError, match="WEATHERFIT_BUILDINGS"):
        sinergym_model_path(allow_download=False)
    (mirror / "5ZoneAutoDXVAV.epJSON").write_bytes(good[:-10] + b" " * 10)
    with pytest.raises(ModelError, match="sha256"):
        sinergym_model_path(allow_download=False)
    (mirror / "5ZoneAutoDXVAV.epJSON").write_bytes(good)
    path = sinergym_model_path(allow_download=False)
    assert path.parent == tmp_path / "cache" / "buildings" and path.read_bytes() == good
    (mirror / "5ZoneAutoDXVAV.epJSON").unlink()
    assert sinergym_model_path(allow_download=False) == path  # the cache alone, no network


def test_buildings_are_data():
    assert set(BUILDINGS) == {"5zone", "small_office"}
    assert get_building("5zone").observed_zones == ("SPACE1-1",)
    assert get_building("small_office").observed_zones == ZONES
    with pytest.raises(ValueError, match="unknown building 'tower'"):
        get_building("tower")
