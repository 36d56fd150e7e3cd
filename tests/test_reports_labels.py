"""Labels the report computes from the data: the bar that averages the environments is
'Mean of N' with N the environments there are, in the figure and in its caption."""
from __future__ import annotations

import pandas as pd

from reports import figures, sections
from reports.tables import MEAN_OF_SIX


def test_the_mean_bar_counts_the_environments_present():
    df = pd.DataFrame({"algo": ["rbc"] * 3, "scenario": ["phi0", "drought", MEAN_OF_SIX],
                       "mean": [1.0, 2.0, 1.5], "sem": [float("nan")] * 3, "n_train_seeds": [0] * 3})
    fig = figures.violation_days(df, "t")
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels[-1] == "Mean of 2" and "Mean of 6" not in labels
    assert sections._mean_of(df) == "'Mean of 2'"


def test_the_learning_proof_says_why_short_episodes_of_the_untrained_policies_do_not_count():
    initial = pd.DataFrame({"agent": ["v-s0-initial"] * 2, "algo": ["vanilla-initial"] * 2, "status": ["ok"] * 2,
                            "scenario": ["phi0"] * 2, "fidelity": ["1h", "15min"], "weather": ["ou"] * 2,
                            "episode_days": [1.0, 1.0]})
    blocks = sections.learning_proof(initial.iloc[0:0], initial, w=None)
    text = blocks[-1].text
    assert "no full-year episodes" in text
    assert "their 2 finished episodes are outside it: 2 of 2 are 1-day episodes; fidelity 15min" in text
