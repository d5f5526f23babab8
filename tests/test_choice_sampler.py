import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_meta import MAML, Choice
from sb3_meta.envs.task_space import make_task_space
from tests.conftest import small_env

CHOICES = [[0.2, -0.1], [-0.3, 0.4], [0.0, 0.0]]


def test_samples_only_the_choices_with_their_frequencies():
    sampler = Choice(CHOICES, probabilities=[2, 1, 1])
    sampler.bind(make_task_space(-0.5, 0.5, (2,)))
    sampler.seed(0)
    tasks = sampler.sample_tasks(4000)
    assert tasks.shape == (4000, 2)
    counts = [np.sum(np.all(tasks == choice, axis=1)) for choice in CHOICES]
    assert sum(counts) == 4000
    np.testing.assert_allclose(np.array(counts) / 4000, [0.5, 0.25, 0.25], atol=0.03)
    np.testing.assert_array_equal(sampler.task_space.low, [-0.3, -0.1])
    np.testing.assert_array_equal(sampler.task_space.high, [0.2, 0.4])


def test_one_dimensional_list_and_directions():
    sampler = Choice([-1.0, 1.0])
    sampler.bind(make_task_space(-1, 1, (1,)))
    sampler.seed(1)
    assert set(sampler.sample_tasks(50).ravel().tolist()) == {-1.0, 1.0}
    assert repr(sampler) == "Choice([[-1.0], [1.0]])"


@pytest.mark.parametrize(
    "tasks, probabilities, match",
    [
        ([], None, "non-empty"),
        ([[np.nan]], None, "finite"),
        ("abc", None, "numeric"),
        ([[1.0], [2.0]], [1.0], "probabilities"),
        ([[1.0], [2.0]], [-1.0, 2.0], "probabilities"),
    ],
)
def test_bad_input(tasks, probabilities, match):
    with pytest.raises(ValueError, match=match):
        Choice(tasks, probabilities)


def test_shape_mismatch_and_bad_n():
    sampler = Choice([[1.0], [2.0]])
    with pytest.raises(ValueError, match="shape"):
        sampler.bind(make_task_space(-1, 1, (2,)))
    with pytest.raises(ValueError, match="Box"):
        sampler.bind(spaces.Discrete(2))
    with pytest.raises(ValueError, match=r"Choice task \[2.0\] lies outside the env's task space"):
        sampler.bind(make_task_space(-1, 1, (1,)))
    sampler.bind(make_task_space(-2, 2, (1,)))
    with pytest.raises(ValueError, match="Choice.sample_tasks: n must be an integer >= 1, got 0"):
        sampler.sample_tasks(0)


def test_maml_save_load_round_trip(tmp_path):
    model = MAML(
        "MlpPolicy", small_env(5), sampler=Choice(CHOICES), seed=3, device="cpu", meta_batch_size=2, fast_batch_size=2
    )
    model.learn(40)
    model.save(tmp_path / "model.zip")
    loaded = MAML.load(tmp_path / "model.zip", env=small_env(5), device="cpu")
    assert isinstance(loaded.sampler, Choice)
    np.testing.assert_array_equal(loaded.sampler.tasks, CHOICES)
    model.learn(40, reset_num_timesteps=False)
    loaded.learn(40, reset_num_timesteps=False)
    for (name, a), b in zip(model.policy.state_dict().items(), loaded.policy.state_dict().values()):
        assert th.equal(a, b), name
    np.testing.assert_array_equal(model.sampler.sample_tasks(5), loaded.sampler.sample_tasks(5))
