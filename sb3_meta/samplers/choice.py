"""Sampling from a finite set of tasks, e.g. the reference's forward/backward directions {-1, +1}."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.utils.checks import check_count


class Choice(TaskSampler):
    """
    Tasks drawn independently from a finite list, uniformly or with given probabilities.
    ``Choice([[-1.0], [1.0]])`` is pytorch-maml-rl's task distribution for the direction envs.

    The sampler's ``task_space`` (the "training box" of evaluation's in-distribution flags) is the smallest box
    holding the choices; it may be flat in some dimensions.

    :param tasks: ``[k, *task_shape]`` the possible tasks (a 1D list is read as ``k`` one-dimensional tasks)
    :param probabilities: ``[k]`` their probabilities (``None``: uniform)
    """

    def __init__(self, tasks: Any, probabilities: Any | None = None) -> None:
        super().__init__()
        try:
            choices = np.array(tasks, dtype=np.float64)
        except (ValueError, TypeError):
            raise ValueError(f"Choice tasks must be a numeric array [k, *task_shape], got {tasks!r}.") from None
        if choices.ndim == 1:
            choices = choices[:, None]
        if choices.ndim < 2 or len(choices) == 0 or not np.all(np.isfinite(choices)):
            raise ValueError(f"Choice needs a non-empty, finite list of tasks [k, *task_shape], got {tasks!r}.")
        self.tasks = choices
        if probabilities is None:
            self.probabilities = None
        else:
            probs = np.array(probabilities, dtype=np.float64)
            if probs.shape != (len(choices),) or not np.all(np.isfinite(probs)) or np.any(probs < 0) or probs.sum() <= 0:
                raise ValueError(
                    f"probabilities must be {len(choices)} non-negative numbers with a positive sum, got {probabilities!r}."
                )
            self.probabilities = probs / probs.sum()

    def bind(self, env_task_space: spaces.Box) -> None:
        if not isinstance(env_task_space, spaces.Box):
            raise ValueError(f"Task samplers need a Box task space, got {env_task_space!r}.")
        if self.tasks.shape[1:] != env_task_space.shape:
            raise ValueError(
                f"This Choice holds tasks of shape {self.tasks.shape[1:]}, but the env's tasks have shape "
                f"{env_task_space.shape}."
            )
        outside = ~np.all((self.tasks >= env_task_space.low) & (self.tasks <= env_task_space.high), axis=1)
        if outside.any():
            raise ValueError(
                f"Choice task {self.tasks[outside][0].tolist()} lies outside the env's task space "
                f"[{env_task_space.low.tolist()}, {env_task_space.high.tolist()}]: choose tasks inside it, or widen the "
                "env's task_low/task_high."
            )
        if self.task_space is None:
            self.task_space = spaces.Box(self.tasks.min(axis=0), self.tasks.max(axis=0), dtype=np.float64)

    def sample_tasks(self, n: int) -> np.ndarray:
        self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None
        indices = self.rng.choice(len(self.tasks), size=n, p=self.probabilities)
        return self.tasks[indices].copy()

    def __repr__(self) -> str:
        return f"Choice({self.tasks.tolist()})"
