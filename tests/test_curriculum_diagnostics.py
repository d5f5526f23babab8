"""The diagnostics of Meta-ADR's reward: rank correlations by hand, and a callback that leaves training as it was."""

import numpy as np
import pytest
import torch as th

from sb3_meta import MAML, MetaADR
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.evaluation import CurriculumDiagnosticsCallback
from sb3_meta.evaluation.curriculum_diagnostics import diagnostics_record, rank_correlation
from tests.conftest import CaptureLogger, small_env


def test_rank_correlation_by_hand():
    # Ranks of y: 1, 3, 2, 4; sum of squared rank differences 2; rho = 1 - 6 * 2 / (4 * (16 - 1)) = 0.8.
    assert rank_correlation(np.array([1.0, 2.0, 3.0, 4.0]), np.array([10.0, 30.0, 20.0, 40.0])) == pytest.approx(0.8)
    assert rank_correlation(np.array([1.0, 2.0, 3.0]), np.array([5.0, 1.0, -2.0])) == pytest.approx(-1.0)
    assert np.isnan(rank_correlation(np.ones(4), np.arange(4.0)))  # a constant ranks nothing
    assert np.isnan(rank_correlation(np.array([1.0]), np.array([2.0])))


def test_diagnostics_record_by_hand():
    record = diagnostics_record(
        3, np.zeros((3, 2)), np.array([0.0, 1.0, 2.0]), np.array([-5.0, -9.0, -6.0]), np.array([-1.0, -2.0, -3.0])
    )
    assert record["iteration"] == 3 and record["tasks"] == [[0.0, 0.0]] * 3
    assert record["reward_spread"] == pytest.approx(np.sqrt(2 / 3))
    assert record["rank_corr_post"] == pytest.approx(-1.0)
    # Gains 4, 7, 3 rank 2, 3, 1 against the rewards' 1, 2, 3: rho = 1 - 6 * (1 + 1 + 4) / (3 * 8) = -0.5.
    assert record["rank_corr_gain"] == pytest.approx(-0.5)


def _model():
    sampler = MetaADR(n_particles=2, rollout_length=2, hidden_sizes=(8,), discriminator_hidden_sizes=(8,))
    return MAML("MlpPolicy", small_env(5), sampler=sampler, meta_batch_size=4, fast_batch_size=2, seed=0)


def test_diagnostics_callback_logs_finite_correlations_and_does_not_change_training(deterministic_torch):
    plain, diagnosed = _model(), _model()
    capture = CaptureLogger()
    diagnosed.set_logger(capture)
    callback = CurriculumDiagnosticsCallback(n_episodes=3, seed=1)
    plain.learn(10**6, callback=StopTrainingOnMaxIterations(4))
    diagnosed.learn(10**6, callback=[StopTrainingOnMaxIterations(4), callback])
    for (name, a), b in zip(plain.policy.state_dict().items(), diagnosed.policy.state_dict().values()):
        assert th.equal(a, b), name
    for a, b in zip(plain.sampler.discriminator.network.parameters(), diagnosed.sampler.discriminator.network.parameters()):
        assert th.equal(a, b)
    np.testing.assert_array_equal(np.stack(plain.sampler.history), np.stack(diagnosed.sampler.history))
    assert plain.rng.state_dict()["generator"].equal(diagnosed.rng.state_dict()["generator"])

    # Iteration 0 has no discriminator yet; then one record per iteration, with the sampler's own rewards.
    assert [r["iteration"] for r in callback.records] == [1, 2, 3]
    np.testing.assert_allclose(callback.records[-1]["rewards"], diagnosed.sampler.last_task_rewards)
    assert "diagnostics/rank_corr_post" not in capture.dumped[0]
    for dumped in capture.dumped[1:]:
        assert np.isfinite(dumped["diagnostics/rank_corr_post"]) and np.isfinite(dumped["diagnostics/rank_corr_gain"])
    assert all(len(r["post_return"]) == 4 and -1 <= r["rank_corr_gain"] <= 1 for r in callback.records)


def test_diagnostics_callback_every_and_bad_arguments():
    model = _model()
    callback = CurriculumDiagnosticsCallback(n_episodes=2, every=2)
    model.learn(10**6, callback=[StopTrainingOnMaxIterations(5), callback])
    assert [r["iteration"] for r in callback.records] == [2, 4]
    with pytest.raises(ValueError, match="sampler is MetaADR"):
        MAML("MlpPolicy", small_env(5), meta_batch_size=2, fast_batch_size=2).learn(
            10, callback=CurriculumDiagnosticsCallback()
        )
    for kwargs, message in (({"n_episodes": 0}, "n_episodes"), ({"every": 1.5}, "every"), ({"seed": -1}, "seed")):
        with pytest.raises(ValueError, match=message):
            CurriculumDiagnosticsCallback(**kwargs)
