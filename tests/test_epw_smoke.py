from pathlib import Path

import pandas as pd

from weatherfit.epw import read_epw, write_epw

import pyenergyplus

WEATHER = Path(pyenergyplus.__file__).parent / "data" / "weather"


def test_packaged_epw_round_trips(tmp_path):
    src = sorted(WEATHER.glob("USA_*TMY3.epw"))[0]
    df, meta = read_epw(src)
    assert len(df) == 8760 and df.shape[1] == 35
    out = write_epw(df, meta, tmp_path / "x.epw")
    df2, meta2 = read_epw(out)
    pd.testing.assert_frame_equal(df, df2)
    assert meta2["header"] == meta["header"]
