"""The MuJoCo and maze task envs: checker, reward terms against hand computations, layouts, rules, MAML runs."""

import copy
import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sb3_meta
from sb3_meta import MAML, Choice, evaluate_adaptation, task_grid
from sb3_meta.common.plotting import plot_task_curve, plot_task_heatmap
from sb3_meta.envs import (
    BatchStepTaskVecEnv,
    SequentialTaskVecEnv,
    SubprocTaskVecEnv,
    find_horizon,
    make_task_vec_env,
)
from sb3_meta.envs.registration import MUJOCO_TASK_ENVS

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from sb3_meta.envs.mujoco.batch_vec_env import MujocoBatchTaskVecEnv  # noqa: E402 (needs mujoco)

ENV_IDS = sorted(MUJOCO_TASK_ENVS)
TASKS = {
    "sb3_meta/HalfCheetahVelocity-v0": [1.5],
    "sb3_meta/HalfCheetahDirection-v0": [-1.0],
    "sb3_meta/AntVelocity-v0": [2.0],
    "sb3_meta/AntDirection-v0": [-1.0],
    "sb3_meta/AntDirection2D-v0": [2.5],
    "sb3_meta/AntNavigation-v0": [1.0, -2.0],
    "sb3_meta/HumanoidDirection-v0": [2.0],
    "sb3_meta/PointMaze-v0": [1.0, -1.0],
    "sb3_meta/AntMaze-v0": [4.0, -4.0],
}
TINY = {"meta_batch_size": 2, "fast_batch_size": 2}


def make(env_id, **kwargs):
    return gym.make(env_id, **kwargs).unwrapped


