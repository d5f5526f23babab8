"""Reptile's inner learners in worker processes (n_workers > 1): the same bits as in the model's process, no process
left behind after learn, an evaluation, an error or Ctrl-C, and nothing of the pool in a saved model."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_zip_file

import sb3_meta
from sb3_meta import MetaADR, Reptile, StopTrainingOnMaxIterations, evaluate_adaptation
from sb3_meta.reptile import InnerLearnerError

INNER = {"n_steps": 20, "batch_size": 20, "n_epochs": 2}


def _env():
    return sb3_meta.envs.Navigation2DEnv(max_episode_steps=10)


def _model(n_workers: int, env=None, **kwargs) -> Reptile:
    settings = {"inner_kwargs": INNER, "n_inner_updates": 2, "meta_batch_size": 3, "n_episodes": 4, "seed": 0, "threads": 1}
    return Reptile("MlpPolicy", env or _env(), n_workers=n_workers, **{**settings, **kwargs})


def _params(model: Reptile) -> dict[str, th.Tensor]:
    return {name: value.detach().clone() for name, value in model.policy.named_parameters()}


def _learn(model: Reptile, iterations: int, *callbacks: BaseCallback, reset: bool = True) -> Reptile:
    return model.learn(10**7, callback=[StopTrainingOnMaxIterations(iterations), *callbacks], reset_num_timesteps=reset)


def _workers_alive() -> list[multiprocessing.process.BaseProcess]:
    return [process for process in multiprocessing.active_children() if process.name.startswith("Reptile-inner-learner")]


def _assert_equal(first: Reptile, second: Reptile) -> None:
    assert first.num_timesteps == second.num_timesteps
    for name, value in _params(first).items():
        assert th.equal(value, _params(second)[name]), name


class WorkerPids(BaseCallback):
    """The worker processes' ids at each rollout end."""

    def __init__(self) -> None:
        super().__init__()
        self.pids: list[list[int]] = []

    def _on_rollout_end(self) -> None:
        pool = self.model._inner_pool
        self.pids.append(pool.worker_pids if pool is not None else [])

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("inner", ["ppo", "a2c"])
def test_workers_give_the_same_parameters_as_the_model_process(inner):
    kwargs = {"inner_algorithm": inner, "inner_kwargs": INNER if inner == "ppo" else {"n_steps": 20}}
    pids = WorkerPids()
    parallel = _learn(_model(2, **kwargs), 2, pids)
    _assert_equal(_learn(_model(1, **kwargs), 2), parallel)
    # two workers for three tasks, the same two at both iterations; none once learn has returned
    assert len(pids.pids[0]) == 2 and pids.pids[0] == pids.pids[1] and os.getpid() not in pids.pids[0]
    assert parallel._inner_pool is None and not _workers_alive()


def test_an_evaluation_with_workers_equals_one_without():
    tasks = np.array([[0.2, -0.1], [-0.3, 0.3], [0.4, 0.4]])
    results = [
        evaluate_adaptation(_learn(_model(n_workers), 1), _env(), tasks, n_episodes=3, n_steps=1, seed=0)
        for n_workers in (1, 2)
    ]
    assert np.array_equal(results[0].post_mean, results[1].post_mean)
    assert not _workers_alive()  # an evaluation outside learn leaves no worker behind


class SaveAtRolloutEnd(BaseCallback):
    """Save the model once, at the first rollout end (the workers are running then)."""

    def __init__(self, path) -> None:
        super().__init__()
        self.path = path

    def _on_rollout_end(self) -> None:
        if not self.path.exists():
            assert self.model._inner_pool.worker_pids
            self.model.save(self.path)

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("sampler", [None, "meta-adr"])
def test_save_load_continue_with_workers_equals_an_uninterrupted_run(tmp_path, sampler):
    def make(n_workers: int) -> Reptile:
        return _model(n_workers, sampler=MetaADR(n_particles=2, rollout_length=1) if sampler else None)

    straight = _learn(make(1), 4)
    stopped = _learn(make(2), 2, SaveAtRolloutEnd(tmp_path / "during.zip"))
    stopped.save(tmp_path / "reptile.zip")
    data, _, _ = load_from_zip_file(tmp_path / "during.zip")
    assert not {"_inner", "_inner_spec", "_inner_pool", "_learning"} & set(data)
    resumed = Reptile.load(tmp_path / "reptile.zip", env=_env(), n_workers=2)
    _assert_equal(straight, _learn(resumed, 2, reset=False))
    assert not _workers_alive()


class FailsInWorkers(sb3_meta.envs.Navigation2DEnv):
    """Navigation2D whose copies raise at their first step in any process but the one that made the original."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.home = os.getpid()

    def step(self, action):
        if os.getpid() != self.home:
            raise RuntimeError("this env steps only in the process that made it")
        return super().step(action)


def test_a_worker_error_reaches_the_user_with_its_traceback():
    model = _model(2, env=FailsInWorkers(max_episode_steps=10))
    with pytest.raises(InnerLearnerError, match="raised while adapting to task") as error:
        _learn(model, 1)
    assert "RuntimeError: this env steps only in the process that made it" in str(error.value)
    assert model._inner_pool is None and not _workers_alive()
    assert _learn(_model(1, env=FailsInWorkers(max_episode_steps=10)), 1).n_iterations == 1  # in-process it steps


def _during_adaptation(model: Reptile, action, started: threading.Event) -> None:
    """Once the workers are adapting, call ``action`` with their process ids (from a thread)."""
    started.wait()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        pool = model._inner_pool
        if pool is not None and len(pool.worker_pids) == 2:
            time.sleep(0.3)  # into the adaptation: each task takes seconds
            action(pool.worker_pids)
            return
        time.sleep(0.01)


class Started(BaseCallback):
    def __init__(self, event: threading.Event) -> None:
        super().__init__()
        self.event = event

    def _on_training_start(self) -> None:
        self.event.set()

    def _on_step(self) -> bool:
        return True


def _slow_model() -> Reptile:
    return _model(2, inner_kwargs={"n_steps": 500, "batch_size": 50, "n_epochs": 10}, n_inner_updates=4, meta_batch_size=4)


@pytest.mark.parametrize("how", ["ctrl-c", "worker killed"])
def test_ctrl_c_or_a_dead_worker_during_adaptation_leaves_no_process(how):
    model, started, pids = _slow_model(), threading.Event(), []

    def interrupt(worker_pids: list[int]) -> None:
        pids.extend(worker_pids)
        # SIGINT to this process alone: the terminal's Ctrl-C reaches the workers too, which ignore it
        os.kill(os.getpid() if how == "ctrl-c" else worker_pids[0], signal.SIGINT if how == "ctrl-c" else signal.SIGKILL)

    thread = threading.Thread(target=_during_adaptation, args=(model, interrupt, started), daemon=True)
    thread.start()
    expected = KeyboardInterrupt if how == "ctrl-c" else InnerLearnerError
    with pytest.raises(expected) as error:
        _learn(model, 50, Started(started))
    thread.join()
    assert len(pids) == 2 and model._inner_pool is None and not _workers_alive()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    if how == "worker killed":
        assert f"(pid {pids[0]}) was killed by SIGKILL" in str(error.value)
