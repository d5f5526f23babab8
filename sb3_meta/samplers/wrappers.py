"""Gymnasium wrappers that put a task sampler around a task env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor

from sb3_meta.envs.task_space import get_task_env
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.uniform import Uniform


class TaskSamplerWrapper(gym.Wrapper):
    """
    A task env together with the sampler that chooses its training tasks: a way to give MAML its sampler with the
    env (``MAML("MlpPolicy", UniformTaskWrapper(env, low, high))``), the same as ``MAML(..., sampler=...)``. The
    wrapper changes nothing about stepping; MAML takes the sampler from it and from then on the model holds it
    (``model.sampler``).

    :param env: a task env (see :mod:`sb3_meta.envs.task_space`)
    :param sampler: the task sampler; it is bound to the env's ``task_space`` unless it has its own box
    """

    def __init__(self, env: gym.Env, sampler: TaskSampler) -> None:
        if not isinstance(sampler, TaskSampler):
            raise ValueError(f"sampler must be a sb3_meta TaskSampler (e.g. Uniform()), got {sampler!r}.")
        super().__init__(env)
        sampler.bind(get_task_env(env).task_space)
        self.sampler = sampler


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


def strip_inert_wrappers(env: gym.Env) -> gym.Env:
    """
    :return: ``env`` without the wrappers on top of its chain that change nothing about its episodes: task-sampler
        wrappers and SB3's ``Monitor`` (MAML records episode statistics itself, for every sub-env)
    """
    while isinstance(env, (TaskSamplerWrapper, Monitor)):
        env = env.env
    return env


class MetaADRTaskWrapper(TaskSamplerWrapper):
    """
    A task env whose training tasks come from a Meta-ADR curriculum.

    :param env: a task env
    :param kwargs: arguments of :class:`~sb3_meta.samplers.meta_adr.MetaADR`
    """

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        super().__init__(env, MetaADR(**kwargs))
