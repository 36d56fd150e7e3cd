"""Per-episode weather: OU noise on the base EPW, clipping, dew point, levels (no EnergyPlus)."""
import numpy as np
import pytest

from training.env.weather import (LEVEL_LOWER, LEVEL_UPPER, base_at, config_to_level, dew_point,
                                  level_to_config, noise_draws, perturb)
from weatherfit.basefile import base_weather_path
from weatherfit.epw import read_epw, write_epw
from weatherfit.variables import EPW_COLUMNS


@pytest.fixture(scope="module")
def base():
    return read_epw(base_weather_path())


BASE_CFG = np.array([[5.5, 0.0, 0.00255], [17.3, 0.0, 0.00232], [74.0, 0.0, 0.0004],
                     [339.5, 0.0, 0.00098], [1.65, 0.0, 0.000345]])


def test_noise_is_a_pure_function_of_the_seed():
    assert np.array_equal(noise_draws(7), noise_draws(7))
    assert not np.array_equal(noise_draws(7), noise_draws(8))


def test_common_random_numbers_across_configs(base):
    df, _ = base
    # Same seed, twice the sigma, zero mean: the noise doubles (up to EPW rounding and clipping).
    a = perturb(df, BASE_CFG, seed=3)["temp_air"].to_numpy() - df["temp_air"].to_numpy()
    cfg2 = BASE_CFG.copy()
    cfg2[:, 0] *= 2
    b = perturb(df, cfg2, seed=3)["temp_air"].to_numpy() - df["temp_air"].to_numpy()
    t2 = df["temp_air"].to_numpy() + b
    inside = (t2 > -31) & (t2 < 60.6)
    assert np.abs(b[inside] - 2 * a[inside]).max() <= 0.21
    assert np.std(a) > 1.0


def test_noise_starts_at_zero_at_the_episode_start_and_wraps(base):
    df, _ = base
    start = 300 * 24
    out = perturb(df, BASE_CFG, seed=1, start_hour=start)
    assert out["temp_air"].iloc[start] == pytest.approx(df["temp_air"].iloc[start], abs=0.051)
    assert out["relative_humidity"].iloc[start] == df["relative_humidity"].iloc[start]
    # the noise continues through Dec 31 into January (it is one rolled series)
    assert (out["temp_air"].iloc[:start] != df["temp_air"].iloc[:start]).mean() > 0.9


def test_clipping_keeps_weather_physical_and_in_the_bounds_table(base):
    df, meta = base
    wild = np.array([[30.0, 80.0, 0.001], [200.0, 0.0, 0.001], [900.0, 500.0, 0.001],
                     [2000.0, -600.0, 0.001], [20.0, -10.0, 0.001]])
    out = perturb(df, wild, seed=0)
    assert out["temp_air"].between(-31.05, 60.7).all() and (out["temp_air"] == 60.7).any()
    assert out["relative_humidity"].between(0, 100).all()
    assert (out["relative_humidity"] == 100).any() and (out["relative_humidity"] == 0).any()
    assert out["wind_direction"].between(0, 359).all()
    assert (out["dni"] >= 0).all() and (out["dni"] == 0).any() and (out["dni"] == 1033).any()
    assert (out["dni"] <= df["etrn"]).all()  # never above the extraterrestrial beam, 0 at night
    assert out["wind_speed"].between(0, 23.1).all() and (out["wind_speed"] == 0).any()
    assert (out["temp_dew"] <= out["temp_air"] + 1e-9).all()
    # untouched columns stay the base file's
    for col in ("dhi", "ghi", "atmospheric_pressure", "ghi_infrared"):
        assert out[col].equals(df[col])


def test_dew_point_is_kept_where_nothing_changes_and_moves_with_humidity(base, tmp_path):
    df, meta = base
    zero = np.tile([0.0, 0.0, 0.001], (5, 1))
    out = perturb(df, zero, seed=0)
    assert np.array_equal(out["temp_dew"].to_numpy(), df["temp_dew"].to_numpy())
    wetter = zero.copy()
    wetter[1] = [0.0, 10.0, 0.001]  # +10 % RH everywhere after the first hours
    out = perturb(df, wetter, seed=0)
    later = slice(200, None)
    rh_up = out["relative_humidity"].to_numpy()[later] > df["relative_humidity"].to_numpy()[later]
    assert (out["temp_dew"].to_numpy()[later][rh_up] >= df["temp_dew"].to_numpy()[later][rh_up]).all()
    # and the file written is a valid EPW with the 8 header lines
    path = write_epw(out, meta, tmp_path / "w.epw")
    back, meta2 = read_epw(path)
    assert meta2["header"] == meta["header"] and len(back) == 8760


