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
import os
import signal
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any, NoReturn

import cloudpickle
import gymnasium as gym
import numpy as np

from sb3_meta.envs.task_space import check_tasks, get_task_env
from sb3_meta.envs.vec_task_env import TaskVecEnv, make_in_process_vec_env, sub_env_seeds
from sb3_meta.utils.checks import check_count, check_finite_number
from sb3_meta.utils.system import available_cores

# How often a waiting main process re-checks that its workers are alive (a dead worker's sentinel usually
# wakes it at once; this bounds the delay when it does not).
_POLL_S = 0.5
# How long close() lets a worker finish its current step and exit before terminating it.
_CLOSE_TIMEOUT_S = 5.0
# How long close() waits for more of a busy worker's answer before it counts the answer as complete.
_DRAIN_QUIET_S = 0.05


class WorkerError(RuntimeError):
    """A worker process of a :class:`SubprocTaskVecEnv` died or raised; the env has closed all its workers."""


def _worker(conn: Connection, env_bytes: bytes, horizon: int) -> None:
    """Serve ``reset``/``step``/``close`` requests for one slice of sub-envs until told to close."""
    # Ctrl-C goes to the whole foreground process group; only the main process should react (and close us).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    vec_env: TaskVecEnv | None = None
    try:
        vec_env = make_in_process_vec_env(cloudpickle.loads(env_bytes), horizon)
        while True:
            command, data = conn.recv()
            if command == "step":
                conn.send(("ok", vec_env.step(data)))
            elif command == "reset":
                tasks, seed = data
                conn.send(("ok", vec_env.reset(tasks, seed=seed)))
            elif command == "successes":
                conn.send(("ok", vec_env.episode_successes()))
            else:  # "close"
                break
    except (EOFError, BrokenPipeError):
        pass  # the main process is gone or closed the pipe: nothing to report to
    except Exception:
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
    finally:
        if vec_env is not None:
            vec_env.close()
        conn.close()


def _drain(conn: Connection, deadline: float) -> None:
    """
    Read and drop what a worker sends until it has been quiet for ``_DRAIN_QUIET_S`` (or ``deadline`` passes).

    Raw reads, not ``recv()``: after Ctrl-C interrupted a ``recv()`` halfway, the pipe holds the rest of a message
    and ``recv()`` would read it as a length header and wait forever for bytes that never come.
    """
    while conn.poll(min(_DRAIN_QUIET_S, max(0.0, deadline - time.monotonic()))):
        if not os.read(conn.fileno(), 1 << 16):
            return  # the worker closed its end


