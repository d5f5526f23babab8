"""Uniform task sampling, the standard MAML task distribution."""

from __future__ import annotations

import numpy as np

from sb3_meta.samplers.base import TaskSampler


class Uniform(TaskSampler):
    """
    Tasks drawn independently and uniformly from the box ``[low, high]``.

    :param low: lower bound (scalar or array); ``None`` uses the env's ``task_space``
    :param high: upper bound, likewise
    """

    def sample_tasks(self, n: int) -> np.ndarray:
        task_space = self._check_ready()
        if n < 1:
            raise ValueError(f"Cannot sample {n} tasks; n must be at least 1.")
        assert self.rng is not None
        return self.rng.uniform(task_space.low, task_space.high, size=(n, *task_space.shape))
