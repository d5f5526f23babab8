"""Parallel sampling: the same episodes for any worker count, clear errors from dead or failing workers, no leftovers."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_meta import MAML
from sb3_meta.envs import SequentialTaskVecEnv, SubprocTaskVecEnv, WorkerError, make_task_vec_env
from sb3_meta.envs.vec_env_choice import PARALLEL_MIN_STEP_S
from tests.vec_env_helpers import RAISE_AT, PointTaskEnv, python_process

HORIZON = 10


def _rollout(vec_env, tasks: np.ndarray, seed: int = 3) -> list[np.ndarray]:
    actions = np.random.default_rng(1).uniform(-1, 1, size=(HORIZON, len(tasks), 1))
    out = [vec_env.reset(tasks, seed=seed)]
    for action in actions:
        out.extend(vec_env.step(action))
    return out


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] == "Z"  # a zombie has exited, only its entry remains
    except FileNotFoundError:
        return True


def _descendants(pid: int) -> set[int]:
    found: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = {int(c) for c in (task / "children").read_text().split()}
        except FileNotFoundError:
            continue
        for child in children:
            found |= {child, *_descendants(child)}
    return found


def _wait_until(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def test_same_trajectories_for_any_worker_count():
    env = PointTaskEnv(max_episode_steps=HORIZON)
    tasks = np.linspace(-0.9, 0.9, 7)[:, None]
    expected = _rollout(SequentialTaskVecEnv(env, HORIZON), tasks)
    assert expected[3].any()  # some episodes end early, so the ended-sub-env rule is exercised too
    for n_workers in (1, 2, 3):
        vec_env = SubprocTaskVecEnv(env, HORIZON, n_workers=n_workers)
        try:
            got = _rollout(vec_env, tasks)
            assert len(vec_env.worker_pids) == n_workers
        finally:
            vec_env.close()
        for a, b in zip(expected, got):
            np.testing.assert_array_equal(a, b)


def test_close_twice_and_restart_after_close():
    env = PointTaskEnv(max_episode_steps=HORIZON)
    tasks = np.array([[0.5], [-0.5], [0.1]])
    vec_env = SubprocTaskVecEnv(env, HORIZON, n_workers=2)
    first = _rollout(vec_env, tasks)
    pids = vec_env.worker_pids
    vec_env.close()
    vec_env.close()
    assert vec_env.worker_pids == [] and all(_wait_until(lambda p=p: _gone(p)) for p in pids)
    again = _rollout(vec_env, tasks)
    vec_env.close()
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)


def test_close_after_a_receive_cut_short_ends_and_leaves_no_process():
    # Ctrl-C during recv() leaves the rest of the answer in the pipe; a recv() in close() would then read its
    # middle as a length header and wait forever.
    vec_env = SubprocTaskVecEnv(PointTaskEnv(max_episode_steps=HORIZON), HORIZON, n_workers=2)
    vec_env.reset(np.array([[0.5], [-0.5]]), seed=0)
    # internals are the point: a request sent to one worker and its answer half read, as Ctrl-C leaves them
    worker = vec_env._active[0]
    vec_env._send(worker, "step", np.zeros((1, 1)))
    assert worker.conn.poll(10)
    # The 4-byte length header and the pickle's first 3 bytes: the next 4 (the low bytes of the pickle's frame
    # length) read as a header announce hundreds of megabytes.
    assert len(os.read(worker.conn.fileno(), 7)) == 7
    pids = vec_env.worker_pids
    errors: list[BaseException] = []

    def close() -> None:
        try:
            vec_env.close()
        except BaseException as error:
            errors.append(error)

    closer = threading.Thread(target=close, daemon=True)
    closer.start()
    closer.join(timeout=20)
    assert not closer.is_alive() and not errors
    assert vec_env.worker_pids == [] and all(_wait_until(lambda p=p: _gone(p)) for p in pids)


def test_worker_that_raises_gives_its_traceback():
    vec_env = SubprocTaskVecEnv(PointTaskEnv(max_episode_steps=HORIZON), HORIZON, n_workers=2)
    vec_env.reset(np.array([[0.0], [RAISE_AT]]), seed=0)
    pids = vec_env.worker_pids
    with pytest.raises(WorkerError, match="Worker 1 of 2") as error:
        vec_env.step(np.zeros((2, 1)))
    assert "Traceback" in str(error.value) and "PointTaskEnv was asked to fail" in str(error.value)
    assert vec_env.worker_pids == [] and all(_wait_until(lambda p=p: _gone(p)) for p in pids)
    vec_env.close()


class _KillWorker(BaseCallback):
    def __init__(self, at_step: int):
        super().__init__()
        self.at_step = at_step
        self.killed_at: float | None = None
        self.pids: list[int] = []

    def _on_step(self) -> bool:
        if self.n_calls == self.at_step:
            self.pids = self.model.collection_env.worker_pids
            os.kill(self.pids[0], signal.SIGKILL)
            self.killed_at = time.monotonic()
        return True


def test_killed_worker_gives_clear_error_and_learn_leaves_no_process():
    model = MAML("MlpPolicy", PointTaskEnv(max_episode_steps=HORIZON), meta_batch_size=2, fast_batch_size=2, n_workers=2)
    callback = _KillWorker(at_step=3)
    with pytest.raises(WorkerError, match="killed by SIGKILL"):
        model.learn(10_000, callback=callback)
    assert time.monotonic() - callback.killed_at < 10.0
    assert mp.active_children() == []
    assert all(_wait_until(lambda p=p: _gone(p)) for p in callback.pids)


def _learn(n_workers: int) -> tuple[dict[str, th.Tensor], list[int]]:
    env = PointTaskEnv(max_episode_steps=HORIZON, end_distance=0.0)  # full-length episodes: exactly 2 iterations
    model = MAML("MlpPolicy", env, meta_batch_size=3, fast_batch_size=2, n_workers=n_workers, seed=0, device="cpu")
    pids: list[int] = []

    class RecordPids(BaseCallback):
        def _on_step(self) -> bool:
            if self.n_calls == 1:
                pids.extend(getattr(self.model.collection_env, "worker_pids", []))
            return True

    model.learn(2 * 3 * 2 * HORIZON * 2, callback=RecordPids())
    assert model.n_iterations == 2
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}, pids


def test_maml_same_parameters_with_one_and_two_workers_and_no_process_left(deterministic_torch):
    sequential, _ = _learn(1)
    parallel, pids = _learn(2)
    assert pids
    for name, value in sequential.items():
        th.testing.assert_close(value, parallel[name], rtol=0, atol=0, msg=name)
    assert mp.active_children() == []
    assert all(_wait_until(lambda p=p: _gone(p)) for p in pids)


_CTRL_C_SCRIPT = """
import signal
import sys
from stable_baselines3.common.callbacks import BaseCallback
from sb3_meta import MAML
from tests.vec_env_helpers import PointTaskEnv

