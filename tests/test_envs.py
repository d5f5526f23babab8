import importlib.util

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sb3_meta
from sb3_meta.envs import BatchedNavigation2D, Navigation2DEnv, get_task, make_task_vec_env, set_task, vec_env_choice
from sb3_meta.envs.registration import METAWORLD_TASK_ENVS
from sb3_meta.envs.vec_task_env import SequentialTaskVecEnv

#: Meta-World's 50 families are one class: a few of them, where metaworld is installed (tests/test_metaworld.py has the rest)
METAWORLD_CHECKED = ("reach-v3", "push-v3", "box-close-v3") if importlib.util.find_spec("metaworld") else ()
SB3_META_IDS = [
    env_id
    for env_id in gym.registry
    if env_id.startswith("sb3_meta/")
    and (env_id not in METAWORLD_TASK_ENVS or METAWORLD_TASK_ENVS[env_id] in METAWORLD_CHECKED)
]


def test_registered_envs_exist():
    assert "sb3_meta/Navigation2D-v0" in SB3_META_IDS


@pytest.mark.parametrize("env_id", SB3_META_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


def test_navigation_dynamics_by_hand():
    env = Navigation2DEnv()
    env.set_task([0.3, -0.2])
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [0.0, 0.0])
    obs, reward, terminated, truncated, _ = env.step(np.array([0.5, 0.05]))  # x is clipped to 0.1
    np.testing.assert_allclose(obs, [0.1, 0.05], rtol=1e-6)
    assert reward == pytest.approx(-np.hypot(0.2, 0.25))
    assert not terminated and not truncated


def test_navigation_terminates_at_goal_and_truncates_at_horizon():
    env = Navigation2DEnv(max_episode_steps=3)
    env.set_task([0.1, 0.1])
    env.reset()
    _, _, terminated, _, _ = env.step(np.array([0.1, 0.1]))
    assert terminated
    env.set_task([1.0, 1.0])
    env.reset()
    flags = [env.step(np.zeros(2))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_task_protocol_defaults_and_box():
    env = gym.make("sb3_meta/Navigation2D-v0", task_low=-2.0, task_high=[1.0, 2.0])
    space = env.unwrapped.task_space
    np.testing.assert_array_equal(space.low, [-2.0, -2.0])
    np.testing.assert_array_equal(space.high, [1.0, 2.0])
    assert gym.make("sb3_meta/Navigation2D-v0").unwrapped.task_space.high.tolist() == [0.5, 0.5]


def test_set_task_accepts_out_of_distribution_tasks():
    env = gym.make("sb3_meta/Navigation2D-v0")
    set_task(env, [1.7, -1.9])
    np.testing.assert_array_equal(get_task(env), [1.7, -1.9])


@pytest.mark.parametrize(
    "task, message",
    [
        ([0.1], "shape"),
        ([[0.1, 0.2]], "shape"),
        ([np.nan, 0.0], "NaN"),
        ([np.inf, 0.0], "NaN or inf"),
        (["a", "b"], "numeric"),
    ],
)
def test_set_task_rejects_bad_tasks(task, message):
    env = Navigation2DEnv()
    env.set_task([0.2, 0.2])
    with pytest.raises(ValueError, match=message):
        env.set_task(task)
    np.testing.assert_array_equal(env.get_task(), [0.2, 0.2])


def test_set_task_on_non_task_env():
    with pytest.raises(ValueError, match="not a task environment"):
        set_task(gym.make("Pendulum-v1"), [0.0])


@pytest.mark.parametrize("low, high", [(1.0, -1.0), (0.0, 0.0), (np.nan, 1.0), ([0, 0, 0], 1.0)])
def test_bad_task_box(low, high):
    with pytest.raises(ValueError, match="task_low"):
        Navigation2DEnv(task_low=low, task_high=high)


def test_batched_env_matches_plain_env():
    rng = np.random.default_rng(0)
    goals = np.array([[0.05, 0.05], [-0.4, 0.3], [0.2, -0.1]])
    horizon = 12
    actions = rng.normal(scale=0.08, size=(horizon, len(goals), 2))
    actions[:, 0] = [0.05, 0.05]  # reaches its goal at the first step and stops there
    batched = BatchedNavigation2D(Navigation2DEnv().task_space, horizon)
    batched_obs = [batched.reset(goals)]
    batched_rewards, batched_done = [], []
    for t in range(horizon):
        obs, reward, terminated, truncated = batched.step(actions[t])
        batched_obs.append(obs)
        batched_rewards.append(reward)
        batched_done.append(terminated | truncated)
    for i, goal in enumerate(goals):
        env = Navigation2DEnv(max_episode_steps=horizon)
        env.set_task(goal)
        obs_list = [env.reset()[0]]
        for t in range(horizon):
            obs, reward, terminated, truncated, _ = env.step(actions[t, i])
            obs_list.append(obs)
            assert batched_rewards[t][i] == reward
            assert batched_done[t][i] == (terminated or truncated)
            if terminated or truncated:
                break
        np.testing.assert_array_equal(np.array(obs_list), np.array(batched_obs)[: len(obs_list), i])


def test_make_task_vec_env_picks_batched_or_sequential(monkeypatch):
    assert isinstance(make_task_vec_env(gym.make("sb3_meta/Navigation2D-v0")), BatchedNavigation2D)
    assert make_task_vec_env(gym.make("sb3_meta/Navigation2D-v0", max_episode_steps=7)).horizon == 7
    wrapped = gym.wrappers.TransformReward(gym.make("sb3_meta/Navigation2D-v0"), lambda r: 2 * r)
    # The choice times one step of the env; on a loaded machine a cheap step can time slow, so fix the timing.
    monkeypatch.setattr(vec_env_choice, "measure_step_seconds", lambda env: vec_env_choice.PARALLEL_MIN_STEP_S / 10)
    assert isinstance(make_task_vec_env(wrapped), SequentialTaskVecEnv)


def test_sequential_vec_env_matches_batched():
    env = Navigation2DEnv(max_episode_steps=5)
    sequential = SequentialTaskVecEnv(env, 5)
    batched = env.make_vec_env()
    goals = np.array([[0.1, 0.2], [-0.3, 0.0]])
    np.testing.assert_array_equal(sequential.reset(goals), batched.reset(goals))
    for action in np.random.default_rng(1).normal(scale=0.1, size=(5, 2, 2)):
        for a, b in zip(sequential.step(action), batched.step(action)):
            np.testing.assert_allclose(a, b, rtol=1e-6)


def test_import_registers_env():
    assert sb3_meta.__version__
    assert gym.spec("sb3_meta/Navigation2D-v0").entry_point == "sb3_meta.envs.navigation:Navigation2DEnv"


def test_sequential_vec_env_keeps_the_wrappers():
    wrapped = gym.wrappers.TransformReward(gym.make("sb3_meta/Navigation2D-v0", max_episode_steps=3), lambda r: 2 * r)
    vec_env = make_task_vec_env(wrapped)
    vec_env.reset(np.array([[0.3, 0.4]]))
    _, rewards, _, _ = vec_env.step(np.zeros((1, 2)))
    assert rewards[0] == pytest.approx(-1.0)
