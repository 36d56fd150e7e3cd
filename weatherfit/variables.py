"""The five OU-perturbed weather variables and the EPW data fields.

The order of :data:`VARIABLES` is the order of the configuration dataset's second
axis everywhere in the project (dataset, environment, evaluation).
"""
from __future__ import annotations

from dataclasses import dataclass

#: The 35 EPW data fields, in file order, named as ``pvlib.iotools.read_epw`` names them.
EPW_FIELDS: tuple[str, ...] = (
    "year", "month", "day", "hour", "minute", "data_source_unct",
    "temp_air", "temp_dew", "relative_humidity", "atmospheric_pressure",
    "etr", "etrn", "ghi_infrared", "ghi", "dni", "dhi",
    "global_hor_illum", "direct_normal_illum", "diffuse_horizontal_illum", "zenith_luminance",
    "wind_direction", "wind_speed", "total_sky_cover", "opaque_sky_cover", "visibility",
    "ceiling_height", "present_weather_observation", "present_weather_codes",
    "precipitable_water", "aerosol_optical_depth", "snow_depth", "days_since_last_snowfall",
    "albedo", "liquid_precipitation_depth", "liquid_precipitation_quantity",
)

#: Units of the EPW fields (EnergyPlus Auxiliary Programs, "Weather Converter").
EPW_UNITS: dict[str, str] = {
    "temp_air": "degC", "temp_dew": "degC", "relative_humidity": "%", "atmospheric_pressure": "Pa",
    "etr": "Wh/m2", "etrn": "Wh/m2", "ghi_infrared": "Wh/m2", "ghi": "Wh/m2", "dni": "Wh/m2",
    "dhi": "Wh/m2", "global_hor_illum": "lux", "direct_normal_illum": "lux",
    "diffuse_horizontal_illum": "lux", "zenith_luminance": "Cd/m2", "wind_direction": "deg",
    "wind_speed": "m/s", "total_sky_cover": "tenths", "opaque_sky_cover": "tenths",
    "visibility": "km", "ceiling_height": "m", "precipitable_water": "mm",
    "aerosol_optical_depth": "thousandths", "snow_depth": "cm", "days_since_last_snowfall": "days",
    "albedo": "-", "liquid_precipitation_depth": "mm", "liquid_precipitation_quantity": "h",
}

#: EPW "missing" markers: a value >= the marker means missing (EnergyPlus convention).
EPW_MISSING: dict[str, float] = {
    "temp_air": 99.9, "temp_dew": 99.9, "relative_humidity": 999.0,
    "atmospheric_pressure": 999999.0, "etr": 9999.0, "etrn": 9999.0, "ghi_infrared": 9999.0,
    "ghi": 9999.0, "dni": 9999.0, "dhi": 9999.0, "global_hor_illum": 999999.0,
    "direct_normal_illum": 999999.0, "diffuse_horizontal_illum": 999999.0,
    "zenith_luminance": 9999.0, "wind_direction": 999.0, "wind_speed": 999.0,
    "total_sky_cover": 99.0, "opaque_sky_cover": 99.0, "visibility": 9999.0,
    "ceiling_height": 99999.0,
}

#: Physically possible values of the five fitted fields (EnergyPlus's EPW field ranges
#: for dry bulb, humidity, wind; direct normal radiation cannot exceed the solar
#: constant, ~1367 W/m2). A value outside, below the missing marker, is an error in the
#: file (e.g. -9999 written for "missing"), never fed into a fit.
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {
    "temp_air": (-70.0, 70.0), "relative_humidity": (0.0, 110.0),
    "wind_direction": (0.0, 360.0), "dni": (0.0, 1400.0), "wind_speed": (0.0, 40.0),
}


@dataclass(frozen=True)
class WeatherVariable:
    """One OU-perturbed weather variable.

    Attributes
    ----------
    name : short name used in the dataset (``drybulb`` ...).
    epw_field : the EPW column it perturbs.
    unit : physical unit of the variable.
    lower, upper : the paper's bounds table (level φ = 0 and φ = 1).
    """

    name: str
    epw_field: str
    unit: str
    lower: float
    upper: float


#: The five variables in the published dataset's order.
VARIABLES: tuple[WeatherVariable, ...] = (
    WeatherVariable("drybulb", "temp_air", "degC", -31.05, 60.7),
    WeatherVariable("relhum", "relative_humidity", "%", 3.0, 100.0),
    WeatherVariable("winddir", "wind_direction", "deg", 0.0, 360.0),
    WeatherVariable("dirnorrad", "dni", "Wh/m2", 0.0, 1033.0),
    WeatherVariable("windspd", "wind_speed", "m/s", 0.0, 23.1),
)
VARIABLE_NAMES: tuple[str, ...] = tuple(v.name for v in VARIABLES)
EPW_COLUMNS: tuple[str, ...] = tuple(v.epw_field for v in VARIABLES)
#: Order of the last axis of a configuration: Sinergym's ``weather_variability`` convention.
PARAMETERS: tuple[str, ...] = ("sigma", "mu", "tau")
#: The hourly year every weather file, fit and episode is laid on (TMY3: no leap day).
HOURS_PER_DAY: int = 24
DAYS_PER_YEAR: int = 365
HOURS_PER_YEAR: int = HOURS_PER_DAY * DAYS_PER_YEAR
#: One hour in the OU time unit (years).
HOUR_IN_YEARS: float = 1.0 / HOURS_PER_YEAR
