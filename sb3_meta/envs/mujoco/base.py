"""What every MuJoCo task env shares: action clipping and scaling, the horizon, the task at reset, pickling."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_meta.envs.task_space import TaskEnv


class ActionScaling:
    """
    The map from policy actions to the env's action range: with ``scale`` ``s``, actions are clipped to
    ``[-s, s]`` and mapped affinely onto ``[low, high]`` (pytorch-maml-rl's ``normalization_scale``, 10 in
    all its MuJoCo configs: a policy of std 1 then acts with a tenth of the range); with ``scale=None`` they
    are only clipped to ``[low, high]``. Either way, MuJoCo and the control cost see the clipped action.

    :param env_space: the env's own action space (finite bounds)
    :param scale: ``s`` (``None``: no scaling)
    """

    def __init__(self, env_space: spaces.Box, scale: float | None) -> None:
        if scale is not None and not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
            raise ValueError(f"action_scale must be a finite number > 0 or None, got {scale!r}.")
        self.scale = None if scale is None else float(scale)
        self._low = env_space.low.astype(np.float64)
        self._high = env_space.high.astype(np.float64)
        if self.scale is None:
            self.space = env_space
        else:
            self._center = (self._high + self._low) / 2
            self._half_range = (self._high - self._low) / (2 * self.scale)
            self.space = spaces.Box(-self.scale, self.scale, shape=env_space.shape, dtype=np.float32)

    def __call__(self, action: Any) -> np.ndarray:
        """:return: the env-range action for a policy action"""
        action = np.asarray(action, dtype=np.float64)
        if self.scale is None:
            return np.clip(action, self._low, self._high)
        return self._center + np.clip(action, -self.scale, self.scale) * self._half_range


def check_horizon(max_episode_steps: Any) -> int:
    """:return: ``max_episode_steps`` as an int, validated"""
    if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}.")
    return int(max_episode_steps)


class MujocoTaskEnv(TaskEnv):
    """
    Mixin of the task envs built on gymnasium's MuJoCo v5 envs (put it first in the bases). A subclass calls
    :meth:`_init_task` after the gymnasium env's ``__init__``, implements :meth:`_start_task` (cache what the
    reward needs from the task) and in ``step`` sends ``self._scale_action(action)`` to MuJoCo and ends with
    :meth:`_count_step`. The episode is truncated after ``max_episode_steps`` steps.
    """

    max_episode_steps: int
    _active_task: np.ndarray

    def _init_task(
        self,
        task_low: float | np.ndarray,
        task_high: float | np.ndarray,
        task_shape: tuple[int, ...],
        max_episode_steps: int,
        action_scale: float | None,
    ) -> None:
        TaskEnv.__init__(self, task_low, task_high, task_shape)
        self.max_episode_steps = check_horizon(max_episode_steps)
        self._scale_action = ActionScaling(self.action_space, action_scale)  # type: ignore[attr-defined, arg-type]
        self.action_scale = self._scale_action.scale
        self.action_space = self._scale_action.space
        self._steps = 0

    def _start_task(self, task: np.ndarray) -> None:
        """Cache what the reward needs from ``task`` at the start of an episode."""
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset the robot; ``options={"task": task}`` sets the task first."""
        if options and "task" in options:
            self.set_task(options["task"])
        observation, info = super().reset(seed=seed)  # type: ignore[safe-super]
        # After seeding, so that a task drawn by get_task() comes from the seeded generator.
        self._active_task = self.get_task()
        self._start_task(self._active_task)
        self._steps = 0
        info["task"] = self._active_task.copy()
        return observation, info

    def _count_step(self, terminated: bool) -> bool:
        """:return: whether the episode is truncated by the horizon"""
        self._steps += 1
        return not terminated and self._steps >= self.max_episode_steps

    # gymnasium's MuJoCo envs pickle (and deep-copy) by re-running __init__ with their arguments (EzPickle):
    # carry the task across too.
    def __getstate__(self) -> dict[str, Any]:
        state: dict[str, Any] = dict(super().__getstate__())  # type: ignore[misc, call-overload]
        state["_sb3_meta_task"] = self._task
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_sb3_meta_task", None)
        super().__setstate__(state)  # type: ignore[misc]
        self._task = task
