"""Vectorised task environments: many sub-envs, each holding its own task, stepped together.

MAML collects every episode of a meta-iteration through this interface, so an env family only has to provide
one of

- a fast batched implementation (``unwrapped.make_vec_env()``, as the navigation env does), which replaces
  worker processes;
- a class method stepping many copies at once (``step_batch``, as the MuJoCo task envs have): copies are
  stepped by :class:`BatchStepTaskVecEnv`, in this process or in each worker process;
- nothing: copies are stepped one by one (:class:`SequentialTaskVecEnv`), in this process or in each worker
  process (:class:`~sb3_meta.envs.subproc_task_vec_env.SubprocTaskVecEnv`).

:func:`make_task_vec_env` picks.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from stable_baselines3.common.monitor import Monitor

from sb3_meta.envs.task_space import check_tasks, get_task_env


def sub_env_seeds(seed: int | Sequence[int] | None, n: int) -> list[int | None]:
    """
    :param seed: ``None``, a base seed (sub-env ``i`` gets ``seed + i``) or one seed per sub-env
    :param n: number of sub-envs
    :return: the reset seed of each sub-env
    """
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + index for index in range(n)]
    seeds = [int(value) for value in seed]
    if len(seeds) != n:
        raise ValueError(f"Got {len(seeds)} seeds for {n} sub-envs; give one per sub-env or a single base seed.")
    return seeds  # type: ignore[return-value]


class TaskVecEnv(ABC):
    """
    ``n`` sub-envs with one task each; episodes last at most ``horizon`` steps.

    After ``reset(tasks)``, ``step(actions)`` takes actions for all ``n`` sub-envs. A sub-env whose episode has
    ended keeps returning its last observation and a zero reward; the collector masks those steps out.
    """

    observation_space: spaces.Box
    action_space: spaces.Box
    task_space: spaces.Box
    horizon: int

    @abstractmethod
    def reset(self, tasks: np.ndarray, seed: int | None = None) -> np.ndarray:
        """
        :param tasks: ``[n, *task_shape]``, one task per sub-env
        :param seed: seed for the sub-envs' resets
        :return: first observations ``[n, *obs_shape]``
        """

    @abstractmethod
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        :param actions: ``[n, *action_shape]`` (unclipped; the env clips as its single-env version does)
        :return: observations, rewards, terminated, truncated, each with leading dimension ``n``
        """

    def episode_successes(self) -> np.ndarray | None:
        """
        :return: ``[n]`` whether each sub-env's episode since the last ``reset`` has reported a true
            ``info["success"]`` at some step (Meta-World's success, the mazes'), ``None`` where the env reports none
        """
        return None

    def close(self) -> None:  # noqa: B027 (optional hook: most batched envs hold nothing to release)
        """Release the sub-envs."""


