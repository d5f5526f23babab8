"""Meta-World's ML1 families on mujoco 4: the fix checked by Meta-World's own scripted policies, the task vector and
its zero-width dimensions under every sampler, rejected tasks, the success signal, the ML1 tasks and bad input."""

from __future__ import annotations

import importlib
import importlib.util
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.error import DependencyNotInstalled

import sb3_meta
from sb3_meta import ALPGMM, BoundaryADR, MetaADR, PrioritizedTasks, Uniform
from sb3_meta.common.episodes import EpisodeBatch, collect_episodes
from sb3_meta.common.results import AdaptationResults, merge_results
from sb3_meta.envs import SequentialTaskVecEnv, SubprocTaskVecEnv, make_task_vec_env
from sb3_meta.envs.registration import METAWORLD_ENV_NAMES, METAWORLD_INSTALL, METAWORLD_TASK_ENVS
from sb3_meta.envs.task_space import make_env
from sb3_meta.experiments.aggregate import Cell, summarise
from sb3_meta.experiments.config import RunConfig
from sb3_meta.experiments.runner import train_run
from sb3_meta.experiments.tables import summary_markdown
from sb3_meta.presets import find_preset
from sb3_meta.samplers.teacher_benchmark import fake_episodes
from tests.conftest import CaptureLogger

requires_metaworld = pytest.mark.skipif(
    importlib.util.find_spec("metaworld") is None,
    reason=f"metaworld is not installed ({METAWORLD_INSTALL}; CI installs it)",
)
REACH = "sb3_meta/MetaWorld-reach-v3"


def metaworld_module():
    return importlib.import_module("sb3_meta.envs.metaworld")


def one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


@requires_metaworld
def test_the_registered_names_are_metaworlds_ml1_names_and_import_sb3_meta_leaves_metaworld_alone():
    import metaworld

    assert METAWORLD_ENV_NAMES == tuple(metaworld.ML1.ENV_NAMES)
    assert all(gym.registry[env_id].max_episode_steps == 500 for env_id in METAWORLD_TASK_ENVS)
    assert find_preset(REACH).maml["meta_batch_size"] == 20
    code = "import sys, gymnasium as gym, sb3_meta; gym.make('sb3_meta/Navigation2D-v0'); print('metaworld' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


@requires_metaworld
@pytest.mark.filterwarnings("ignore:Constant\\(s\\) may be too high")
@pytest.mark.parametrize("name", ["reach-v3", "push-v3", "pick-place-v3", "door-open-v3"])
def test_metaworlds_scripted_policies_succeed_through_the_family(name):
    # The check that the mujoco-4 fix is right: a wrong weld leaves the hand where the policies do not expect it.
    from metaworld.policies import ENV_POLICY_MAP

    env = gym.make(f"sb3_meta/MetaWorld-{name}", goal_observable=True)
    policy = ENV_POLICY_MAP[name]()
    successes = 0
    for task in metaworld_module().ml1_tasks(name, "train")[:5]:
        observation, _ = env.reset(options={"task": task})
        for _ in range(500):
            observation, _, _, truncated, info = env.step(policy.get_action(observation))
            if info["success"] or truncated:
                break
        successes += bool(info["success"])
    env.close()
    assert successes >= 4


@requires_metaworld
def test_the_task_is_metaworlds_task_vector_in_its_box_and_the_goal_is_hidden():
    env = gym.make(REACH)
    metaworld_env = env.unwrapped.metaworld_env
    space = env.unwrapped.task_space
    np.testing.assert_array_equal(space.low, metaworld_env._random_reset_space.low)
    np.testing.assert_array_equal(space.high, metaworld_env._random_reset_space.high)
    assert space.shape == (6,) and np.flatnonzero(space.high == space.low).tolist() == [2]
    task = np.array([0.05, 0.62, 0.02, -0.05, 0.85, 0.2])
    observation, info = env.reset(seed=0, options={"task": task})
    np.testing.assert_array_equal(info["task"], task)
    np.testing.assert_allclose(metaworld_env._target_pos, task[3:])
    np.testing.assert_array_equal(observation[-3:], 0.0)
    assert env.observation_space.contains(observation) and env.observation_space.shape == (39,)
    observable = gym.make(REACH, goal_observable=True)
    np.testing.assert_allclose(observable.reset(options={"task": task})[0][-3:], task[3:])
    assert observable.observation_space == env.observation_space