def test_dew_point_formula_matches_saturation():
    assert dew_point(np.array([20.0]), np.array([100.0]))[0] == pytest.approx(20.0)
    assert dew_point(np.array([20.0]), np.array([50.0]))[0] == pytest.approx(9.26, abs=0.05)


def test_level_mapping_round_trips_and_hits_the_bounds(base):
    df, _ = base
    w = base_at(df, 24 * 40)
    assert np.array_equal(w, df[list(EPW_COLUMNS)].to_numpy(float)[24 * 40])
    phi = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    cfg = level_to_config(phi, BASE_CFG, w)
    assert np.array_equal(cfg[:, [0, 2]], BASE_CFG[:, [0, 2]])  # sigma, tau from the base
    np.testing.assert_allclose(cfg[:, 1] + w, LEVEL_LOWER + phi * (LEVEL_UPPER - LEVEL_LOWER))
    np.testing.assert_allclose(config_to_level(cfg, w), phi, atol=1e-12)
    with pytest.raises(ValueError, match="level"):
        level_to_config([0.5, 0.5, 1.5, 0.5, 0.5], BASE_CFG, w)


def test_sinergym_dict_config_is_accepted(base):
    df, _ = base
    d = {"drybulb": (1.0, 2.0, 0.001)}
    out = perturb(df, d, seed=0)
    diff = out["temp_air"].to_numpy() - df["temp_air"].to_numpy()
    assert diff[500:].mean() == pytest.approx(2.0, abs=0.3)
    assert out["relative_humidity"].equals(df["relative_humidity"])


def test_the_episode_writer_writes_what_write_epw_writes(base, tmp_path):
    from training.env.weather import EpisodeWeatherWriter

    df, meta = base
    writer = EpisodeWeatherWriter(df, meta)
    config = BASE_CFG
    for seed, start in ((0, 0), (7, 24 * 200)):
        frame = perturb(df, config, seed, start)
        fast = writer.write(frame, tmp_path / "fast.epw")
        slow = write_epw(frame, meta, tmp_path / "slow.epw")
        assert fast.read_bytes() == slow.read_bytes()
    hot = perturb(df, np.tile([5.0, 30.0, 0.01], (5, 1)), 1, 0)  # clipped values too
    fast = writer.write(hot, tmp_path / "fast.epw").read_bytes()
    assert fast == write_epw(hot, meta, tmp_path / "s.epw").read_bytes()
    with pytest.raises(ValueError, match="rows"):
        writer.write(df.iloc[:100], tmp_path / "short.epw")


WILD = np.array([[30.0, 80.0, 0.001], [200.0, 0.0, 0.001], [900.0, 500.0, 0.001],
                 [2000.0, -600.0, 0.001], [40.0, 30.0, 0.001]])


def test_epw_range_clipping_uses_the_originals_ranges_with_the_physical_fixes(base):
    from training.env.weather import ORIGINAL_RANGES

    df, _ = base
    out = perturb(df, WILD, seed=0, clipping="epw-ranges")
    (t_lo, t_hi), _, _, (_, b_hi), (_, w_hi) = ORIGINAL_RANGES
    assert out["temp_air"].between(t_lo, t_hi).all() and (out["temp_air"] == t_hi).any()
    assert out["temp_air"].max() > 60.7  # beyond the bounds table: the original's wider range
    assert out["wind_speed"].between(0, w_hi).all() and out["wind_speed"].max() > 23.1
    assert (out["dni"] <= df["etrn"]).all() and (out["dni"] <= b_hi).all()  # the beam fix kept
    assert out["wind_direction"].between(0, 359).all()  # wrapped, not clipped
    assert (out["temp_dew"] <= out["temp_air"] + 1e-9).all()  # the dew point follows


def test_the_originals_clipping_clips_direction_caps_nothing_else_and_keeps_the_dew_point(base):
    df, _ = base
    out = perturb(df, WILD, seed=0, clipping="original")
    assert np.array_equal(out["temp_dew"].to_numpy(), df["temp_dew"].to_numpy())  # left as the file has it
    assert (out["wind_direction"] == 360).any() and out["wind_direction"].between(0, 360).all()
    assert (out["dni"] > df["etrn"]).any() and out["dni"].max() <= 1417  # no extraterrestrial cap
    assert (out["temp_dew"] > out["temp_air"]).any()  # what the dew-point fix prevents
    same = perturb(df, WILD, seed=0)  # the default is the project's earlier bounds table
    assert same["temp_air"].max() == 60.7 and same["wind_speed"].max() == 23.1
    with pytest.raises(ValueError, match="clipping must be one of"):
        perturb(df, WILD, seed=0, clipping="none")
