"""Parallel sampling: the sub-envs of a :class:`~sb3_meta.envs.vec_task_env.TaskVecEnv` spread over worker processes.

Each worker holds every ``n_workers``-th sub-env (copies of the env, stepped in batches where the env can, see
:func:`~sb3_meta.envs.vec_task_env.make_in_process_vec_env`): interleaved rather than contiguous, so that each
worker holds episodes of every task and early-ending episodes leave the workers about equally busy. It answers
one message per vectorised step: the main process sends each worker its slice of the actions and receives the
slice's observations, rewards and end flags. The policy forward stays in the main process, batched over all
sub-envs.

Workers are built from a cloudpickle copy of the env, as SB3's ``SubprocVecEnv`` builds them from pickled env
factories. Pickling keeps every wrapper the user added (re-making the env from its spec would drop them) and
works for unregistered envs; gymnasium's MuJoCo envs pickle their constructor arguments (``EzPickle``), so a
copy is a few hundred bytes. Sub-env ``i`` is always reset with ``seed + i``, whichever worker holds it, so a
seeded run gives the same episodes for any number of workers.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np

from sb3_meta.envs.task_space import check_tasks, get_task_env
from sb3_meta.envs.vec_task_env import TaskVecEnv, make_in_process_vec_env, sub_env_seeds
from sb3_meta.utils.checks import check_count, check_finite_number
from sb3_meta.utils.system import available_cores
from sb3_meta.utils.worker_processes import (
    EXIT_HINT,
    Worker,
    WorkerEnd,
    WorkerFailure,
    WorkerProcesses,
    default_start_method,
)


class WorkerError(RuntimeError):
    """A worker process of a :class:`SubprocTaskVecEnv` died or raised; the env has closed all its workers."""


def _worker(conn: Connection, env_bytes: bytes, horizon: int) -> None:
    """Serve ``reset``/``step``/``successes`` requests for one slice of sub-envs until told to close."""
    with WorkerEnd(conn) as requests:
        vec_env = make_in_process_vec_env(cloudpickle.loads(env_bytes), horizon)
        try:
            for command, data in requests:
                if command == "step":
                    requests.answer(vec_env.step(data))
                elif command == "reset":
                    tasks, seed = data
                    requests.answer(vec_env.reset(tasks, seed=seed))
                else:  # "successes"
                    requests.answer(vec_env.episode_successes())
        finally:
            vec_env.close()


class SubprocTaskVecEnv(TaskVecEnv):
    """
    Sub-envs stepped in ``n_workers`` processes, several per process (every ``n_workers``-th sub-env).

    Workers start at the first ``reset()`` and stop at ``close()``; the next ``reset()`` starts them again.
    A worker that dies or raises makes the waiting call raise :class:`WorkerError` (with the worker's traceback
    when it raised) after closing the other workers; it never hangs. Workers ignore SIGINT: Ctrl-C interrupts
    the main process, whose ``close()`` (MAML calls it when ``learn`` ends) stops them.

    :param env: the task env to copy into each worker (its wrappers included); it must be picklable by cloudpickle
    :param horizon: maximum episode length
    :param n_workers: worker processes (``None``: one per available core); at most one per sub-env is started
    :param start_method: multiprocessing start method (``None``: ``"forkserver"`` where available, else
        ``"spawn"``; ``"fork"`` is unsafe once torch has started its threads)
    :param timeout: seconds to wait for a worker's answer before failing (``None``: wait as long as it lives)
    """

    def __init__(
        self,
        env: gym.Env,
        horizon: int,
        n_workers: int | None = None,
        start_method: str | None = None,
        timeout: float | None = None,
    ) -> None:
        if n_workers is None:
            n_workers = available_cores()
        else:
            n_workers = check_count("n_workers", n_workers, owner=type(self).__name__, why="or None for one per core")
        methods = mp.get_all_start_methods()
        if start_method is None:
            start_method = default_start_method()
        if start_method not in methods:
            raise ValueError(f"start_method={start_method!r} is not available here; use one of {methods}.")
        if timeout is not None:
            check_finite_number("timeout", timeout, above=0, owner=type(self).__name__, why="seconds, or None to wait")
        try:
            self._env_bytes = cloudpickle.dumps(env)
        except Exception as error:
            raise ValueError(
                f"Cannot pickle {env!r} to send it to worker processes ({error!r}); make the env picklable "
                "(e.g. gymnasium.utils.EzPickle) or collect in-process with n_workers=1."
            ) from None
        self.observation_space = env.observation_space  # type: ignore[assignment]
        self.action_space = env.action_space  # type: ignore[assignment]
        self.task_space = get_task_env(env).task_space
        self.horizon = horizon
        self.n_workers = n_workers
        self.start_method = start_method
        self.timeout = timeout
        self._processes = WorkerProcesses(
            _worker,
            name="SubprocTaskVecEnv-worker",
            start_method=start_method,
            preload=[type(env.unwrapped).__module__],
            error=self._error,
            finish_busy=True,  # a step takes milliseconds: let the worker finish it and close its env
        )
        self._n = 0

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (empty before the first ``reset()`` and after ``close()``)."""
        return self._processes.pids

    @property
    def _active(self) -> list[Worker]:
        """The workers holding the sub-envs of the last ``reset()``: none once the workers are closed."""
        return self._processes.workers[: min(self.n_workers, self._n)]

    def _sub_envs(self, index: int) -> slice:
        """:return: the sub-envs of active worker ``index``"""
        return slice(index, None, len(self._active))

    def reset(self, tasks: np.ndarray, seed: int | Sequence[int] | None = None) -> np.ndarray:
        tasks = check_tasks(tasks, self.task_space)
        self._n = len(tasks)
        self._processes.start(min(self.n_workers, self._n), (self._env_bytes, self.horizon))
        seeds = sub_env_seeds(seed, self._n)
        for index, worker in enumerate(self._active):
            sub_envs = self._sub_envs(index)
            self._send(worker, "reset", (tasks[sub_envs], None if seed is None else seeds[sub_envs]))
        return self._assemble(self._processes.receive_all(self._active, self.timeout))

    def _assemble(self, parts: list[np.ndarray]) -> np.ndarray:
        """:return: the workers' arrays, one per worker, put back in sub-env order"""
        out = np.empty((self._n, *parts[0].shape[1:]), dtype=parts[0].dtype)
        for index, part in enumerate(parts):
            out[self._sub_envs(index)] = part
        return out

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        actions = np.asarray(actions)
        if not self._active:
            raise ValueError("step() was called before reset(tasks); reset the env first.")
        if len(actions) != self._n:
            raise ValueError(f"Got actions for {len(actions)} sub-envs; this env was reset with {self._n} tasks.")
        for index, worker in enumerate(self._active):
            self._send(worker, "step", actions[self._sub_envs(index)])
        results = self._processes.receive_all(self._active, self.timeout)
        obs, rewards, terminated, truncated = (self._assemble(list(parts)) for parts in zip(*results))
        return obs, rewards, terminated, truncated

    def episode_successes(self) -> np.ndarray | None:
        """:return: the workers' :meth:`~sb3_meta.envs.vec_task_env.TaskVecEnv.episode_successes` in sub-env order (one
        message per worker), ``None`` where a worker's sub-envs report no success"""
        if not self._active:
            return None
        for worker in self._active:
            self._send(worker, "successes", None)
        parts = self._processes.receive_all(self._active, self.timeout)
        return None if any(part is None for part in parts) else self._assemble(parts)

    def _send(self, worker: Worker, command: str, data: Any) -> None:
        self._processes.send(worker, (command, data))

    def _error(self, failure: WorkerFailure) -> WorkerError:
        command, _ = failure.request
        sub_envs = self._sub_envs(failure.index)
        where = (
            f"Worker {failure.index} of {failure.count} (pid {failure.pid}, sub-envs "
            f"{sub_envs.start}, {sub_envs.start + sub_envs.step}, ...)"
        )
        if failure.report is not None:
            message = f"{where} raised during {command}:\n{failure.report}"
        elif failure.timed_out:
            message = f"{where} did not answer {command} within timeout={self.timeout} s."
        elif failure.killed_by is not None:
            message = (
                f"{where} was killed by {failure.killed_by} during {command}. Something outside the env stopped it "
                "(e.g. the out-of-memory killer or a kill command)."
            )
        else:
            message = f"{where} exited with code {failure.exitcode} during {command}, without an answer; {EXIT_HINT}"
        return WorkerError(message + " All workers are closed; the next reset() starts new ones.")

    def close(self) -> None:
        self._processes.close()
