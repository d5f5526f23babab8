"""What SB3 users rely on: callback locals, exact resume after any stop, an honest progress bar, load without env,
tensorboard errors, learning curves from the callback."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.callbacks import BaseCallback

from sb3_meta import MAML, MetaADR, MetaEvalCallback, Uniform, task_grid
from sb3_meta.common.callbacks import (
    IterationPrinter,
    MetaCheckpointCallback,
    MetaProgressBarCallback,
    StopTrainingOnMaxIterations,
    list_checkpoints,
)
from sb3_meta.common.plotting import plot_task_learning_curves
from tests.conftest import small_env


class LocalsRecorder(BaseCallback):
    def __init__(self):
        super().__init__()
        self.steps = []

    keys = ("new_obs", "rewards", "dones", "infos", "tasks", "env_tasks", "phase", "inner_step", "meta_iteration")

    def _on_step(self):
        self.steps.append({key: self.locals[key] for key in self.keys})
        self.all_keys = set(self.locals)
        return True


def test_callback_locals_hold_the_vec_env_step_and_the_meta_iteration():
    model = MAML("MlpPolicy", small_env(horizon=5), meta_batch_size=2, fast_batch_size=3, seed=0)
    recorder = LocalsRecorder()
    model.learn(10**6, callback=[recorder, StopTrainingOnMaxIterations(2)])
    n_envs = 2 * 3
    first = recorder.steps[0]
    assert first["new_obs"].shape == (n_envs, 2) and first["rewards"].shape == (n_envs,) and first["dones"].shape == (n_envs,)
    assert len(first["infos"]) == n_envs and first["tasks"].shape == (2, 2) and first["env_tasks"].shape == (n_envs, 2)
    assert [s["phase"] for s in recorder.steps[:6]] == ["pre_adaptation"] * 5 + ["post_adaptation"]
    assert {s["meta_iteration"] for s in recorder.steps} == {0, 1, 2}  # the third is the one the stopper cancels
    documented = {"total_timesteps", "n_transitions", "actions", *LocalsRecorder.keys, "pre_episodes", "post_episodes"}
    documented |= {"post_advantages", "inner_steps", "adapted_params"}
    assert recorder.all_keys == documented  # what README and docs/callbacks.md list, no learn() internals
    # Every episode ends exactly once, with Monitor's episode info whose return is the sum of its rewards.
    returns, ended = np.zeros(n_envs), 0
    for step in recorder.steps[:5]:
        returns += step["rewards"]
        for index in np.flatnonzero(step["dones"]):
            episode = step["infos"][index]["episode"]
            assert episode["l"] <= 5 and episode["r"] == pytest.approx(returns[index], rel=1e-5)
            assert set(episode) == {"r", "l", "t"} and "terminal_observation" in step["infos"][index]
            ended += 1
    assert ended == n_envs


def _params(model):
    return th.cat([p.detach().flatten() for p in model.policy.parameters()])


@pytest.mark.parametrize("sampler_cls", [Uniform, lambda: MetaADR(n_particles=2, rollout_length=2)])
def test_stop_save_load_continue_equals_uninterrupted(tmp_path, sampler_cls):
    def make():
        return MAML("MlpPolicy", small_env(), sampler=sampler_cls(), meta_batch_size=4, fast_batch_size=3, seed=3)

    straight = make()
    straight.learn(10**6, callback=StopTrainingOnMaxIterations(4))

    stopped = make()
    checkpoints = MetaCheckpointCallback(save_freq=1, save_path=tmp_path / "ckpt", keep_last=2)
    stopped.learn(10**6, callback=[StopTrainingOnMaxIterations(2), checkpoints])
    assert stopped.n_iterations == 2
    stopped.save(tmp_path / "stopped.zip")
    for path in (tmp_path / "stopped.zip", list_checkpoints(tmp_path / "ckpt")[-1]):
        resumed = MAML.load(path, env=small_env())
        resumed.learn(10**6, callback=StopTrainingOnMaxIterations(2), reset_num_timesteps=False)
        assert resumed.n_iterations == 4
        assert th.equal(_params(resumed), _params(straight)), path.name
        assert len(resumed.sampler_history) == len(straight.sampler_history)
    # A checkpoint taken mid-run (after iteration 1) resumes exactly too.
    mid = MAML.load(list_checkpoints(tmp_path / "ckpt")[0], env=small_env())
    assert mid.n_iterations == 1
    mid.learn(10**6, callback=StopTrainingOnMaxIterations(3), reset_num_timesteps=False)
    assert th.equal(_params(mid), _params(straight))


def test_a_cancelled_iteration_leaves_no_trace_in_the_rngs_or_the_sampler():
    model = MAML("MlpPolicy", small_env(), sampler=MetaADR(n_particles=2, rollout_length=2), meta_batch_size=4, seed=0)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(1))
    rng_state = model.rng.generator.get_state().clone()
    svpg_states = model.sampler.svpg.states.copy()
    model.learn(10**6, callback=lambda _locals, _globals: False, reset_num_timesteps=False)
    assert model.n_iterations == 1 and len(model.sampler_history) == 1
    assert th.equal(model.rng.generator.get_state(), rng_state)
    np.testing.assert_array_equal(model.sampler.svpg.states, svpg_states)


def test_checkpoints_keep_the_last_n_at_iteration_boundaries(tmp_path):
    model = MAML("MlpPolicy", small_env(horizon=3), meta_batch_size=2, fast_batch_size=2, seed=0)
    model.learn(10**6, callback=[StopTrainingOnMaxIterations(5), MetaCheckpointCallback(2, tmp_path, keep_last=1)])
    assert [p.name for p in list_checkpoints(tmp_path)] == ["maml_4_iterations.zip"]
    assert MAML.load(tmp_path / "maml_4_iterations.zip").n_iterations == 4
    assert not list(tmp_path.glob("*.tmp*"))
    with pytest.raises(ValueError, match="save_freq"):
        MetaCheckpointCallback(0, tmp_path)


class BarSpy(MetaProgressBarCallback):
    def _on_training_end(self):  # SB3's callback hook, extended as SB3's own callbacks do
        super()._on_training_end()
        self.final = (self.pbar.n, self.pbar.total, self.pbar.desc)


@pytest.mark.parametrize("total_timesteps", [50, 10**6])
def test_progress_bar_ends_at_100_percent_and_shows_the_iteration(total_timesteps):
    # Episodes end early at the goal, so iterations collect fewer steps than the budget assumes (or overshoot it).
    model = MAML("MlpPolicy", small_env(horizon=10), meta_batch_size=2, fast_batch_size=2, seed=0)
    bar = BarSpy()
    model.learn(total_timesteps, callback=[StopTrainingOnMaxIterations(3), bar])
    n, total, desc = bar.final
    assert n == total == total_timesteps
    assert f"iteration {model.n_iterations}" in desc and "post-adaptation" in desc


def test_iteration_printer_prints_one_line_every_k_iterations(capsys):
    model = MAML("MlpPolicy", small_env(horizon=3), meta_batch_size=2, fast_batch_size=2, seed=0)
    model.learn(10**6, callback=[StopTrainingOnMaxIterations(5), IterationPrinter(print_freq=2, max_iterations=5)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[1] for line in lines] == ["2/5", "4/5", "5/5"]
    assert all("post-adaptation" in line and "s/iteration" in line for line in lines)


def test_load_without_env_rebuilds_the_registered_env(tmp_path):
    trained = MAML("MlpPolicy", gym.make("sb3_meta/Navigation2D-v0", max_episode_steps=7), meta_batch_size=2, seed=0)
    trained.save(tmp_path / "nav.zip")
    loaded = MAML.load(tmp_path / "nav.zip")
    assert loaded.env is not None and loaded.collection_env.horizon == 7
    assert loaded.adapt([0.3, -0.2], n_episodes=2).predict(np.zeros(2, dtype=np.float32))[0].shape == (2,)

    small = MAML("MlpPolicy", small_env(), seed=0)
    small.save(tmp_path / "instance.zip")
    with pytest.warns(UserWarning, match="pass `env=`"):
        assert MAML.load(tmp_path / "instance.zip").env is None


def test_tensorboard_missing_fails_at_construction_naming_the_extra(tmp_path, monkeypatch):
    monkeypatch.setattr(sb3_logger, "SummaryWriter", None)
    with pytest.raises(ValueError, match=r"sb3-meta\[tensorboard\]"):
        MAML("MlpPolicy", small_env(), tensorboard_log=str(tmp_path))


def test_learning_curves_from_the_eval_callback_and_its_file(tmp_path):
    model = MAML("MlpPolicy", small_env(horizon=3), meta_batch_size=2, fast_batch_size=2, seed=0)
    callback = MetaEvalCallback(small_env(horizon=3), task_grid(-0.5, 0.5, 0.5), eval_freq=1, n_episodes=2, log_path=tmp_path)
    model.learn(10**6, callback=[StopTrainingOnMaxIterations(2), callback])
    figure = plot_task_learning_curves(callback)
    assert len(figure.axes[0].lines) == 9 and len(figure.axes[0].lines[0].get_xdata()) == len(callback.timesteps) >= 2
    figure = plot_task_learning_curves(tmp_path / "evaluations.npz", value="pre")
    assert figure.axes[0].get_ylabel() == "pre-adaptation return"
    with pytest.raises(ValueError, match="no evaluations"):
        plot_task_learning_curves(MetaEvalCallback(small_env(), task_grid(0, 0.5, 0.5)))
