"""Per-task learning curves: the adaptation protocol run on fixed tasks every few meta-iterations, into a CSV file
that a resumed run continues exactly."""

from __future__ import annotations

import csv
import pathlib
from typing import Any

import numpy as np

from sb3_meta.evaluation.fixed_tasks import FixedTasksCallback

#: the file name of a run's learning curves (:class:`TaskLearningCurves`, in the run folder)
LEARNING_CURVES_FILE = "learning_curves.csv"
#: the columns of a learning-curves file after the task's own (``task_0``, ``task_1``, ...)
CURVE_COLUMNS = ("pre_mean", "pre_std", "post_mean", "post_std")


class TaskLearningCurves(FixedTasksCallback):
    """
    Evaluate pre- and post-adaptation returns on fixed tasks after every ``every`` meta-iterations (iteration 0,
    the untrained policy, included; and the last iteration when it is a multiple of ``every``), appending one row
    per task to ``path``: ``iteration, task_0, ..., pre_mean, pre_std, post_mean, post_std``.

    Every evaluation uses the same ``seed`` and its own env, so it does not change the course of training, and a
    run resumed from iteration ``i`` (``resume_from=i``) drops the rows from ``i`` on and writes them again: the
    file ends the same as an uninterrupted run's.

    :param eval_env: task env (id or instance) to evaluate on
    :param eval_tasks: ``[n_tasks, d]`` tasks
    :param path: the CSV file
    :param every: meta-iterations between evaluations
    :param n_episodes: episodes per task and phase
    :param n_steps: inner steps
    :param seed: seed of every evaluation
    :param resume_from: the iteration the model resumes from (rows before it are kept)
    """

    def __init__(
        self,
        eval_env: Any,
        eval_tasks: Any,
        path: str | pathlib.Path,
        every: int = 10,
        n_episodes: int = 20,
        n_steps: int = 1,
        seed: int = 0,
        resume_from: int = 0,
    ) -> None:
        super().__init__(
            eval_env, eval_tasks, n_episodes, n_steps, seed, verbose=0, every=(every, 1), resume_from=(resume_from, 0)
        )
        self.path = pathlib.Path(path)
        self.every = every
        self._keep_rows_before(resume_from)
        self._done: set[int] = set()

    def _keep_rows_before(self, iteration: int) -> None:
        if not self.path.exists():
            return
        with self.path.open(newline="") as handle:
            rows = [row for row in csv.DictReader(handle) if int(row["iteration"]) < iteration]
        self.path.unlink()
        if rows:
            self._write(rows)

    def _write(self, rows: list[dict[str, Any]]) -> None:
        new = not self.path.exists()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]), lineterminator="\n")
            if new:
                writer.writeheader()
            writer.writerows(rows)

    def _maybe_evaluate(self) -> None:
        iteration = int(self.model.n_iterations)  # type: ignore[attr-defined]
        if iteration % self.every == 0 and iteration not in self._done:
            self.evaluate(iteration)

    def _on_rollout_start(self) -> None:
        self._maybe_evaluate()

    def _on_training_end(self) -> None:
        self._maybe_evaluate()

    def evaluate(self, iteration: int) -> None:
        """Evaluate the current policy now and append its rows, labelled ``iteration``."""
        results = self._evaluate_adaptation()
        stats = np.stack([results.pre_mean, results.pre_std, results.post_mean, results.post_std], axis=1)
        rows = [
            {
                "iteration": iteration,
                **{f"task_{d}": float(value) for d, value in enumerate(task)},
                **dict(zip(CURVE_COLUMNS, map(float, row))),
            }
            for task, row in zip(self.eval_tasks, stats)
        ]
        self._write(rows)
        self._done.add(iteration)


def read_learning_curves(path: str | pathlib.Path) -> dict[tuple[float, ...], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """
    Read a file written by :class:`TaskLearningCurves`.

    :return: per task (a tuple of its values): the iterations, pre- and post-adaptation mean returns, by iteration
    """
    with pathlib.Path(path).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    curves: dict[tuple[float, ...], list[tuple[int, float, float]]] = {}
    for row in rows:
        if row.get(CURVE_COLUMNS[-1]) in (None, ""):
            continue  # a run still training may be appending this row as it is read
        task = tuple(float(value) for key, value in row.items() if key.startswith("task_"))
        curves.setdefault(task, []).append((int(row["iteration"]), float(row["pre_mean"]), float(row["post_mean"])))
    out = {}
    for task, points in curves.items():
        iterations, pre, post = (np.asarray(column) for column in zip(*sorted(points)))
        out[task] = (iterations, pre, post)
    return out