@pytest.mark.filterwarnings("ignore:.*Box observation space m")
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_and_horizon(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert find_horizon(env) == 100 and env.unwrapped.max_episode_steps == 100
    assert find_horizon(gym.make(env_id, max_episode_steps=7)) == 7
    short = type(env.unwrapped)(max_episode_steps=3)  # the env truncates by itself too
    short.reset(seed=0)
    ends = [short.step(np.zeros(short.action_space.shape))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def _scaled(env, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=env.action_space.shape) * env.action_space.high


@pytest.mark.parametrize("env_id", ["sb3_meta/HalfCheetahVelocity-v0", "sb3_meta/HalfCheetahDirection-v0"])
def test_half_cheetah_reward(env_id):
    env = make(env_id, action_scale=10.0)
    env.set_task(TASKS[env_id])
    env.reset(seed=1)
    x_before = env.data.qpos[0]
    action = _scaled(env)
    _, reward, terminated, _, info = env.step(action)
    applied = action / 10.0  # the range is [-1, 1]
    np.testing.assert_allclose(env.data.ctrl, applied)
    velocity = (env.data.qpos[0] - x_before) / (env.model.opt.timestep * 5)
    task = TASKS[env_id][0]
    forward = -abs(velocity - task) if "Velocity" in env_id else task * velocity
    ctrl = 0.05 * np.sum(applied**2)
    assert info["reward_forward"] == pytest.approx(forward) and info["reward_ctrl"] == pytest.approx(-ctrl)
    assert reward == pytest.approx(forward - ctrl) and not terminated


@pytest.mark.parametrize(
    "env_id",
    ["sb3_meta/AntVelocity-v0", "sb3_meta/AntDirection-v0", "sb3_meta/AntDirection2D-v0", "sb3_meta/AntNavigation-v0"],
)
def test_ant_reward(env_id):
    env = make(env_id, action_scale=10.0)
    env.set_task(TASKS[env_id])
    env.reset(seed=2)
    torso = env.data.body("torso")
    xy_before = torso.xpos[:2].copy()
    action = _scaled(env, 1)
    _, reward, _, _, info = env.step(action)
    applied = action / 10.0
    velocity = (torso.xpos[0] - xy_before[0]) / env.dt
    task = np.array(TASKS[env_id])
    if "Direction2D" in env_id:
        y_velocity = (torso.xpos[1] - xy_before[1]) / env.dt
        term, key = np.cos(task[0]) * velocity + np.sin(task[0]) * y_velocity, "reward_forward"
    elif "Velocity" in env_id:
        term, key = -abs(velocity - task[0]) + 1.0, "reward_forward"
    elif "Direction" in env_id:
        term, key = task[0] * velocity, "reward_forward"
    else:
        term, key = -np.abs(torso.xpos[:2] - task).sum() + 4.0, "reward_goal"
    ctrl = 0.005 * np.sum(applied**2)
    contact = 0.0005 * np.sum(np.clip(env.data.cfrc_ext, -1, 1) ** 2)
    assert info[key] == pytest.approx(term)
    assert info["reward_ctrl"] == pytest.approx(-ctrl) and info["reward_contact"] == pytest.approx(-contact)
    assert info["reward_survive"] == 0.05
    assert reward == pytest.approx(term - ctrl - contact + 0.05)


def test_humanoid_reward_and_heading():
    env = make("sb3_meta/HumanoidDirection-v0", action_scale=10.0)
    theta = TASKS["sb3_meta/HumanoidDirection-v0"][0]
    env.set_task([theta])
    env.reset(seed=3)
    mass = env.model.body_mass

    def centre():
        return (mass @ env.data.xipos / mass.sum())[:2]

    before = centre()
    action = _scaled(env, 2)
    _, reward, _, _, info = env.step(action)
    applied = action * 0.04  # the range is [-0.4, 0.4]
    velocity = (centre() - before) / env.dt
    forward = 1.25 * (np.cos(theta) * velocity[0] + np.sin(theta) * velocity[1])
    ctrl = 0.1 * np.sum(applied**2)
    impact = min(5e-7 * np.sum(env.data.cfrc_ext**2), 10.0)
    assert info["reward_forward"] == pytest.approx(forward) and info["reward_ctrl"] == pytest.approx(-ctrl)
    assert info["reward_contact"] == pytest.approx(-impact) and info["reward_survive"] == 5.0
    assert reward == pytest.approx(forward - ctrl - impact + 5.0)


@pytest.mark.parametrize("env_id", ["sb3_meta/PointMaze-v0", "sb3_meta/AntMaze-v0"])
def test_maze_reward_goal_and_observation(env_id):
    env = make(env_id)
    env.set_task(TASKS[env_id])
    obs, info = env.reset(seed=4)
    np.testing.assert_array_equal(info["goal"], TASKS[env_id])  # a free position is the goal itself
    np.testing.assert_allclose(obs[:2], env.start_position)
    _, reward, terminated, _, info = env.step(env.action_space.sample())
    position = env.maze_env.data.qpos[:2]  # the simulator's position, not the observation the reward is computed from
    assert reward == pytest.approx(np.exp(-np.linalg.norm(position - np.array(TASKS[env_id]))))
    assert info["reward_goal"] == reward and not terminated
    distance_env = make(env_id, reward_type="distance")
    distance_env.reset(seed=4, options={"task": TASKS[env_id]})
    _, reward, _, _, _ = distance_env.step(np.zeros(distance_env.action_space.shape))
    assert reward == pytest.approx(-np.linalg.norm(distance_env.maze_env.data.qpos[:2] - np.array(TASKS[env_id])))


def test_goal_in_a_wall_moves_to_the_nearest_free_point():
    env = make("sb3_meta/PointMaze-v0")  # UMaze: the wall [-1.5, 0.5] x [-0.5, 0.5] splits it
    np.testing.assert_allclose(env.task_space.low, [-1.5, -1.5])
    env.reset(options={"task": [-1.0, 0.2]})
    np.testing.assert_allclose(env.goal, [-1.0, 0.5])
    np.testing.assert_allclose(env.get_task(), [-1.0, 0.2])
    np.testing.assert_allclose(env.project_goal([9.0, 0.0]), [1.5, 0.0])
    np.testing.assert_allclose(env.project_goal([0.7, 0.1]), [0.7, 0.1])
    maze = env.maze_env
    np.testing.assert_allclose(maze.model.site_pos[maze.target_site_id][:2], [-1.0, 0.5])  # the goal marker


BATCHED = {
    "sb3_meta/HalfCheetahVelocity-v0": "HalfCheetah-v5",
    "sb3_meta/HalfCheetahDirection-v0": "HalfCheetah-v5",
    "sb3_meta/AntVelocity-v0": "Ant-v5",
    "sb3_meta/AntDirection-v0": "Ant-v5",
    "sb3_meta/AntDirection2D-v0": "Ant-v5",
    "sb3_meta/AntNavigation-v0": "Ant-v5",
    "sb3_meta/HumanoidDirection-v0": "Humanoid-v5",
}


#: the observation entries that hold contact forces (Ant-v5: after qpos[2:] and qvel; Humanoid-v5: the last 78)
CONTACT_ENTRIES = {"Ant": slice(27, 105), "Humanoid": slice(270, 348)}


@pytest.mark.parametrize("env_id", sorted(BATCHED))
def test_physics_and_observations_are_gymnasiums(env_id):
    # Gymnasium's contact forces exactly with contact_forces_at="post_step"; the default "in_step" changes those
    # entries only (and the physics not at all).
    family = next((name for name in CONTACT_ENTRIES if name in env_id), None)
    exact = make(env_id, contact_forces_at="post_step") if family else make(env_id)
    in_step = make(env_id) if family else None
    base = gym.make(BATCHED[env_id]).unwrapped
    for env in (exact, in_step, base):
        if env is not None:
            env.reset(seed=4)
    rng = np.random.default_rng(0)
    differs = 0
    for _ in range(20):
        action = rng.uniform(-1, 1, size=base.action_space.shape) * base.action_space.high
        obs, _, terminated, _, _ = exact.step(action)
        base_obs, _, base_terminated, _, _ = base.step(action)
        np.testing.assert_array_equal(obs, base_obs)
        assert terminated == base_terminated
        if in_step is not None:
            in_step_obs, _, in_step_terminated, _, _ = in_step.step(action)
            contact = np.zeros(len(obs), dtype=bool)
            contact[CONTACT_ENTRIES[family]] = True
            np.testing.assert_array_equal(in_step_obs[~contact], base_obs[~contact])
            np.testing.assert_array_equal(in_step.data.qpos, base.data.qpos)
            assert in_step_terminated == base_terminated
            differs += not np.array_equal(in_step_obs[contact], base_obs[contact])
    if in_step is not None:
        assert differs > 0


def _episodes(vec_env, tasks, actions):
    out = [vec_env.reset(tasks, seed=7)]
    for action in actions:
        out.extend(vec_env.step(action))
    return out


@pytest.mark.parametrize("env_id", sorted(BATCHED))
def test_batched_steps_equal_one_env_steps(env_id):
    # A narrow healthy range makes the Ant episodes end early, at different steps.
    kwargs = {"healthy_z_range": (0.45, 1.0)} if "Ant" in env_id else {}
    env = gym.make(env_id, max_episode_steps=30, **kwargs)
    tasks = np.array([env.unwrapped.task_space.sample() for _ in range(6)])
    actions = np.random.default_rng(1).uniform(-1, 1, size=(30, 6, *env.action_space.shape))
    batched = _episodes(BatchStepTaskVecEnv(env, 30), tasks, actions)
    one_by_one = _episodes(SequentialTaskVecEnv(env, 30), tasks, actions)
    for got, expected in zip(batched, one_by_one):
        np.testing.assert_array_equal(got, expected)
    for n_threads in (1, 2):
        engine = make_task_vec_env(env, n_workers=n_threads)
        assert isinstance(engine, MujocoBatchTaskVecEnv) and engine.n_threads == n_threads
        for got, expected in zip(_episodes(engine, tasks, actions), one_by_one):
            np.testing.assert_array_equal(got, expected)
    terminated = np.array(batched[3::4])
    if "Ant" in env_id:
        assert 0 < terminated.sum() < 6
    parallel = SubprocTaskVecEnv(env, 30, n_workers=2)
    try:
        for got, expected in zip(_episodes(parallel, tasks, actions), batched):
            np.testing.assert_array_equal(got, expected)
    finally:
        parallel.close()


def test_batch_stepping_needs_transparent_wrappers_and_checks_shapes():
    env = gym.make("sb3_meta/AntVelocity-v0")
    wrapped = gym.wrappers.TransformReward(env, lambda reward: 2 * reward)
    assert isinstance(make_task_vec_env(wrapped, n_workers=1), SequentialTaskVecEnv)
    with pytest.raises(ValueError, match="cannot be stepped in batches"):
        BatchStepTaskVecEnv(wrapped, 100)
    single = env.unwrapped
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"expects \(8,\)"):
        single.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"shape \(2, 8\)"):
        type(single).step_batch([single, copy.deepcopy(single)], np.zeros((3, 8)))


