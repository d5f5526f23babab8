"""2D-Navigation-Dense (Finn et al., 2017), as in pytorch-maml-rl, plus a batched numpy implementation.

A point starts at the origin and moves by ``clip(action, -0.1, 0.1)`` each step; the reward is minus the
Euclidean distance to the goal (the task) after the move; the episode ends when both coordinates are within
0.01 of the goal, or after ``max_episode_steps`` steps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_meta.envs.task_space import TaskEnv, check_tasks
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.utils.checks import check_count

MAX_ACTION = 0.1
GOAL_TOLERANCE = 0.01


def navigation_step(
    positions: np.ndarray, goals: np.ndarray, actions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    One step of 2D navigation for any number of points; shared by the single and the batched env.

    :param positions: ``[..., 2]`` current positions
    :param goals: ``[..., 2]`` goals
    :param actions: ``[..., 2]`` actions, clipped here to ``[-0.1, 0.1]``
    :return: new positions, rewards ``[...]`` and whether the goal was reached ``[...]``
    """
    new_positions = positions + np.clip(actions, -MAX_ACTION, MAX_ACTION)
    offsets = new_positions - goals
    rewards = -np.sqrt(np.sum(offsets**2, axis=-1))
    reached = np.all(np.abs(offsets) < GOAL_TOLERANCE, axis=-1)
    return new_positions, rewards, reached


class Navigation2DEnv(TaskEnv):
    """
    2D-Navigation-Dense: reach a goal in the plane; the goal is the task.

    :param task_low: lower bound of the training goal box (scalar or shape (2,))
    :param task_high: upper bound of the training goal box (scalar or shape (2,))
    :param max_episode_steps: horizon; the episode is truncated after that many steps
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        task_low: float | np.ndarray = -0.5,
        task_high: float | np.ndarray = 0.5,
        max_episode_steps: int = 100,
    ) -> None:
        super().__init__(task_low, task_high, (2,))
        self.max_episode_steps = check_count("max_episode_steps", max_episode_steps, owner=type(self).__name__)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-MAX_ACTION, MAX_ACTION, shape=(2,), dtype=np.float32)
        self._position = np.zeros(2)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset to the origin; ``options={"task": goal}`` sets the goal first."""
        super().reset(seed=seed)
        if options and "task" in options:
            self.set_task(options["task"])
        self._goal = self.get_task()
        self._position = np.zeros(2)
        self._steps = 0
        return self._position.astype(np.float32), {"task": self._goal.copy()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        position, reward, reached = navigation_step(self._position, self._goal, np.asarray(action, dtype=np.float64))
        self._position = position
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps and not reached
        return position.astype(np.float32), float(reward), bool(reached), bool(truncated), {"task": self._goal.copy()}

    def make_vec_env(self, horizon: int | None = None) -> BatchedNavigation2D:
        """:return: the batched implementation MAML uses for this env."""
        return BatchedNavigation2D(self.task_space, horizon or self.max_episode_steps)


class BatchedNavigation2D(TaskVecEnv):
    """
    Any number of 2D-navigation episodes stepped in one numpy operation; trajectories are identical to
    :class:`Navigation2DEnv` for the same actions.

    :param task_space: the goal box
    :param horizon: episode length
    """

    def __init__(self, task_space: spaces.Box, horizon: int = 100) -> None:
        self.task_space = task_space
        self.horizon = horizon
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-MAX_ACTION, MAX_ACTION, shape=(2,), dtype=np.float32)
        self._positions = np.zeros((0, 2))
        self._goals = np.zeros((0, 2))
        self._done = np.zeros(0, dtype=bool)
        self._steps = 0

    def reset(self, tasks: np.ndarray, seed: int | None = None) -> np.ndarray:
        self._goals = check_tasks(tasks, self.task_space)
        self._positions = np.zeros_like(self._goals)
        self._done = np.zeros(len(self._goals), dtype=bool)
        self._steps = 0
        return self._positions.astype(np.float32)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        positions, rewards, reached = navigation_step(self._positions, self._goals, np.asarray(actions, dtype=np.float64))
        active = ~self._done
        self._positions = np.where(active[:, None], positions, self._positions)
        self._steps += 1
        terminated = reached & active
        truncated = active & ~reached & (self._steps >= self.horizon)
        self._done |= terminated | truncated
        return self._positions.astype(np.float32), np.where(active, rewards, 0.0), terminated, truncated
