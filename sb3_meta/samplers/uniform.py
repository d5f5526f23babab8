"""Uniform task sampling, the standard MAML task distribution."""

from __future__ import annotations

import numpy as np

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.utils.checks import check_count


class Uniform(TaskSampler):
    """
    Tasks drawn independently and uniformly from the box ``[low, high]``.

    :param low: lower bound (scalar or array); ``None`` uses the env's ``task_space``
    :param high: upper bound, likewise
    """

    def sample_tasks(self, n: int) -> np.ndarray:
        task_space = self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None
        return self.rng.uniform(task_space.low, task_space.high, size=(n, *task_space.shape))