@pytest.mark.parametrize(
    "env_id, size, v5_size", [("sb3_meta/AntVelocity-v0", 111, 105), ("sb3_meta/HumanoidDirection-v0", 376, 348)]
)
def test_legacy_observation(env_id, size, v5_size):
    env = make(env_id, legacy_observation=True)
    v5 = make(env_id)
    assert env.observation_space.shape == (size,) and v5.observation_space.shape == (v5_size,)
    obs, _ = env.reset(seed=0)
    v5_obs, _ = v5.reset(seed=0)
    for _ in range(5):
        action = env.action_space.sample()
        obs, *_ = env.step(action)
        v5_obs, *_ = v5.step(action)
    data = env.data
    if "Ant" in env_id:
        zero_slices = [slice(27, 33)]
        full = np.concatenate((data.qpos[2:], data.qvel, np.clip(data.cfrc_ext, -1, 1).ravel()))
    else:
        zero_slices = [slice(45, 55), slice(185, 191), slice(269, 275), slice(292, 298)]
        full = np.concatenate(
            (data.qpos[2:], data.qvel, data.cinert.ravel(), data.cvel.ravel(), data.qfrc_actuator, data.cfrc_ext.ravel())
        )
    # The gym-v2 layout of the whole MuJoCo arrays: the inserted entries are the world body's, which are zero.
    np.testing.assert_array_equal(obs, full)
    for zeros in zero_slices:
        assert np.all(obs[zeros] == 0)
    np.testing.assert_array_equal(np.delete(obs, np.r_[tuple(zero_slices)]), v5_obs)


