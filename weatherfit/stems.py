"""Weather file names: ``<ISO3>_<ST>_<station>.<WMO>_<dataset>[.<period>]``."""
from __future__ import annotations

import re
from pathlib import Path

#: File endings an EPW may come in.
EPW_SUFFIXES = (".epw", ".epw.gz", ".zip")

STEM_PATTERN = re.compile(
    r"^(?P<country>[A-Z]{3})_(?:(?P<state>[A-Z]{2})_)?(?P<station>.+)\.(?P<wmo>\d{6})"
    r"_(?P<dataset>[A-Za-z0-9-]+?)(?:\.(?P<period>\d{4}-\d{4}))?$")


def parse_stem(stem: str) -> dict[str, str | None]:
    """Split a location stem into country, state, station, wmo, dataset, period.

    ``USA_AZ_Davis-Monthan.AFB.722745_TMY3`` -> USA, AZ, Davis-Monthan.AFB, 722745,
    TMY3, None. Stems that do not follow the pattern give the dataset after the last
    underscore and None elsewhere.
    """
    m = STEM_PATTERN.match(stem)
    if m:
        return m.groupdict()
    tail = stem.rsplit("_", 1)[-1] if "_" in stem else None
    dataset, _, period = (tail or "").partition(".")
    return {"country": stem[:3] if len(stem) > 3 and stem[3:4] == "_" else None, "state": None,
            "station": None, "wmo": None, "dataset": dataset or None, "period": period or None}


def file_stem(path: Path) -> str:
    """File name without ``.epw``, ``.epw.gz`` or ``.zip``."""
    name = path.name
    for suffix in EPW_SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem
