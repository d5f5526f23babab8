"""Gymnasium wrappers that put a task sampler around a task env."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_meta.envs.task_space import get_task_env
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.uniform import Uniform

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch


class TaskSamplerWrapper(gym.Wrapper):
    """
    A task env together with the sampler that chooses its training tasks. The wrapper changes nothing about
    stepping; MAML finds it under SB3's Monitor/VecEnv wrappers and asks it for tasks.

    :param env: a task env (see :mod:`sb3_meta.envs.task_space`)
    :param sampler: the task sampler; it is bound to the env's ``task_space`` unless it has its own box
    """

    is_task_sampler_wrapper = True

    def __init__(self, env: gym.Env, sampler: TaskSampler) -> None:
        if not isinstance(sampler, TaskSampler):
            raise ValueError(f"sampler must be a sb3_meta TaskSampler (e.g. Uniform()), got {sampler!r}.")
        super().__init__(env)
        self.set_sampler(sampler)

    def set_sampler(self, sampler: TaskSampler) -> None:
        """Use ``sampler`` from now on, binding it to this env's task space."""
        sampler.bind(get_task_env(self.env).task_space)
        self.sampler = sampler

    @property
    def task_space(self) -> spaces.Box:
        """The box the sampler draws training tasks from."""
        assert self.sampler.task_space is not None
        return self.sampler.task_space

    def sample_tasks(self, n: int) -> np.ndarray:
        """:return: ``[n, *task_shape]`` training tasks."""
        return self.sampler.sample_tasks(n)

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """Pass the meta-iteration's episodes to the sampler; :return: its statistics to log."""
        return self.sampler.update(tasks, pre_episodes, post_episodes)


class UniformTaskWrapper(TaskSamplerWrapper):
    """
    A task env whose training tasks are drawn uniformly from ``[low, high]`` (the env's ``task_space`` by default).

    :param env: a task env
    :param low: lower bound of the training box
    :param high: upper bound of the training box
    """

    def __init__(self, env: gym.Env, low: float | np.ndarray | None = None, high: float | np.ndarray | None = None) -> None:
        super().__init__(env, Uniform(low, high))


def find_task_sampler_wrapper(env: Any) -> TaskSamplerWrapper | None:
    """:return: the first :class:`TaskSamplerWrapper` in ``env``'s wrapper chain, or ``None``."""
    current = env
    while current is not None:
        if isinstance(current, TaskSamplerWrapper):
            return current
        current = getattr(current, "env", None) if isinstance(current, gym.Wrapper) else None
    return None


class MetaADRTaskWrapper(TaskSamplerWrapper):
    """
    A task env whose training tasks come from a Meta-ADR curriculum.

    :param env: a task env
    :param kwargs: arguments of :class:`~sb3_meta.samplers.meta_adr.MetaADR`
    """

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        from sb3_meta.samplers.meta_adr import MetaADR

        super().__init__(env, MetaADR(**kwargs))
