"""Evaluation during training, in the style of SB3's ``EvalCallback``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from sb3_meta.common.results import AdaptationResults
from sb3_meta.evaluation.fixed_tasks import FixedTasksCallback
from sb3_meta.utils.deprecation import RenamedAttribute, renamed_kwargs


class MetaEvalCallback(FixedTasksCallback):
    """
    Evaluate pre- and post-adaptation returns on a fixed task set every ``eval_freq`` timesteps, in the style of
    SB3's ``EvalCallback``. Evaluations run between meta-iterations (at the start of a rollout), with their own
    random generator, so they do not change the course of training.

    Logs ``eval/pre_adaptation_return``, ``eval/post_adaptation_return`` and ``eval/adaptation_gain``; keeps the
    per-task curves in ``timesteps``, ``pre_returns`` and ``post_returns`` (``[n_evaluations, n_tasks]``) for
    :func:`sb3_meta.common.plotting.plot_task_learning_curves`, writes them to ``log_path/evaluations.npz``, and
    saves the model with the best mean post-adaptation return to ``best_model_save_path/best_model.zip``.

    :param eval_env: task env (id or instance) to evaluate on
    :param eval_tasks: ``[n_tasks, d]`` tasks, e.g. ``task_grid(-2, 2, 1)``
    :param eval_freq: timesteps between evaluations
    :param n_episodes: episodes per task per inner step, and for the post-adaptation estimate
    :param n_steps: inner steps
    :param seed: seed of every evaluation (the same noise each time, so curves compare like with like)
    :param log_path: folder for ``evaluations.npz`` (None: not written)
    :param best_model_save_path: folder for ``best_model.zip`` (None: not saved)
    :param verbose: 1 prints each evaluation
    """

    #: deprecated alias of ``n_steps``
    num_steps = RenamedAttribute[int]("n_steps")

    @renamed_kwargs(num_steps="n_steps")
    def __init__(
        self,
        eval_env: Any,
        eval_tasks: Any,
        eval_freq: int = 100_000,
        n_episodes: int = 20,
        n_steps: int = 1,
        seed: int = 0,
        log_path: str | pathlib.Path | None = None,
        best_model_save_path: str | pathlib.Path | None = None,
        verbose: int = 1,
    ) -> None:
        super().__init__(eval_env, eval_tasks, n_episodes, n_steps, seed, verbose, eval_freq=(eval_freq, 1))
        self.eval_freq = eval_freq
        self.log_path = pathlib.Path(log_path) if log_path is not None else None
        self.best_model_save_path = pathlib.Path(best_model_save_path) if best_model_save_path is not None else None
        self.timesteps: list[int] = []
        self.pre_returns: list[np.ndarray] = []
        self.post_returns: list[np.ndarray] = []
        self.best_mean_post = -np.inf
        self.last_results: AdaptationResults | None = None
        self._last_eval_timesteps: int | None = None

    def _on_rollout_start(self) -> None:
        if self._last_eval_timesteps is None or self.num_timesteps - self._last_eval_timesteps >= self.eval_freq:
            self.evaluate()

    def evaluate(self) -> AdaptationResults:
        """Run one evaluation now; :return: its results."""
        results = self._evaluate_adaptation()
        self._last_eval_timesteps = self.num_timesteps
        self.last_results = results
        self.timesteps.append(self.num_timesteps)
        self.pre_returns.append(results.pre_mean)
        self.post_returns.append(results.post_mean)
        mean_pre, mean_post = float(results.pre_mean.mean()), float(results.post_mean.mean())
        self.logger.record("eval/pre_adaptation_return", mean_pre)
        self.logger.record("eval/post_adaptation_return", mean_post)
        self.logger.record("eval/adaptation_gain", mean_post - mean_pre)
        for phase, rates in (("pre", results.pre_success), ("post", results.post_success)):
            if rates is not None:
                self.logger.record(f"eval/{phase}_adaptation_success", float(rates.mean()))
        if self.verbose:
            print(f"Eval num_timesteps={self.num_timesteps}, pre-adaptation {mean_pre:.2f}, post-adaptation {mean_post:.2f}")
        if self.log_path is not None:
            self.log_path.mkdir(parents=True, exist_ok=True)
            np.savez(
                self.log_path / "evaluations.npz",
                timesteps=np.array(self.timesteps),
                tasks=self.eval_tasks,
                pre_returns=np.array(self.pre_returns),
                post_returns=np.array(self.post_returns),
            )
        if self.best_model_save_path is not None and mean_post > self.best_mean_post:
            self.model.save(self.best_model_save_path / "best_model.zip")
        self.best_mean_post = max(self.best_mean_post, mean_post)
        return results
