import json

import numpy as np
import pytest
import torch as th

from sb3_meta import AdaptationResults, evaluate_adaptation, task_grid
from tests.conftest import small_env


def test_task_grid_matches_the_paper_grid():
    grid = task_grid(-2.0, 2.0, 0.5)
    assert grid.shape == (81, 2)
    np.testing.assert_array_equal(np.unique(grid[:, 0]), np.arange(-2.0, 2.01, 0.5))
    np.testing.assert_array_equal(grid[0], [-2.0, -2.0])
    np.testing.assert_array_equal(grid[1], [-2.0, -1.5])
    assert task_grid(0.0, 2.0, 0.1, dim=1).shape == (21, 1)
    assert task_grid([0.0, -1.0], [1.0, 1.0], [0.5, 1.0]).shape == (3 * 3, 2)


@pytest.mark.parametrize("args", [(1.0, 0.0, 0.5), (0.0, 1.0, 0.0), (0.0, 1.0, -1.0), ([0, 0], [1, 1, 1], 0.5)])
def test_task_grid_bad_input(args):
    with pytest.raises(ValueError):
        task_grid(*args)


def _zero_policy(model):
    """Make the meta-policy stay put: zero mean, a tiny std."""
    with th.no_grad():
        for name, param in model.policy.named_parameters():
            param.fill_(-20.0 if name == "log_std" else 0.0)


def test_results_of_a_hand_made_policy(model):
    _zero_policy(model)
    goals = np.array([[0.3, 0.4], [-1.0, 0.0], [0.0, 0.0]])
    results = evaluate_adaptation(model, small_env(horizon=10), goals, n_episodes=3, n_steps=0, seed=0)
    # Standing still at the origin for 10 steps earns -10 * distance; the origin goal ends at once.
    np.testing.assert_allclose(results.pre_mean, [-5.0, -10.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(results.post_mean, results.pre_mean, atol=1e-4)
    np.testing.assert_allclose(results.pre_std, 0.0, atol=1e-4)
    np.testing.assert_array_equal(results.in_distribution, [True, False, True])
    np.testing.assert_allclose(results.adaptation_gain, results.post_mean - results.pre_mean)


def test_evaluation_is_seeded_and_saves(tmp_path, model):
    model.learn(200)
    tasks = task_grid(-1.0, 1.0, 1.0)
    first = evaluate_adaptation(model, small_env(), tasks, n_episodes=4, seed=5)
    second = evaluate_adaptation(model, small_env(), tasks, n_episodes=4, seed=5)
    np.testing.assert_array_equal(first.post_mean, second.post_mean)
    assert len(first) == 9 and first.summary()["in/pre_mean"] <= 0
    for suffix in (".csv", ".json"):
        path = first.save(tmp_path / f"results{suffix}")
        back = AdaptationResults.load(path)
        np.testing.assert_allclose(back.tasks, first.tasks)
        np.testing.assert_allclose(back.adaptation_gain, first.adaptation_gain)
        np.testing.assert_array_equal(back.in_distribution, first.in_distribution)
    assert json.loads((tmp_path / "results.json").read_text())["info"]["n_episodes"] == 4


def test_results_file_errors(tmp_path):
    with pytest.raises(ValueError, match="No results file"):
        AdaptationResults.load(tmp_path / "missing.csv")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not an AdaptationResults"):
        AdaptationResults.load(tmp_path / "other.csv")


def test_results_of_a_policy_that_always_moves_toward_plus_x(model):
    with th.no_grad():
        for name, param in model.policy.named_parameters():
            param.zero_()
            if name == "log_std":
                param.fill_(-20.0)
        model.policy.mean_net[-1].bias.copy_(th.tensor([5.0, 0.0]))  # clipped to a step of (+0.1, 0)
    goals = np.array([[0.5, 0.0], [0.0, 0.3], [-0.2, 0.0]])
    results = evaluate_adaptation(model, small_env(horizon=10), goals, n_episodes=2, n_steps=0, seed=0)
    steps = 0.1 * np.arange(1, 11)
    expected = [
        -np.abs(steps[:5] - 0.5).sum(),  # reaches (0.5, 0) at step 5 and stops there
        -np.hypot(steps, 0.3).sum(),
        -(steps + 0.2).sum(),
    ]
    np.testing.assert_allclose(results.pre_mean, expected, atol=1e-4)
    np.testing.assert_allclose(results.post_mean, expected, atol=1e-4)
