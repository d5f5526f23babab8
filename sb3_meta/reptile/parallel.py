"""Reptile's inner learners in worker processes: the tasks of a meta-batch adapted side by side.

Each worker builds one inner learner when it starts (:meth:`~sb3_meta.reptile.inner_learner.InnerLearnerSpec.build`,
from a cloudpickle copy of the description) and then answers one message per task: the meta-policy's state dict,
the task, its seed and the number of updates in; the adapted parameters out, computed by the same
:func:`~sb3_meta.reptile.inner_learner.adapt_inner` as in the model's process, so the results do not depend on how
many workers there are or which worker gets which task. Tasks go to whichever worker is free.
"""

from __future__ import annotations

from multiprocessing.connection import Connection

import cloudpickle
import numpy as np
import torch as th

from sb3_meta.common.type_aliases import Params
from sb3_meta.reptile.inner_learner import InnerLearnerSpec, adapt_inner
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.worker_processes import EXIT_HINT, Worker, WorkerEnd, WorkerFailure, WorkerProcesses, default_start_method


class InnerLearnerError(RuntimeError):
    """A worker process of Reptile's inner learners raised or died; all the workers have been closed."""


def _serve(conn: Connection, spec_bytes: bytes, dtype: th.dtype, deterministic: bool) -> None:
    """
    A worker's life: build the inner learner, then adapt it to each task it is sent until told to close.

    :param dtype: the main process's default torch dtype, and ``deterministic`` its choice of deterministic
        algorithms: the global settings that change an inner learner's numbers
    """
    with WorkerEnd(conn) as requests:
        requests.doing = "building its inner learner"
        # One torch thread per worker: the workers already keep the cores busy, and torch's threads of several
        # processes on the same cores wait for each other at every parallel region's barrier (sb3_meta.common.threads).
        th.set_num_threads(1)
        th.set_default_dtype(dtype)
        th.use_deterministic_algorithms(deterministic)
        spec: InnerLearnerSpec = cloudpickle.loads(spec_bytes)
        inner = spec.build(seed=None, device="cpu")  # its initial parameters are replaced by theta for every task
        try:
            for theta, task, n_updates, seed in requests:
                requests.doing = f"adapting to task {np.asarray(task).tolist()} (seed {seed})"
                requests.answer(adapt_inner(inner, theta, task, n_updates, seed))
        finally:
            inner.get_env().close()  # type: ignore[union-attr]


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
        # torch._dynamo: torch's optimizers import it on first use, which takes seconds
        modules = [spec.algorithm.__module__, "torch._dynamo"]
        if spec.env_spec is not None and isinstance(spec.env_spec.entry_point, str):
            modules.append(spec.env_spec.entry_point.split(":")[0])
        self._processes = WorkerProcesses(
            _serve,
            name="Reptile-inner-learner",
            start_method=default_start_method(),
            preload=modules,
            error=self._error,
            finish_busy=False,  # a task takes seconds, and its answer is not wanted
        )

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (empty before the first :meth:`adapt` and after :meth:`close`)."""
        return self._processes.pids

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
        self._processes.start(count, (self._spec_bytes, th.get_default_dtype(), th.are_deterministic_algorithms_enabled()))
        theta = {name: value.detach().cpu() for name, value in theta.items()}
        answers: dict[int, Params] = {}
        idle = self._processes.workers[:count]
        running: dict[Worker, int] = {}  # the index of the task each busy worker adapts to
        next_task = 0
        while next_task < len(tasks) or running:
            while idle and next_task < len(tasks):
                worker = idle.pop(0)
                self._processes.send(worker, (theta, tasks[next_task], n_updates, seeds[next_task]))
                running[worker] = next_task
                next_task += 1
            for worker in self._processes.ready(running):
                answers[running.pop(worker)] = self._processes.receive(worker)
                idle.append(worker)
        return [answers[index] for index in range(len(tasks))]

    def _error(self, failure: WorkerFailure) -> InnerLearnerError:
        where = f"Reptile's inner-learner worker {failure.index} of {failure.count} (pid {failure.pid})"
        if failure.report is not None:
            message = f"{where} raised while {failure.report}"
        elif failure.killed_by is not None:
            message = (
                f"{where} was killed by {failure.killed_by}: something outside it stopped it (e.g. the out-of-memory "
                "killer or a kill command)."
            )
        else:
            message = f"{where} exited with code {failure.exitcode} without an answer; {EXIT_HINT}"
        return InnerLearnerError(f"{message}\nAll the workers are closed.")

    def close(self) -> None:
        """End the workers: idle ones when they read the request to close, busy ones at once (their answer is not
        wanted)."""
        self._processes.close()
