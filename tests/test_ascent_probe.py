"""The γ probe of the ActiveRL ascent on a committed trained policy (runs/learning)."""
from pathlib import Path

import pandas as pd
import pytest
import torch

from training.runs.ascent_probe import probe_run, summary
from training.cli import main

RUN = Path(__file__).resolve().parents[1] / "runs" / "learning" / "vanilla-s0"


@pytest.mark.skipif(not (RUN / "model.zip").exists(), reason="the committed learning-proof run is absent")
def test_gamma_decides_whether_levels_leave_phi0_and_the_probe_is_reproducible():
    torch.manual_seed(123)
    before = torch.get_rng_state()
    df = probe_run(RUN, gammas=(0.5, 0.0), seeds=(0,))
    assert torch.equal(torch.get_rng_state(), before)  # the caller's stream is untouched
    assert list(df.columns) == ["run", "timesteps", "gamma", "seed", "distance", "uncertainty_phi0",
                                "uncertainty_end"]
    d = dict(zip(df["gamma"], df["distance"], strict=True))
    # The paper's γ = 0.5 outweighs the uncertainty's gradient: the level stays at φ0.
    assert d[0.5] < 0.01
    # Without the soft constraint the same ascent moves the level far.
    assert d[0.0] > 0.1
    pd.testing.assert_frame_equal(df, probe_run(RUN, gammas=(0.5, 0.0), seeds=(0,)))
    s = summary(df)
    assert s["distance_median"].tolist() == df["distance"].tolist()


def test_probe_refuses_a_folder_without_a_run(tmp_path, capsys):
    assert main(["ascent-probe", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path) in err[0]