@dataclass(eq=False)
class _Worker:
    process: BaseProcess
    conn: Connection
    busy: bool = False  # a request was sent and its answer not read yet
    sub_envs: slice = field(default_factory=lambda: slice(0, 0))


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
            start_method = "forkserver" if "forkserver" in methods else "spawn"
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
        self._context = mp.get_context(start_method)
        if start_method == "forkserver":
            # Python <= 3.12 never preloads "__main__" into the fork server, so without this every worker would
            # import torch, SB3 and the env anew (seconds each); with it, a worker forks in milliseconds. The
            # list only counts when this process starts its fork server, i.e. on first use.
            self._context.set_forkserver_preload(["__main__", __name__, type(env.unwrapped).__module__])  # type: ignore[attr-defined]
        self._workers: list[_Worker] = []
        self._active: list[_Worker] = []
        self._n = 0

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (empty before the first ``reset()`` and after ``close()``)."""
        return [worker.process.pid for worker in self._workers if worker.process.pid is not None]

    def _start_workers(self, count: int) -> None:
        while len(self._workers) < count:
            conn, child_conn = self._context.Pipe()
            process = self._context.Process(  # type: ignore[attr-defined]
                target=_worker,
                args=(child_conn, self._env_bytes, self.horizon),
                daemon=True,  # multiprocessing ends daemons at interpreter exit, should close() never run
                name=f"SubprocTaskVecEnv-worker-{len(self._workers)}",
            )
            process.start()
            child_conn.close()
            self._workers.append(_Worker(process, conn))

    def reset(self, tasks: np.ndarray, seed: int | Sequence[int] | None = None) -> np.ndarray:
        tasks = check_tasks(tasks, self.task_space)
        self._n = len(tasks)
        n_used = min(self.n_workers, self._n)
        self._start_workers(n_used)
        self._active = self._workers[:n_used]
        seeds = sub_env_seeds(seed, self._n)
        for index, worker in enumerate(self._active):
            worker.sub_envs = slice(index, None, n_used)
            worker_seeds = None if seed is None else seeds[worker.sub_envs]
            self._send(worker, "reset", (tasks[worker.sub_envs], worker_seeds))
        return self._assemble(self._gather("reset"))

    def _assemble(self, parts: list[np.ndarray]) -> np.ndarray:
        """:return: the workers' arrays, one per worker, put back in sub-env order"""
        out = np.empty((self._n, *parts[0].shape[1:]), dtype=parts[0].dtype)
        for worker, part in zip(self._active, parts):
            out[worker.sub_envs] = part
        return out

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        actions = np.asarray(actions)
        if not self._active:
            raise ValueError("step() was called before reset(tasks); reset the env first.")
        if len(actions) != self._n:
            raise ValueError(f"Got actions for {len(actions)} sub-envs; this env was reset with {self._n} tasks.")
        for worker in self._active:
            self._send(worker, "step", actions[worker.sub_envs])
        results = self._gather("step")
        obs, rewards, terminated, truncated = (self._assemble(list(parts)) for parts in zip(*results))
        return obs, rewards, terminated, truncated

    def episode_successes(self) -> np.ndarray | None:
        """:return: the workers' :meth:`~sb3_meta.envs.vec_task_env.TaskVecEnv.episode_successes` in sub-env order (one
        message per worker), ``None`` where a worker's sub-envs report no success"""
        if not self._active:
            return None
        for worker in self._active:
            self._send(worker, "successes", None)
        parts = self._gather("successes")
        return None if any(part is None for part in parts) else self._assemble(parts)

    def _send(self, worker: _Worker, command: str, data: Any) -> None:
        worker.busy = True  # before sending: a send cut short by Ctrl-C also leaves bytes to drain in close()
        try:
            worker.conn.send((command, data))
        except (BrokenPipeError, OSError):
            self._fail(worker, command, None)

    def _gather(self, command: str) -> list[Any]:
        """:return: the active workers' answers, in sub-env order; raises :class:`WorkerError` if one fails"""
        pending = {worker.conn: worker for worker in self._active}
        answers: dict[int, Any] = {}
        started = time.monotonic()
        while pending:
            waiting_for: list[Any] = [*pending, *(worker.process.sentinel for worker in pending.values())]
            ready = set(wait(waiting_for, timeout=_POLL_S))
            for conn, worker in list(pending.items()):
                # A worker that died has a ready sentinel; read its pipe first in case it answered before.
                if conn not in ready and (worker.process.sentinel not in ready and worker.process.is_alive()):
                    continue
                if not conn.poll():
                    self._fail(worker, command, None)
                try:
                    status, payload = conn.recv()
                except (EOFError, OSError):
                    self._fail(worker, command, None)
                worker.busy = False
                if status == "error":
                    self._fail(worker, command, payload)
                answers[id(worker)] = payload
                del pending[conn]
            if pending and self.timeout is not None and time.monotonic() - started > self.timeout:
                self._fail(next(iter(pending.values())), command, None, timed_out=True)
        return [answers[id(worker)] for worker in self._active]

    def _fail(self, worker: _Worker, command: str, worker_traceback: str | None, timed_out: bool = False) -> NoReturn:
        index = self._workers.index(worker)
        where = (
            f"Worker {index} of {len(self._workers)} (pid {worker.process.pid}, sub-envs "
            f"{worker.sub_envs.start}, {worker.sub_envs.start + (worker.sub_envs.step or 1)}, ...)"
        )
        if worker_traceback is not None:
            message = f"{where} raised during {command}:\n{worker_traceback}"
        elif timed_out:
            message = f"{where} did not answer {command} within timeout={self.timeout} s."
        else:
            worker.process.join(timeout=1.0)
            code = worker.process.exitcode
            if code is not None and code < 0:
                message = (
                    f"{where} was killed by {signal.Signals(-code).name} during {command}. Something outside the env "
                    "stopped it (e.g. the out-of-memory killer or a kill command)."
                )
            else:
                message = (
                    f"{where} exited with code {code} during {command}, without an answer; its traceback, if any, is "
                    "on stderr. A script that starts workers must guard its top level with "
                    '`if __name__ == "__main__":` (workers import the main module).'
                )
        self.close()
        raise WorkerError(message + " All workers are closed; the next reset() starts new ones.")

    def close(self) -> None:
        workers, self._workers, self._active = self._workers, [], []
        deadline = time.monotonic() + _CLOSE_TIMEOUT_S
        for worker in workers:
            try:
                # An unread answer can block the worker in send(); drop it so the worker can see "close".
                if worker.busy and worker.process.is_alive():
                    _drain(worker.conn, deadline)
                worker.conn.send(("close", None))
            except (EOFError, BrokenPipeError, OSError):
                pass
        for worker in workers:
            worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(timeout=1.0)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