class SequentialTaskVecEnv(TaskVecEnv):
    """
    The generic fallback: copies of a task env stepped one after the other.

    :param env: the task env to copy (its wrappers included)
    :param horizon: maximum episode length
    """

    def __init__(self, env: gym.Env, horizon: int) -> None:
        self._template = env
        self.observation_space = env.observation_space  # type: ignore[assignment]
        self.action_space = env.action_space  # type: ignore[assignment]
        self.task_space = get_task_env(env).task_space
        self.horizon = horizon
        self._envs: list[gym.Env] = []
        self._done = np.zeros(0, dtype=bool)
        self._last_obs = np.zeros((0, *self.observation_space.shape), dtype=self.observation_space.dtype)
        #: ``[n]`` a true ``info["success"]`` so far this episode; ``None`` until a step's info holds ``"success"``
        self._successes: np.ndarray | None = None

    def _make_copy(self) -> gym.Env:
        # A deep copy keeps every wrapper of the template; re-making from the spec would drop those added later.
        try:
            return copy.deepcopy(self._template)
        except Exception as error:
            raise ValueError(
                f"Cannot copy {self._template!r} to collect several episodes at once ({error!r}); give its task env "
                "a batched `make_vec_env(horizon)` or make it deep-copyable."
            ) from None

    def reset(self, tasks: np.ndarray, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """
        :param tasks: ``[n, *task_shape]``, one task per sub-env
        :param seed: sub-env ``i`` is reset with ``seed + i``; or one seed per sub-env (a sequence of ``n`` ints)
        :return: first observations ``[n, *obs_shape]``
        """
        tasks = check_tasks(tasks, self.task_space)
        seeds = sub_env_seeds(seed, len(tasks))
        while len(self._envs) < len(tasks):
            self._envs.append(self._make_copy())
        observations = []
        for index, task in enumerate(tasks):
            env = self._envs[index]
            get_task_env(env).set_task(task)
            obs, _ = env.reset(seed=seeds[index])
            observations.append(obs)
        self._n = len(tasks)
        self._done = np.zeros(self._n, dtype=bool)
        self._last_obs = np.array(observations)
        self._successes = None
        return self._last_obs.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        rewards = np.zeros(self._n)
        terminated = np.zeros(self._n, dtype=bool)
        truncated = np.zeros(self._n, dtype=bool)
        for index in np.flatnonzero(~self._done):
            obs, reward, term, trunc, info = self._envs[index].step(actions[index])
            self._last_obs[index] = obs
            rewards[index], terminated[index], truncated[index] = reward, term, trunc
            if "success" in info:
                if self._successes is None:
                    self._successes = np.zeros(self._n, dtype=bool)
                self._successes[index] |= bool(info["success"])
        self._done |= terminated | truncated
        return self._last_obs.copy(), rewards, terminated, truncated

    def episode_successes(self) -> np.ndarray | None:
        return None if self._successes is None else self._successes.copy()

    def close(self) -> None:
        for env in self._envs:
            env.close()
        self._envs = []


class BatchStepTaskVecEnv(SequentialTaskVecEnv):
    """
    Copies of a task env whose class steps many copies in one call (``type(env.unwrapped).step_batch(envs,
    actions)``, see :class:`~sb3_meta.envs.mujoco.base.BatchSteppedTaskEnv`): the episodes of
    :class:`SequentialTaskVecEnv`, value for value, at about the cost of the physics alone. Copies are of the
    unwrapped env, so its wrappers must be transparent (:func:`steps_in_batches`); the horizon truncates here.

    :param env: the task env to copy
    :param horizon: maximum episode length
    """

    def __init__(self, env: gym.Env, horizon: int) -> None:
        if not steps_in_batches(env):
            raise ValueError(
                f"{env!r} cannot be stepped in batches: its unwrapped class needs a `step_batch` class method and "
                "its wrappers must leave steps unchanged; use SequentialTaskVecEnv."
            )
        super().__init__(env.unwrapped, horizon)
        self._step_batch = type(env.unwrapped).step_batch  # type: ignore[attr-defined]
        self._steps = np.zeros(0, dtype=np.int64)

    def reset(self, tasks: np.ndarray, seed: int | Sequence[int] | None = None) -> np.ndarray:
        observations = super().reset(tasks, seed)
        self._steps = np.zeros(self._n, dtype=np.int64)
        return observations

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        rewards = np.zeros(self._n)
        terminated = np.zeros(self._n, dtype=bool)
        truncated = np.zeros(self._n, dtype=bool)
        active = np.flatnonzero(~self._done)
        if len(active):
            result = self._step_batch([self._envs[index] for index in active], np.asarray(actions)[active])
            self._last_obs[active] = result.observations
            rewards[active] = result.rewards
            terminated[active] = result.terminated
            self._steps[active] += 1
            truncated[active] = ~result.terminated & (self._steps[active] >= self.horizon)
        self._done |= terminated | truncated
        return self._last_obs.copy(), rewards, terminated, truncated


# Wrappers that change nothing a batched implementation would have to reproduce.
_TRANSPARENT_WRAPPERS: tuple[type, ...] = (OrderEnforcing, PassiveEnvChecker, Monitor)


def wrappers_are_transparent(env: gym.Env) -> bool:
    """:return: whether every wrapper of ``env`` leaves the unwrapped env's steps as they are (a batched
    implementation of the unwrapped env then reproduces the wrapped env's episodes)"""
    current = env
    while isinstance(current, gym.Wrapper):
        known = isinstance(current, (*_TRANSPARENT_WRAPPERS, TimeLimit))
        if not (known or getattr(current, "is_task_sampler_wrapper", False)):
            return False
        current = current.env
    return True


def steps_in_batches(env: gym.Env) -> bool:
    """:return: whether :class:`BatchStepTaskVecEnv` can step copies of ``env``: its unwrapped class has
    ``step_batch`` and its wrappers are transparent"""
    return callable(getattr(type(env.unwrapped), "step_batch", None)) and wrappers_are_transparent(env)


def make_in_process_vec_env(env: gym.Env, horizon: int) -> TaskVecEnv:
    """:return: copies of ``env`` stepped in this process: in batches where the env can (:func:`steps_in_batches`),
    one by one otherwise. Worker processes step their slice of the sub-envs with it too."""
    if steps_in_batches(env):
        return BatchStepTaskVecEnv(env, horizon)
    return SequentialTaskVecEnv(env, horizon)


def find_horizon(env: gym.Env) -> int:
    """
    :param env: a task env, possibly wrapped
    :return: the episode horizon: the smallest of the unwrapped env's ``max_episode_steps`` and any ``TimeLimit``
    """
    limits = []
    current = env
    while True:
        if isinstance(current, TimeLimit):
            limits.append(current._max_episode_steps)
        if not isinstance(current, gym.Wrapper):
            break
        current = current.env
    own = getattr(current, "max_episode_steps", None)
    if own is not None:
        limits.append(own)
    if env.spec is not None and env.spec.max_episode_steps is not None:
        limits.append(env.spec.max_episode_steps)
    if not limits:
        raise ValueError(
            f"{env!r} has no episode horizon: wrap it in gymnasium.wrappers.TimeLimit or register it with max_episode_steps."
        )
    return int(min(limits))
