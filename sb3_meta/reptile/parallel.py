"""Reptile's inner learners in worker processes: the tasks of a meta-batch adapted side by side.

Each worker builds one inner learner when it starts (:meth:`~sb3_meta.reptile.inner_learner.InnerLearnerSpec.build`,
from a cloudpickle copy of the description) and then answers one message per task: the meta-policy's state dict,
the task, its seed and the number of updates in; the adapted parameters out, computed by the same
:func:`~sb3_meta.reptile.inner_learner.adapt_inner` as in the model's process, so the results do not depend on how
many workers there are or which worker gets which task. Tasks go to whichever worker is free.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any, NoReturn

import cloudpickle
import numpy as np
import torch as th

from sb3_meta.common.type_aliases import Params
from sb3_meta.reptile.inner_learner import InnerLearnerSpec, adapt_inner
from sb3_meta.utils.checks import check_count

# How long close() lets idle workers exit on their own before killing them.
_CLOSE_TIMEOUT_S = 5.0


class InnerLearnerError(RuntimeError):
    """A worker process of Reptile's inner learners raised or died; all the workers have been closed."""


def _serve(conn: Connection, spec_bytes: bytes, dtype: th.dtype, deterministic: bool) -> None:
    """
    A worker's life: build the inner learner, then adapt it to each task it is sent until told to close.

    :param dtype: the main process's default torch dtype, and ``deterministic`` its choice of deterministic
        algorithms: the global settings that change an inner learner's numbers
    """
    # Ctrl-C reaches the terminal's whole process group: the main process alone reacts, by closing the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # One torch thread per worker: the workers already keep the cores busy, and torch's threads of several processes
    # on the same cores wait for each other at every parallel region's barrier (sb3_meta.common.threads).
    th.set_num_threads(1)
    th.set_default_dtype(dtype)
    th.use_deterministic_algorithms(deterministic)
    inner = None
    doing = "building its inner learner"
    try:
        spec: InnerLearnerSpec = cloudpickle.loads(spec_bytes)
        inner = spec.build(seed=None, device="cpu")  # its initial parameters are replaced by theta for every task
        while True:
            request = pickle.loads(conn.recv_bytes())
            if request is None:
                break
            theta, task, n_updates, seed = request
            doing = f"adapting to task {np.asarray(task).tolist()} (seed {seed})"
            conn.send_bytes(pickle.dumps(("ok", adapt_inner(inner, theta, task, n_updates, seed))))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # the main process closed its end or is gone: nothing to report to
    except Exception:
        try:
            conn.send_bytes(pickle.dumps(("error", f"{doing}:\n{traceback.format_exc()}")))
        except OSError:
            pass
    finally:
        if inner is not None:
            inner.get_env().close()  # type: ignore[union-attr]
        conn.close()


@dataclass(eq=False)
class _Worker:
    process: BaseProcess
    conn: Connection
    busy: bool = False  # a task was sent and its answer not read yet


