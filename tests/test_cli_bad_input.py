"""Every CLI answers a bad value with one line naming the flag, file or value, and exit
status 2, before any work (no output folder, no request, no traceback)."""
from __future__ import annotations

import importlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MAINS = {"weatherfit": "weatherfit.cli", "training": "training.cli", "evaluation": "evaluation.cli",
         "reports": "reports.__main__"}

# (cli, argv, words the one line must contain); OUT / FILE / NOPE are replaced per test.
CASES = [
    ("weatherfit", "dataset --n 0 --out OUT", ["--n", "'0'", ">= 1"]),
    ("weatherfit", "dataset --n -3 --out OUT", ["--n", "'-3'"]),
    ("weatherfit", "dataset --n abc --out OUT", ["--n", "'abc'", "whole number"]),
    ("weatherfit", "dataset --seed -1 --out OUT", ["--seed", "'-1'"]),
    ("weatherfit", "dataset --fit-fraction 0 --out OUT", ["--fit-fraction", "'0'", ">= 0.02"]),
    ("weatherfit", "fit FILE --fit-fraction 0.00001", ["--fit-fraction", "'0.00001'", ">= 0.02"]),
    ("weatherfit", "dataset --fit-fraction 1.5 --out OUT", ["--fit-fraction", "'1.5'", "<= 1"]),
    ("weatherfit", "dataset --fit-fraction nan --out OUT", ["--fit-fraction", "'nan'", "finite"]),
    ("weatherfit", "dataset --source NOPE --out OUT", ["NOPE"]),
    ("weatherfit", "dataset --source packaged --out FILE", ["FILE", "not a folder"]),
    ("weatherfit", "fit FILE --fit-fraction inf", ["--fit-fraction", "'inf'"]),
    ("weatherfit", "fit FILE --base NOPE", ["--base", "NOPE"]),
    ("weatherfit", "summary NOPE", ["NOPE", "not a dataset folder"]),
    ("weatherfit", "summary --worst 0", ["--worst", "'0'"]),
    ("weatherfit", "scrape --workers 0 --dest OUT", ["--workers", "'0'", "1..64"]),
    ("weatherfit", "scrape --timeout -1 5 --dest OUT", ["--timeout", "'-1'", "> 0"]),
    ("weatherfit", "scrape --n -3 --dest OUT", ["--n", "'-3'", ">= 1"]),
    ("weatherfit", "scrape --n 0 --dest OUT", ["--n", "'0'"]),
    ("weatherfit", "scrape --rate 0 --dest OUT", ["--rate", "'0'"]),
    ("weatherfit", "scrape --retries -1 --dest OUT", ["--retries", "'-1'"]),
    ("weatherfit", "scrape --backoff nan --dest OUT", ["--backoff", "'nan'"]),
    ("weatherfit", "scrape --max-age -5 --dest OUT", ["--max-age", "'-5'"]),
    ("weatherfit", "scrape --seed -1 --dest OUT", ["--seed", "'-1'"]),
    ("weatherfit", "scrape --base-url ftp://127.0.0.1:1 --dest OUT", ["ftp://127.0.0.1:1", "http(s)"]),
    ("weatherfit", "scrape --base-url https://energyplus.net@127.0.0.1:1 --dest OUT", ["user info"]),
    ("weatherfit", "scrape --base-url http://127.0.0.1:99999 --dest OUT", ["port"]),
    ("weatherfit", "catalog --base-url not-a-url", ["not-a-url"]),
    ("weatherfit", "catalog --source nosuch", ["--source", "'nosuch'"]),
    ("training", "train --algo vanilla --timesteps -1 --out OUT", ["--timesteps", "'-1'", ">= 1"]),
    ("training", "train --algo vanilla --timesteps 0 --out OUT", ["--timesteps", "'0'"]),
    ("training", "train --algo vanilla --timesteps 24 --n-envs 0 --out OUT", ["--n-envs", "'0'", "1..64"]),
    ("training", "train --algo vanilla --timesteps 24 --seed -1 --out OUT", ["--seed", "'-1'"]),
    ("training", "train --algo vanilla --timesteps 24 --episode-days 0 --out OUT", ["--episode-days", "1..365"]),
    ("training", "train --algo vanilla --timesteps 24 --hidden-sizes 20000 20000 --out OUT",
     ["--hidden-sizes", "'20000'", "1..4096"]),
    ("training", "train --algo vanilla --timesteps 24 --dropout 1 --out OUT", ["--dropout", "'1'", "< 1"]),
    ("training", "train --algo vanilla --timesteps 24 --learning-rate 0 --out OUT", ["--learning-rate", "'0'"]),
    ("training", "train --algo vanilla --timesteps 24 --gamma 1.5 --out OUT", ["--gamma", "'1.5'"]),
    ("training", "train --algo vanilla --timesteps 24 --batch-size 1 --out OUT", ["--batch-size", "'1'", ">= 2"]),
    ("training", "train --algo vanilla --timesteps 24 --torch-threads 0 --out OUT", ["--torch-threads", "'0'"]),
    ("training", "train --algo vanilla --timesteps 24 --rho 2 --out OUT", ["--rho", "'2'"]),
    ("training", "train --timesteps 24 --out OUT", ["--algo and --timesteps are required"]),
    ("training", "train --algo ppo --timesteps 24 --out OUT", ["--algo", "'ppo'"]),
    ("training", "simulate --days 0", ["--days", "'0'", "1..365"]),
    ("training", "simulate --start-day 400", ["--start-day", "'400'", "1..365"]),
    ("training", "simulate --seed -2", ["--seed", "'-2'"]),
    ("training", "simulate --scenario nosuch", ["--scenario", "nosuch"]),
    ("training", "sweep --timesteps 0 --out OUT", ["--timesteps", "'0'"]),
    ("training", "sweep --timesteps 24 --workers 0 --out OUT", ["--workers", "'0'"]),
    ("training", "sweep --timesteps 24 --run-timeout -1 --out OUT", ["--run-timeout", "'-1'"]),
    ("training", "sweep --timesteps 24 --seeds -1 --out OUT", ["--seeds", "'-1'"]),
    ("evaluation", "run --agents rbc --workers 0 --out OUT", ["--workers", "'0'", "1..1024"]),
    ("evaluation", "run --agents rbc --episode-days 0 --out OUT", ["--episode-days", "'0'"]),
    ("evaluation", "run --agents rbc --episode-days 7 --start-day 366 --out OUT", ["--start-day", "'366'"]),
    ("evaluation", "run --agents rbc --episode-timeout 0 --out OUT", ["--episode-timeout", "'0'"]),
    ("evaluation", "run --agents rbc --seeds -1 --out OUT", ["--seeds", "'-1'"]),
    ("evaluation", "run --agents rbc --tasks-per-worker 0 --out OUT", ["--tasks-per-worker", "'0'"]),
    ("evaluation", "run --agents NOPE --out OUT", ["NOPE", "neither a baseline"]),
    ("evaluation", "run --agents rbc --scenarios nosuch --out OUT", ["unknown scenarios", "nosuch"]),
    ("evaluation", "run --agents rbc --start-day 5 --out OUT", ["--start-day needs --episode-days"]),
    ("evaluation", "run --agents rbc --fidelity 30min --out OUT", ["--fidelity", "'30min'"]),
    ("evaluation", "summary NOPE", ["NOPE"]),
    ("reports", "build NOPE --out OUT", ["NOPE", "not found"]),
    ("reports", "reference --from NOPE --out OUT", ["NOPE", "no such directory"]),
]


@pytest.mark.parametrize("cli,argv,words", CASES, ids=[f"{c} {a}" for c, a, _ in CASES])
def test_bad_value_one_line_exit_2_before_any_work(cli, argv, words, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    for name in ("WEATHERFIT_ENERGYPLUS_URL", "WEATHERFIT_ONEBUILDING_URL", "WEATHERFIT_CACHE"):
        monkeypatch.delenv(name, raising=False)
    out, nope, afile = tmp_path / "out", tmp_path / "nope", tmp_path / "a-file.epw"
    afile.write_text("not a folder, not an EPW\n")
    subs = {"OUT": str(out), "NOPE": str(nope), "FILE": str(afile)}
    args = [subs.get(a, a) for a in argv.split()]
    words = [subs.get(w, w) for w in words]
    main = importlib.import_module(MAINS[cli]).main
    try:
        rc = main(args)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists(), "work started before the value was checked"
    assert afile.read_text() == "not a folder, not an EPW\n"