@pytest.mark.parametrize("env_id, state_z", [("sb3_meta/AntVelocity-v0", 1.5), ("sb3_meta/HumanoidDirection-v0", 0.5)])
def test_termination_when_the_torso_leaves_the_healthy_range(env_id, state_z):
    env = make(env_id)
    env.reset(seed=0)
    _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
    assert not terminated and not truncated
    qpos = env.data.qpos.copy()
    qpos[2] = state_z
    env.set_state(qpos, env.data.qvel.copy())
    _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
    assert terminated and not truncated


def test_direction_encoding_and_out_of_range_actions():
    env = make("sb3_meta/AntDirection-v0")
    env.reset(seed=0, options={"task": [1.0]})
    _, _, _, _, forward = env.step(np.full(8, 5.0))
    np.testing.assert_array_equal(env.data.ctrl, np.ones(8))  # clipped to the env's range
    assert forward["reward_forward"] == pytest.approx(forward["x_velocity"])
    env.reset(seed=0, options={"task": [-1.0]})
    _, _, _, _, backward = env.step(np.full(8, 5.0))
    assert backward["reward_forward"] == pytest.approx(-backward["x_velocity"])
    planar = make("sb3_meta/AntDirection2D-v0")
    assert planar.planar and planar.task_space.low[0] == 0.0 and planar.task_space.high[0] == pytest.approx(2 * np.pi)
    for theta, expected in (
        (0.0, lambda i: i["x_velocity"]),
        (np.pi, lambda i: -i["x_velocity"]),
        (np.pi / 2, lambda i: i["y_velocity"]),
    ):
        planar.reset(seed=0, options={"task": [theta]})
        info = planar.step(np.full(8, 0.5))[4]
        assert info["reward_forward"] == pytest.approx(expected(info), abs=1e-12)
    assert pickle.loads(pickle.dumps(planar)).planar
    with pytest.raises(ValueError, match="outside the env's task space"):
        MAML("MlpPolicy", gym.make("sb3_meta/AntDirection2D-v0"), sampler=Choice([[-1.0], [1.0]]))
    scaled = make("sb3_meta/AntDirection-v0", action_scale=10.0)
    scaled.reset(seed=0)
    scaled.step(np.full(8, 50.0))
    np.testing.assert_array_equal(scaled.data.ctrl, np.ones(8))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_tasks_raise(env_id):
    env = make(env_id)
    wrong = [0.0] * (3 - env.task_space.shape[0])
    with pytest.raises(ValueError, match="shape"):
        env.set_task(wrong)
    with pytest.raises(ValueError, match="NaN"):
        env.set_task([np.nan] * env.task_space.shape[0])