@requires_metaworld
def test_all_50_families_reset_on_tasks_of_their_box_and_step():
    rng = np.random.default_rng(0)
    for env_id in METAWORLD_TASK_ENVS:
        env = gym.make(env_id)
        space = env.unwrapped.task_space
        for _ in range(2):
            env.reset(options={"task": rng.uniform(space.low, space.high)})
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and "success" in info
        env.close()


@requires_metaworld
def test_a_task_the_reset_rejects_is_moved_to_the_nearest_one_it_accepts():
    env = gym.make("sb3_meta/MetaWorld-push-v3")
    task = np.array([0.0, 0.69, 0.02, 0.02, 0.8, 0.01])  # object and goal 0.11 apart in x-y: push-v3 redraws below 0.15
    _, info = env.reset(options={"task": task})
    played = info["task"]
    apart = np.linalg.norm(played[0:2] - played[3:5])
    assert 0.15 <= apart < 0.152
    np.testing.assert_array_equal(played[[2, 5]], task[[2, 5]])  # the zero-width z and the goal's z stay
    np.testing.assert_array_equal(env.unwrapped.get_task(), task)
    assert env.step(env.action_space.sample())[4]["task"].tolist() == played.tolist()
    copy = pickle.loads(pickle.dumps(env.unwrapped))  # what worker processes get: rebuilt, with the task set
    np.testing.assert_array_equal(copy.get_task(), task)
    np.testing.assert_array_equal(copy.reset()[1]["task"], played)
    # box-close-v3 rejects most of its box, its object's z (zero width) must stay.
    box_close = gym.make("sb3_meta/MetaWorld-box-close-v3")
    centre = (box_close.unwrapped.task_space.low + box_close.unwrapped.task_space.high) / 2
    played = box_close.reset(options={"task": centre})[1]["task"]
    assert np.linalg.norm(played[0:2] - played[3:5]) >= 0.25 and played[2] == centre[2] and played[5] == centre[5]


def sampler_cases():
    return [
        Uniform(),
        MetaADR(n_particles=4),
        ALPGMM(fit_every=2, max_components=3, fit_window=20),
        BoundaryADR(threshold_low=0.2, threshold_high=0.5, buffer_size=2, step=0.2),
        PrioritizedTasks(buffer_size=6),
    ]


@requires_metaworld
@pytest.mark.parametrize("sampler", sampler_cases(), ids=lambda sampler: type(sampler).__name__)
def test_every_sampler_works_on_a_box_with_zero_width_dimensions(sampler):
    space = gym.make("sb3_meta/MetaWorld-plate-slide-back-v3").unwrapped.task_space  # 5 of 6 dimensions of zero width
    fixed = space.high == space.low
    sampler.bind(space)
    sampler.seed(0)
    rng = np.random.default_rng(0)
    for _ in range(6):
        tasks = sampler.sample_tasks(8)
        assert np.all(np.isfinite(tasks)) and np.all((tasks >= space.low) & (tasks <= space.high))
        np.testing.assert_array_equal(tasks[:, fixed], np.broadcast_to(space.low[fixed], tasks[:, fixed].shape))
        pre, post = fake_episodes(tasks, rng.uniform(0, 1, 8)), fake_episodes(tasks, rng.uniform(0, 1, 8))
        stats = sampler.update(tasks, pre, post)
        assert all(np.isfinite(value) for value in stats.values() if isinstance(value, float)), stats
    if isinstance(sampler, BoundaryADR):
        low, high = sampler.box()
        assert np.all(low[fixed] == high[fixed]) and np.any(low[~fixed] < high[~fixed])


def test_samplers_take_a_box_with_a_zero_width_dimension_of_their_own():
    sampler = Uniform(low=[0.0, 1.0], high=[1.0, 1.0])
    sampler.bind(gym.spaces.Box(-2.0, 2.0, (2,)))
    assert np.all(sampler.sample_tasks(4)[:, 1] == 1.0)
    with pytest.raises(ValueError) as error:
        Uniform(low=[0.0, 1.5], high=[1.0, 1.0])
    assert "or equal to it, to fix that dimension" in one_line(error)


