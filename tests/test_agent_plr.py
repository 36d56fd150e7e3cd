"""PLR buffer probabilities and the curricula's level/score bookkeeping."""
import numpy as np
import pytest

from training.learning.curricula import CurriculumConfig, LevelContext, make_sampler
from training.learning.plr import PLRBuffer, trajectory_score

CTX = LevelContext(s0=np.zeros((4, 20)), phi_index=(0, 1, 2, 3, 4))


def small_buffer(rho=0.3, beta=0.5, n_plr=4) -> PLRBuffer:
    buf = PLRBuffer(rho=rho, beta=beta, n_plr=n_plr)
    for i, (score, played) in enumerate([(0.5, 0), (2.0, 2), (1.0, 5)]):
        buf.add(np.full(5, i / 10), score, played)
    return buf


def test_probabilities_match_hand_computation():
    buf = small_buffer()
    # scores 0.5, 2.0, 1.0 -> ranks 3, 1, 2 -> (1/rank)^(1/0.5) = 1/9, 1, 1/4 (sum 49/36)
    np.testing.assert_allclose(buf.score_probabilities(), [4 / 49, 36 / 49, 9 / 49])
    # c = 6, last played 0, 2, 5 -> staleness 6, 4, 1 (sum 11)
    np.testing.assert_allclose(buf.staleness_probabilities(6), [6 / 11, 4 / 11, 1 / 11])
    np.testing.assert_allclose(
        buf.replay_distribution(6),
        0.7 * np.array([4 / 49, 36 / 49, 9 / 49]) + 0.3 * np.array([6 / 11, 4 / 11, 1 / 11]))
    assert buf.replay_probability() == pytest.approx(3 / 4)
    assert small_buffer(n_plr=2).replay_probability() == 1.0
    assert PLRBuffer(0.1, 0.1, 10).replay_probability() == 0.0


def test_ties_tiny_beta_and_zero_staleness():
    buf = PLRBuffer(rho=0.5, beta=0.0015, n_plr=10)
    for _ in range(3):
        buf.add(np.zeros(5), 1.0, 4)
    # equal scores: ranks 1, 2, 3 in buffer order; beta -> 0 is greedy, no overflow
    np.testing.assert_allclose(buf.score_probabilities(), [1.0, 0.0, 0.0], atol=1e-200)
    np.testing.assert_allclose(buf.staleness_probabilities(4), [1 / 3] * 3)  # all fresh: uniform


def test_sampling_frequencies_follow_the_distribution():
    buf = small_buffer()
    p = buf.replay_distribution(6)
    rng = np.random.default_rng(0)
    draws = []
    for _ in range(20000):
        buf.last_played[:] = [0, 2, 5]  # keep the distribution fixed
        draws.append(buf.sample(rng, 6))
    freq = np.bincount(draws, minlength=3) / len(draws)
    np.testing.assert_allclose(freq, p, atol=0.015)
    assert buf.last_played[draws[-1]] == 6


def test_trajectory_scores():
    returns, values = np.array([1.0, -2.0, 3.0]), np.array([0.0, 0.0, 1.0])
    assert trajectory_score(returns, values) == pytest.approx((1 + 4 + 4) / 3)
    assert trajectory_score(returns, values, "value_l1") == pytest.approx(5 / 3)
    assert trajectory_score(returns, values, "positive_value_loss") == pytest.approx(1.0)
    with pytest.raises(ValueError, match="score function"):
        trajectory_score(returns, values, "regret")


def test_rplr_flow_new_then_replay_and_robust_flags():
    s = make_sampler("rplr", seed=0, config=CurriculumConfig(n_plr=2, plr_rescore=True))
    first = s.next_levels(1, CTX)
    assert first[0].source == "uniform" and not first[0].update and first[0].episode == 0
    assert not s.round_updates(first)
    s.record(first, [3.0])
    assert len(s.buffer) == 1 and first[0].buffer_index == 0
    np.testing.assert_array_equal(s.buffer.levels[0], first[0].phi)
    # fill the buffer to N_PLR: from then on d = 1 surely
    while len(s.buffer) < 2:
        choice = s.next_levels(1, CTX)
        s.record(choice, [1.0])
    for _ in range(5):
        (c,) = s.next_levels(1, CTX)
        assert c.replayed and c.update and s.round_updates([c])
        np.testing.assert_array_equal(c.phi, s.buffer.levels[c.buffer_index])
        s.record([c], [10.0 + c.episode])
        assert s.buffer.scores[c.buffer_index] == 10.0 + c.episode  # score went to its level
        assert s.buffer.last_played[c.buffer_index] == c.episode
    assert len(s.buffer) == 2


def test_rplr_decides_once_per_round():
    s = make_sampler("rplr", seed=3, config=CurriculumConfig(n_plr=4))
    s.record(s.next_levels(2, CTX), [1.0, 2.0])
    for _ in range(20):
        round_ = s.next_levels(4, CTX)
        assert len({c.replayed for c in round_}) == 1
        s.record(round_, [1.0] * 4)


def test_activeplr_every_round_updates():
    cfg = CurriculumConfig(n_plr=2)
    s = make_sampler("activeplr", seed=0, config=cfg)
    assert (s.buffer.rho, s.buffer.beta) == (0.1, 0.1)  # ActivePLR defaults
    # new levels come from ascent: give it a context with a policy-free uncertainty
    ctx = LevelContext(s0=np.full((2, 20), 0.5, np.float32), phi_index=(0, 1, 2, 3, 4),
                       uncertainty_fn=lambda obs, n: (obs[:, :5] ** 2).sum(dim=1))
    sources = []
    for _ in range(4):
        round_ = s.next_levels(2, ctx)
        assert all(c.update for c in round_)
        for c in round_:
            if c.replayed:  # a replay plays the stored level again
                np.testing.assert_array_equal(c.phi, s.buffer.levels[c.buffer_index])
        sources.append([c.source for c in round_])
        s.record(round_, [1.0, 2.0])
    # the empty buffer is filled by ascent; once it holds N_PLR = 2 levels every draw replays
    assert sources == [["ascent", "ascent"]] + [["replay", "replay"]] * 3
    assert len(s.buffer) == 2


def test_curriculum_state_roundtrip_reproduces_the_future():
    a = make_sampler("rplr", seed=5, config=CurriculumConfig(n_plr=3))
    for _ in range(4):
        r = a.next_levels(1, CTX)
        a.record(r, [float(r[0].episode)])
    state = a.state_dict()
    b = make_sampler("rplr", seed=99, config=CurriculumConfig(n_plr=3))
    b.load_state_dict(state)
    for _ in range(6):
        ra, rb = a.next_levels(1, CTX), b.next_levels(1, CTX)
        assert ra[0].episode == rb[0].episode and ra[0].source == rb[0].source
        np.testing.assert_array_equal(ra[0].phi, rb[0].phi)
        a.record(ra, [1.0])
        b.record(rb, [1.0])


def test_vanilla_and_dr():
    v = make_sampler("vanilla")
    assert [c.phi for c in v.next_levels(2, CTX)] == [None, None]
    d = make_sampler("dr", seed=1)
    phis = np.array([c.phi for c in d.next_levels(4, CTX)])
    assert phis.shape == (4, 5) and phis.min() >= 0 and phis.max() <= 1
    with pytest.raises(ValueError, match="unknown algorithm"):
        make_sampler("paired")