@pytest.mark.parametrize(
    "env_id, kwargs, match",
    [
        ("sb3_meta/AntVelocity-v0", {"max_episode_steps": 0}, "max_episode_steps"),
        ("sb3_meta/AntVelocity-v0", {"action_scale": -1.0}, "action_scale"),
        ("sb3_meta/HalfCheetahVelocity-v0", {"task_low": 2.0, "task_high": 1.0}, "strictly below"),
        ("sb3_meta/AntVelocity-v0", {"legacy_observation": True, "include_cfrc_ext_in_observation": False}, "legacy"),
        ("sb3_meta/PointMaze-v0", {"maze_map": "Spiral"}, "maze_map must be one of 'UMaze'"),
        ("sb3_meta/PointMaze-v0", {"start_cell": (0, 0)}, "start_cell"),
        ("sb3_meta/PointMaze-v0", {"reward_type": "sparse"}, "reward_type"),
    ],
)
def test_bad_arguments_raise(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id", ["sb3_meta/AntNavigation-v0", "sb3_meta/PointMaze-v0"])
def test_copies_keep_the_task(env_id):
    env = make(env_id)
    env.set_task(TASKS[env_id])
    for copied in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        np.testing.assert_array_equal(copied.get_task(), TASKS[env_id])
        obs, _ = copied.reset(seed=0)
        np.testing.assert_array_equal(obs, env.reset(seed=0)[0])


def test_missing_mujoco_names_the_extra(monkeypatch):
    for name in list(sys.modules):
        if name.startswith(("sb3_meta.envs.mujoco", "gymnasium.envs.mujoco", "mujoco")):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(gym.error.DependencyNotInstalled, match=r'pip install "sb3-meta\[mujoco\]"'):
        gym.make("sb3_meta/AntVelocity-v0")
    with pytest.raises(ValueError, match=r"sb3-meta\[mujoco\]"):
        MAML("MlpPolicy", "sb3_meta/HalfCheetahVelocity-v0")
    assert "sb3_meta/AntVelocity-v0" in gym.registry and sb3_meta.Choice is not None


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_small_maml_run_and_evaluation(env_id):
    env = gym.make(env_id, max_episode_steps=5)
    sampler = Choice([[-1.0], [1.0]]) if "Direction-v0" in env_id and "Humanoid" not in env_id else None
    model = MAML("MlpPolicy", env, sampler=sampler, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, **TINY)
    model.learn(2 * 2 * 2 * 2 * 5)
    assert model.n_iterations == 2
    dim = env.unwrapped.task_space.shape[0]
    box = env.unwrapped.task_space
    tasks = task_grid(box.low, box.high, (box.high - box.low) / 2, dim=dim)
    assert tasks.shape == (3**dim, dim)
    results = evaluate_adaptation(model, gym.make(env_id, max_episode_steps=5), tasks, n_episodes=2, seed=0)
    assert np.all(np.isfinite(results.post_mean)) and len(results) == len(tasks)
    # The figure shows these results and the model's training box.
    low, high = model.sampler.task_space.low, model.sampler.task_space.high
    if dim == 1:
        axes = plot_task_curve(results).axes[0]
        pre, post = axes.lines
        order = np.argsort(tasks[:, 0])
        np.testing.assert_allclose(post.get_xdata(), tasks[order, 0])
        np.testing.assert_allclose(pre.get_ydata(), results.pre_mean[order])
        np.testing.assert_allclose(post.get_ydata(), results.post_mean[order])
        (training_range,) = axes.patches
        np.testing.assert_allclose(training_range.get_x() + np.array([0.0, training_range.get_width()]), [low[0], high[0]])
    else:
        axes = plot_task_heatmap(results).axes[0]
        # Rows are task[1] and columns task[0], from the lowest.
        cells = np.searchsorted(np.unique(tasks[:, 1]), tasks[:, 1]), np.searchsorted(np.unique(tasks[:, 0]), tasks[:, 0])
        np.testing.assert_allclose(axes.images[0].get_array()[cells], results.post_mean)
        (training_box,) = axes.patches
        np.testing.assert_allclose(training_box.get_xy(), low)
        np.testing.assert_allclose([training_box.get_width(), training_box.get_height()], high - low)


def test_import_sb3_meta_without_mujoco():
    code = (
        "import sys; sys.modules['mujoco'] = None; sys.modules['gymnasium_robotics'] = None\n"
        "import gymnasium as gym, sb3_meta\n"
        "assert 'sb3_meta/AntVelocity-v0' in gym.registry and 'mujoco' not in [m for m in sys.modules if sys.modules[m]]\n"
        "try:\n    gym.make('sb3_meta/PointMaze-v0')\nexcept gym.error.DependencyNotInstalled as error:\n    print(error)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert 'pip install "sb3-meta[mujoco]"' in result.stdout