def scripted_policy_fn(name: str):
    """:return: a policy function acting as Meta-World's scripted policy, with almost no noise"""
    from metaworld.policies import ENV_POLICY_MAP

    policy = ENV_POLICY_MAP[name]()

    def policy_fn(observations: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        flat = observations.reshape(-1, observations.shape[-1]).double().numpy()
        actions = np.array([policy.get_action(observation) for observation in flat], dtype=np.float32)
        mean = th.as_tensor(actions).reshape(*observations.shape[:-1], -1)
        return mean, th.full_like(mean, -20.0)

    return policy_fn


@requires_metaworld
@pytest.mark.filterwarnings("ignore:Constant\\(s\\) may be too high")
def test_success_flows_into_the_episodes_from_this_process_and_from_workers():
    env = gym.make(REACH, goal_observable=True, max_episode_steps=150)
    tasks = metaworld_module().ml1_tasks("reach-v3", "train")[:2]
    vec_env = make_task_vec_env(env, n_workers=2)
    assert isinstance(vec_env, SubprocTaskVecEnv)  # a MuJoCo model: worker processes
    for collector in (SequentialTaskVecEnv(env, 150), vec_env):
        batch = collect_episodes(collector, scripted_policy_fn("reach-v3"), tasks, 2, th.Generator().manual_seed(0), seed=0)
        collector.close()
        assert batch is not None and batch.successes is not None and batch.successes.shape == (2, 2)
        assert batch.success_rate() == 1.0

    def standing(observations: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return (th.zeros(*observations.shape[:-1], 4),) * 2

    still = collect_episodes(SequentialTaskVecEnv(env, 3), standing, tasks, 1, th.Generator())
    assert still is not None and still.success_rate() == 0.0


def test_envs_without_success_give_none_and_log_no_success(model):
    batch = collect_episodes(model.collection_env, model.policy_fn(None), np.zeros((2, 2)), 2, th.Generator(), seed=0)
    assert isinstance(batch, EpisodeBatch) and batch.successes is None and batch.success_rate() is None
    logger = CaptureLogger()
    model.set_logger(logger)
    model.learn(1)
    assert logger.dumped and not any("adaptation_success" in key for key in logger.dumped[-1])


@requires_metaworld
def test_a_run_with_meta_adr_and_an_ml1_evaluation_finishes_without_figures_for_6d_tasks(tmp_path):
    config = {
        "env": REACH,
        "env_kwargs": {"max_episode_steps": 10},
        "maml_kwargs": {"meta_batch_size": 2, "fast_batch_size": 1},
        "sampler": "meta-adr",
        "sampler_kwargs": {"n_particles": 2},
        "iterations": 1,
        "evaluation": {"tasks": metaworld_module().ml1_tasks("reach-v3", "test")[:2].tolist(), "n_episodes": 1},
    }
    summary = train_run(RunConfig.from_dict(config), tmp_path / "run", n_workers=1)
    assert "curriculum.csv" in summary["files"] and not any(name.endswith(".png") for name in summary["files"])
    assert {"evaluation.csv", "evaluation.json"} <= set(summary["files"]) and None not in summary["files"]


@requires_metaworld
def test_maml_logs_the_success_rates_before_and_after_adaptation():
    env = gym.make(REACH, max_episode_steps=20)
    model = sb3_meta.MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=1, n_workers=1, seed=0, threads=1)
    logger = CaptureLogger()
    model.set_logger(logger)
    model.learn(1)
    assert {"rollout/pre_adaptation_success", "rollout/post_adaptation_success"} <= set(logger.dumped[-1])


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_adaptation_results_keep_success_rates(tmp_path, suffix):
    tasks = np.arange(6.0).reshape(3, 2)
    ones, inside = np.ones(3), np.array([True, True, False])
    results = AdaptationResults(
        tasks, ones, ones, 2 * ones, ones, inside, pre_success=np.array([0.0, 0.5, 1.0]), post_success=np.ones(3)
    )
    loaded = AdaptationResults.load(results.save(tmp_path / f"results{suffix}"))
    np.testing.assert_array_equal(loaded.pre_success, results.pre_success)
    np.testing.assert_array_equal(loaded.post_success, results.post_success)
    assert loaded.summary()["in/pre_success"] == 0.25 and loaded.summary()["all/post_success"] == 1.0
    merged = merge_results([results, AdaptationResults(tasks, ones, ones, ones, ones, inside, post_success=np.zeros(3))])
    assert merged.pre_success is None and merged.post_success.tolist() == [0.5, 0.5, 0.5]
    plain = AdaptationResults.load(AdaptationResults(tasks, ones, ones, ones, ones, inside).save(tmp_path / f"p{suffix}"))
    assert plain.pre_success is None and "all/pre_success" not in plain.summary()


def test_sweep_reports_give_success_rates_where_the_runs_have_them():
    tasks, ones, inside = np.zeros((2, 1)), np.ones(2), np.ones(2, dtype=bool)
    with_success = [
        AdaptationResults(tasks, ones, ones, ones, ones, inside, pre_success=np.full(2, rate), post_success=np.ones(2))
        for rate in (0.0, 0.5)
    ]
    rows = [
        summarise(Cell("reach-v3", "uniform", [0, 1], with_success, [], []), {}),
        summarise(Cell("plain", "uniform", [0], [AdaptationResults(tasks, ones, ones, ones, ones, inside)], [], []), {}),
    ]
    assert rows[0]["all_pre_success_mean"] == 0.25 and rows[0]["all_post_success_mean"] == 1.0
    assert "all_pre_success_mean" not in rows[1]
    table = summary_markdown(rows)
    assert "| success pre | success post |" in table and "| 0.25 ± 0.25 | 1.00 ± 0.00 |" in table
    assert "success" not in summary_markdown(rows[1:])


@requires_metaworld
def test_ml1_tasks_are_metaworlds_own_train_and_test_tasks():
    import metaworld

    module = metaworld_module()
    train, test = module.ml1_tasks("reach-v3", "train"), module.ml1_tasks("reach-v3", "test")
    assert train.shape == test.shape == (50, 6) and not np.allclose(train, test)
    np.testing.assert_array_equal(train, module.decode_tasks(metaworld.ML1("reach-v3", seed=0).train_tasks))
    space = gym.make(REACH).unwrapped.task_space
    assert np.all((test >= space.low) & (test <= space.high))


@requires_metaworld
def test_ml10_test_tasks_are_per_class_task_vectors_of_each_family():
    tasks = metaworld_module().ml10_tasks("test")
    assert sorted(tasks) == ["door-close-v3", "drawer-open-v3", "lever-pull-v3", "shelf-place-v3", "sweep-into-v3"]
    for name, vectors in tasks.items():
        space = gym.make(f"sb3_meta/MetaWorld-{name}").unwrapped.task_space
        assert vectors.shape == (50, *space.shape) and np.all((vectors >= space.low) & (vectors <= space.high))


@requires_metaworld
def test_bad_input_gives_one_line_errors_naming_the_fix():
    module = metaworld_module()
    with pytest.raises(ValueError) as error:
        module.MetaWorldTaskEnv("reach-v2")
    assert "did you mean 'reach-v3'?" in one_line(error)
    with pytest.raises(ValueError) as error:
        module.ml1_tasks("pushh-v3")
    assert "did you mean 'push-v3'?" in one_line(error)
    with pytest.raises(ValueError) as error:
        make_env("sb3_meta/MetaWorld-reachh-v3")
    assert "did you mean 'sb3_meta/MetaWorld-reach-v3'?" in one_line(error)
    with pytest.raises(ValueError) as error:
        module.ml1_tasks("reach-v3", "validation")
    assert "split must be one of 'train', 'test'" in one_line(error)
    env = gym.make(REACH)
    with pytest.raises(ValueError) as error:
        env.reset(options={"task": np.zeros(3)})
    assert "shape (3,)" in one_line(error) and "(6,)" in str(error.value)
    with pytest.raises(ValueError) as error:
        env.unwrapped.set_task([0.0, 0.6, 0.02, np.nan, 0.8, 0.1])
    assert "tasks must be finite" in one_line(error)
    env.reset(seed=0)
    with pytest.raises(ValueError) as error:
        env.step(np.zeros(3))
    assert "this env expects (4,)" in one_line(error)


@requires_metaworld
def test_another_metaworld_version_is_warned_about_in_one_line(monkeypatch):
    module = metaworld_module()
    monkeypatch.setattr(module, "installed_version", lambda: "3.2.0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module.apply_mujoco4_fix()
    (warning,) = caught
    assert "metaworld 3.2.0 is installed" in str(warning.message) and METAWORLD_INSTALL in str(warning.message)
    assert "\n" not in str(warning.message)


def test_metaworld_missing_gives_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "metaworld", None)  # what `import metaworld` finds then: an ImportError
    monkeypatch.delitem(sys.modules, "sb3_meta.envs.metaworld", raising=False)
    with pytest.raises(DependencyNotInstalled) as error:
        importlib.import_module("sb3_meta.envs.metaworld")
    assert f'pip install "sb3-meta[mujoco]" && {METAWORLD_INSTALL}' in one_line(error)
    with pytest.raises(DependencyNotInstalled, match="pip install --no-deps metaworld==3.1.1"):
        gym.make(REACH)