class InnerLearnerPool:
    """
    Up to ``n_workers`` processes, each with its own inner learner on the CPU, that adapt tasks side by side.

    Workers start when :meth:`adapt` first needs them (no more than it has tasks) and end at :meth:`close`. A worker
    that raises or dies makes :meth:`adapt` close them all and raise :class:`InnerLearnerError`, with the worker's
    traceback when it raised; it never hangs. Workers ignore SIGINT: Ctrl-C interrupts the main process, whose
    :meth:`adapt` then closes them before the ``KeyboardInterrupt`` goes on. They are daemons, which multiprocessing
    ends when the main process exits, and a worker whose main process was killed exits at its next message.

    :param spec: what each worker builds its learner from; it must be picklable by cloudpickle
    :param n_workers: the most worker processes
    :raises ValueError: if ``spec`` (its env instance, say) cannot be pickled
    """

    def __init__(self, spec: InnerLearnerSpec, n_workers: int) -> None:
        self.n_workers = check_count("n_workers", n_workers, owner="InnerLearnerPool")
        try:
            self._spec_bytes = cloudpickle.dumps(spec)
        except Exception as error:
            raise ValueError(
                f"Reptile: n_workers={n_workers} builds the inner learners in worker processes, which get a pickled "
                f"copy of the task env, but it cannot be pickled ({error!r}); make it picklable (e.g. "
                "gymnasium.utils.EzPickle), register it and pass its id, or use n_workers=1."
            ) from None
        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        self._context = mp.get_context(method)
        if method == "forkserver":
            # Imported once in the fork server (if this process has not started it yet), not once per worker:
            # torch, SB3 and the env take seconds to import (torch._dynamo too, which torch's optimizers load on
            # first use).
            modules = ["__main__", __name__, spec.algorithm.__module__, "torch._dynamo"]
            if spec.env_spec is not None and isinstance(spec.env_spec.entry_point, str):
                modules.append(spec.env_spec.entry_point.split(":")[0])
            self._context.set_forkserver_preload(modules)  # type: ignore[attr-defined]
        self._workers: list[_Worker] = []

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (empty before the first :meth:`adapt` and after :meth:`close`)."""
        return [worker.process.pid for worker in self._workers if worker.process.pid is not None]

    def _start_workers(self, count: int) -> None:
        while len(self._workers) < count:
            conn, child_conn = self._context.Pipe()
            process = self._context.Process(  # type: ignore[attr-defined]
                target=_serve,
                args=(child_conn, self._spec_bytes, th.get_default_dtype(), th.are_deterministic_algorithms_enabled()),
                daemon=True,
                name=f"Reptile-inner-learner-{len(self._workers)}",
            )
            process.start()
            # Only the worker holds its end, so that it reads end-of-file once the main process is gone.
            child_conn.close()
            self._workers.append(_Worker(process, conn))

    def adapt(self, theta: dict[str, th.Tensor], tasks: np.ndarray, seeds: list[int], n_updates: int) -> list[Params]:
        """
        :param theta: the meta-policy's state dict
        :param tasks: ``[n_tasks, *task_shape]``
        :param seeds: each task's seed
        :param n_updates: the inner algorithm's updates per task
        :return: each task's adapted parameters (on the CPU), in the order of ``tasks``
        :raises InnerLearnerError: if a worker raised or died (all workers are then closed)
        """
        try:
            return self._adapt(theta, tasks, seeds, n_updates)
        except BaseException:
            self.close()  # an error or Ctrl-C: the other workers' answers are not wanted
            raise

    def _adapt(self, theta: dict[str, th.Tensor], tasks: np.ndarray, seeds: list[int], n_updates: int) -> list[Params]:
        count = min(self.n_workers, len(tasks))
        self._start_workers(count)
        theta = {name: value.detach().cpu() for name, value in theta.items()}
        answers: dict[int, Params] = {}
        idle = self._workers[:count]
        running: dict[Connection, tuple[_Worker, int]] = {}
        next_task = 0
        while next_task < len(tasks) or running:
            while idle and next_task < len(tasks):
                worker = idle.pop(0)
                self._send(worker, (theta, tasks[next_task], n_updates, seeds[next_task]))
                running[worker.conn] = (worker, next_task)
                next_task += 1
            ready = set(wait([*running, *(worker.process.sentinel for worker, _ in running.values())]))
            for conn, (worker, index) in list(running.items()):
                # A worker that died has a ready sentinel; its pipe may still hold an error it sent before.
                if conn in ready or worker.process.sentinel in ready:
                    answers[index] = self._answer(worker)
                    del running[conn]
                    idle.append(worker)
        return [answers[index] for index in range(len(tasks))]

    def _send(self, worker: _Worker, request: Any) -> None:
        worker.busy = True
        try:
            worker.conn.send_bytes(pickle.dumps(request))
        except OSError:
            # A worker that could not build its learner sent its error and exited: report that, if it is there.
            status, payload = self._read(worker)
            self._fail(worker, payload if status == "error" else None)

    def _read(self, worker: _Worker) -> tuple[str, Any]:
        """:return: the worker's message, ``("died", None)`` if its pipe holds none and is closed"""
        try:
            if worker.conn.poll():
                return pickle.loads(worker.conn.recv_bytes())
        except (EOFError, OSError):
            pass
        return "died", None

    def _answer(self, worker: _Worker) -> Params:
        """:return: the worker's adapted parameters; raises :class:`InnerLearnerError` if it sent an error or died"""
        status, payload = self._read(worker)
        worker.busy = False
        if status != "ok":
            self._fail(worker, payload)
        return payload

    def _fail(self, worker: _Worker, report: str | None) -> NoReturn:
        index = self._workers.index(worker)
        where = f"Reptile's inner-learner worker {index} of {len(self._workers)} (pid {worker.process.pid})"
        if report is not None:
            message = f"{where} raised while {report}"
        else:
            worker.process.join(timeout=1.0)
            code = worker.process.exitcode
            if code is not None and code < 0:
                message = (
                    f"{where} was killed by {signal.Signals(-code).name}: something outside it stopped it (e.g. the "
                    "out-of-memory killer or a kill command)."
                )
            else:
                message = (
                    f"{where} exited with code {code} without an answer; its traceback, if any, is on stderr. A script "
                    'that starts workers must guard its top level with `if __name__ == "__main__":` (workers import '
                    "the main module)."
                )
        self.close()
        raise InnerLearnerError(f"{message}\nAll the workers are closed.")

    def close(self) -> None:
        """End the workers: idle ones when they read the request to close, busy ones at once (their answer is not
        wanted)."""
        workers, self._workers = self._workers, []
        for worker in workers:
            if worker.busy:
                worker.process.terminate()
                continue
            try:
                worker.conn.send_bytes(pickle.dumps(None))
            except OSError:
                pass
        deadline = time.monotonic() + _CLOSE_TIMEOUT_S
        for worker in workers:
            worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
