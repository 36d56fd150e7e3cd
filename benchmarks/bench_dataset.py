"""Reading + fitting 120 stations: weatherfit against pvlib.read_epw + a per-file
scikit-learn LinearRegression loop (how the original ActivePLR code did it).

Both sides run in this one process, on the same files (the committed dataset's 120
stations from the local mirror), alternating, best of ``--repeats``; the ratio is
what counts on a noisy machine. Goal: >= 3x.

    .venv/bin/python benchmarks/bench_dataset.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import gzip
import io
import json
import time
from pathlib import Path

import numpy as np

from weatherfit.basefile import base_weather_path
from weatherfit.dataset import BaseWeather, fit_file
from weatherfit.plumbing.paths import REPO_ROOT
from weatherfit.variables import VARIABLES

DT = 1.0 / 8760


def files() -> list[Path]:
    prov = json.loads((REPO_ROOT / "data/us_tmy3_ou/provenance.json").read_text())
    return [(REPO_ROOT / i["path"]).resolve() for i in prov["inputs"]]


def ours(paths: list[Path]) -> np.ndarray:
    base = BaseWeather.read(base_weather_path())
    return np.stack([fit_file(p, base)[["sigma", "mu", "tau"]].to_numpy() for p in paths])


def baseline(paths: list[Path]) -> np.ndarray:
    import pvlib
    from sklearn.linear_model import LinearRegression

    def read(path: Path):
        with gzip.open(path, "rt") if path.suffix == ".gz" else open(path) as fh:
            return pvlib.iotools.read_epw(io.StringIO(fh.read()))[0]

    base = read(base_weather_path())
    out = []
    for path in paths:
        df = read(path)
        rows = []
        for v in VARIABLES:
            y, y0 = df[v.epw_field].to_numpy(float), base[v.epw_field].to_numpy(float)
            s = y0.std(ddof=1)
            x = (y - y0) / (s + 1e-7)
            n = int(0.8 * len(x))
            X, Y = x[0:n - 1].reshape(-1, 1), x[1:n]
            reg = LinearRegression().fit(X, Y)
            m, b = reg.coef_[0], reg.intercept_
            tau = DT / (1 - m)
            resid = Y - reg.predict(X)
            sigma = np.sqrt(np.mean(resid ** 2)) / np.sqrt(2 * DT / tau)
            rows.append([sigma * s, b * tau / DT * s, tau])
        out.append(rows)
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    paths = files()
    t_ours, t_base = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        a = ours(paths)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = baseline(paths)
        t_base.append(time.perf_counter() - t0)
    np.testing.assert_allclose(a, b, rtol=1e-6)  # same numbers, else the timing means nothing
    print(f"{len(paths)} stations, best of {args.repeats}")
    print(f"weatherfit (read_epw + fit_station):        {min(t_ours):7.3f} s")
    print(f"pvlib.read_epw + sklearn LinearRegression:  {min(t_base):7.3f} s")
    print(f"speed-up: {min(t_base) / min(t_ours):.2f}x (goal >= 3x)")


if __name__ == "__main__":
    main()