class Ready(BaseCallback):
    def _on_step(self):
        if self.n_calls == 1:
            print("READY", flush=True)
        return True

if __name__ == "__main__":
    # A shell's background job (`cmd &`) inherits SIGINT ignored, and Python then installs no handler: set it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    env = PointTaskEnv(max_episode_steps=100, step_sleep=0.002)
    MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=2, n_workers=2).learn(10**9, callback=Ready())
"""


def test_ctrl_c_during_learn_leaves_no_process(tmp_path):
    script = tmp_path / "learn_forever.py"
    script.write_text(_CTRL_C_SCRIPT)
    with python_process(str(script)) as process:
        assert process.stdout.readline().strip() == "READY", process.stderr.read()
        children = _descendants(process.pid)
        assert len(children) >= 2  # the two workers (and the fork server they come from)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=20)
    assert "KeyboardInterrupt" in stderr
    assert all(_wait_until(lambda p=p: _gone(p)) for p in children), children


def test_default_choice_of_collection_env():
    cheap = gym.wrappers.TimeLimit(PointTaskEnv(), max_episode_steps=HORIZON)
    assert isinstance(make_task_vec_env(cheap), SequentialTaskVecEnv)  # a pure-Python step costs microseconds
    slow = PointTaskEnv(max_episode_steps=HORIZON, step_sleep=2 * PARALLEL_MIN_STEP_S)
    chosen = make_task_vec_env(slow)
    expected = SubprocTaskVecEnv if len(os.sched_getaffinity(0)) > 1 else SequentialTaskVecEnv
    assert isinstance(chosen, expected)
    assert isinstance(make_task_vec_env(slow, n_workers=1), SequentialTaskVecEnv)
    explicit = make_task_vec_env(cheap, n_workers=3, vec_env_kwargs={"start_method": "spawn"})
    assert isinstance(explicit, SubprocTaskVecEnv) and explicit.n_workers == 3 and explicit.start_method == "spawn"
    built = make_task_vec_env(cheap, n_workers=2, vec_env_cls=SubprocTaskVecEnv)
    assert isinstance(built, SubprocTaskVecEnv) and built.n_workers == 2


@pytest.mark.parametrize(
    "kwargs, message",
    [({"n_workers": 0}, "n_workers"), ({"start_method": "telepathy"}, "start_method"), ({"timeout": 0}, "timeout")],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SubprocTaskVecEnv(PointTaskEnv(), HORIZON, **kwargs)


def test_unpicklable_env():
    env = PointTaskEnv()
    env.lock = threading.Lock()
    with pytest.raises(ValueError, match="Cannot pickle"):
        SubprocTaskVecEnv(env, HORIZON)
