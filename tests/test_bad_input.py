"""Bad input gives a clear ValueError and changes nothing."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_meta import MAML, Uniform, UniformTaskWrapper, evaluate_adaptation
from sb3_meta.envs import TaskEnv
from tests.conftest import small_env


class DiscreteTaskEnv(TaskEnv):
    def __init__(self):
        super().__init__(-1.0, 1.0, (1,))
        self.observation_space = spaces.Box(-1, 1, (1,))
        self.action_space = spaces.Discrete(2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"meta_batch_size": 0}, "meta_batch_size"),
        ({"fast_batch_size": 0}, "fast_batch_size"),
        ({"fast_batch_size": 2.5}, "fast_batch_size"),
        ({"fast_lr": 0.0}, "fast_lr"),
        ({"fast_lr": -1.0}, "fast_lr"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"n_inner_steps": -1}, "n_inner_steps"),
        ({"gamma": 1.5}, "gamma"),
        ({"line_search_shrinking_factor": 1.0}, "line_search_shrinking_factor"),
        ({"sampler": "uniform"}, "TaskSampler"),
    ],
)
def test_bad_hyperparameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MAML("MlpPolicy", small_env(), **kwargs)


def test_unknown_policy():
    with pytest.raises(ValueError, match="Unknown policy"):
        MAML("CnnPolicy", small_env())


def test_env_without_task_protocol():
    with pytest.raises(ValueError, match="not a task environment"):
        MAML("MlpPolicy", "Pendulum-v1")


def test_unknown_env_id():
    with pytest.raises(ValueError, match="Cannot make env"):
        MAML("MlpPolicy", "sb3_meta/DoesNotExist-v0")


def test_non_box_action_space():
    with pytest.raises(ValueError, match="Box"):
        MAML("MlpPolicy", DiscreteTaskEnv())


def test_no_env():
    with pytest.raises(ValueError, match="needs a task env"):
        MAML("MlpPolicy", None)


def test_wrapper_and_sampler_together():
    with pytest.raises(ValueError, match="either the wrapper or"):
        MAML("MlpPolicy", UniformTaskWrapper(small_env()), sampler=Uniform())


def test_sampler_box_errors():
    with pytest.raises(ValueError, match="both"):
        Uniform(low=0.0)
    with pytest.raises(ValueError, match="task_low"):
        UniformTaskWrapper(small_env(), low=1.0, high=0.0)
    with pytest.raises(ValueError, match="shape"):
        UniformTaskWrapper(small_env(), low=[0, 0, 0], high=[1, 1, 1])


def test_wrong_task_shapes(model):
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    with pytest.raises(ValueError, match="shape"):
        model.adapt([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="NaN"):
        model.adapt([np.nan, 0.2])
    with pytest.raises(ValueError, match="shape"):
        evaluate_adaptation(model, small_env(), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="empty"):
        evaluate_adaptation(model, small_env(), np.zeros((0, 2)))
    assert all((before[k] == v).all() for k, v in model.policy.state_dict().items())


def test_evaluate_needs_a_maml_model():
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match="MAML model"):
        evaluate_adaptation(PPO("MlpPolicy", "Pendulum-v1"), small_env(), np.zeros((1, 2)))


def test_set_env_with_wrong_spaces(model):
    with pytest.raises(ValueError):
        model.set_env(gym.make("Pendulum-v1"))
