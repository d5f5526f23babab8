"""The base of the callbacks that run the adaptation protocol on a fixed task set during training."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_meta.common.results import AdaptationResults
from sb3_meta.envs.task_space import check_tasks, get_task_env, make_env
from sb3_meta.evaluation.adaptation import evaluate_adaptation
from sb3_meta.utils.checks import check_count


class FixedTasksCallback(BaseCallback):
    """
    A callback that evaluates the model's adaptation on fixed tasks (:func:`evaluate_adaptation`) with its own env
    and one seed, so that an evaluation does not change the course of training and every evaluation sees the same
    noise. Subclasses decide when to evaluate and what to keep.

    :param eval_env: task env (id or instance) to evaluate on
    :param eval_tasks: ``[n_tasks, d]`` tasks
    :param n_episodes: episodes per task and phase
    :param n_steps: inner steps
    :param seed: seed of every evaluation
    :param verbose: verbosity
    :param counts: the subclass's own count arguments, ``name: (value, least)``, checked with the others
    """

    def __init__(
        self,
        eval_env: Any,
        eval_tasks: Any,
        n_episodes: int,
        n_steps: int,
        seed: int,
        verbose: int,
        **counts: tuple[int, int],
    ) -> None:
        super().__init__(verbose)
        for name, (value, least) in {**counts, "n_episodes": (n_episodes, 1), "n_steps": (n_steps, 0)}.items():
            check_count(name, value, least, owner=type(self).__name__)
        self.eval_env = make_env(eval_env)
        self.eval_tasks = check_tasks(eval_tasks, get_task_env(self.eval_env).task_space)
        self.n_episodes = n_episodes
        self.n_steps = n_steps
        self.eval_seed = seed

    def _on_step(self) -> bool:
        return True

    def _evaluate_adaptation(self) -> AdaptationResults:
        """:return: the current model's pre- and post-adaptation results on the tasks"""
        return evaluate_adaptation(
            self.model,  # type: ignore[arg-type]
            self.eval_env,
            self.eval_tasks,
            n_episodes=self.n_episodes,
            n_steps=self.n_steps,
            seed=self.eval_seed,
        )
