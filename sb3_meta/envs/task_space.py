"""The task-environment protocol.

A *task environment* is a :class:`gymnasium.Env` whose unwrapped env has

- ``task_space``: a :class:`gymnasium.spaces.Box`, the support of the training task distribution;
- ``set_task(task)``: sets the task used from the next ``reset()`` on;
- ``get_task()``: returns the current task as a float64 array of ``task_space.shape``.

``set_task`` accepts any finite task of the right shape, also outside ``task_space``: out-of-distribution
evaluation needs it. The helpers here validate tasks and find the task env under wrappers.
"""

from __future__ import annotations

from typing import Any, TypeVar, overload

import gymnasium as gym
import numpy as np
from gymnasium import spaces

EnvT = TypeVar("EnvT")


def make_task_space(low: float | np.ndarray, high: float | np.ndarray, shape: tuple[int, ...]) -> spaces.Box:
    """
    Build the task box ``[low, high]`` of the given shape, broadcasting scalars.

    :param low: lower bound (a scalar, broadcast to ``shape``, or an array of shape ``shape``)
    :param high: upper bound, likewise
    :param shape: shape of one task
    :return: the task space as a float64 ``Box``
    """
    try:
        bounds = [np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)]
    except (ValueError, TypeError) as error:
        raise ValueError(f"task_low={low!r} and task_high={high!r} must be numbers or arrays of numbers: {error}") from None
    for bound in bounds:
        # As gymnasium's Box: a scalar broadcasts, an array must have the task's shape (a one-element list on a 2-D
        # task space is a mistake, not a request to repeat it).
        if bound.ndim != 0 and bound.shape != tuple(shape):
            raise ValueError(
                f"The task bounds task_low={low!r}, task_high={high!r} have shape {bound.shape}, but the tasks have shape "
                f"{tuple(shape)}: give a scalar (the same bound in every dimension) or an array of shape {tuple(shape)}."
            )
    low_arr, high_arr = (np.broadcast_to(bound, shape).copy() for bound in bounds)
    if not (np.all(np.isfinite(low_arr)) and np.all(np.isfinite(high_arr))):
        raise ValueError(f"task_low={low!r} and task_high={high!r} must be finite.")
    if np.any(low_arr >= high_arr):
        raise ValueError(f"task_low={low!r} must be strictly below task_high={high!r} in every dimension.")
    return spaces.Box(low=low_arr, high=high_arr, dtype=np.float64)


def check_task(task: Any, task_space: spaces.Box) -> np.ndarray:
    """
    Validate one task against the shape of ``task_space`` (not its bounds: tasks outside are allowed).

    :param task: the task (array-like)
    :param task_space: the task space of the env
    :return: the task as a new float64 array
    """
    try:
        array = np.array(task, dtype=np.float64)
    except (ValueError, TypeError):
        raise ValueError(f"Task {task!r} is not numeric; expected an array of shape {task_space.shape}.") from None
    if array.shape != task_space.shape:
        raise ValueError(f"Task has shape {array.shape} but this env's tasks have shape {task_space.shape}.")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Task {array.tolist()} contains NaN or inf; tasks must be finite.")
    return array


def check_tasks(tasks: Any, task_space: spaces.Box) -> np.ndarray:
    """
    Validate a batch of tasks shaped ``[n, *task_space.shape]``.

    :param tasks: array-like of tasks
    :param task_space: the task space of the env
    :return: the tasks as a new float64 array
    """
    try:
        array = np.array(tasks, dtype=np.float64)
    except (ValueError, TypeError):
        raise ValueError("Tasks are not numeric; expected an array of shape [n_tasks, *task_shape].") from None
    expected = task_space.shape
    if array.ndim != len(expected) + 1 or array.shape[1:] != expected:
        raise ValueError(f"Tasks have shape {array.shape}; expected [n_tasks, {', '.join(map(str, expected))}].")
    if array.shape[0] == 0:
        raise ValueError("The task list is empty; pass at least one task.")
    if not np.all(np.isfinite(array)):
        raise ValueError("Tasks contain NaN or inf; tasks must be finite.")
    return array


@overload
def make_env(env: str) -> gym.Env: ...


@overload
def make_env(env: EnvT) -> EnvT: ...


def make_env(env: Any) -> Any:
    """:return: ``env`` as given, or made from its registered id; :raises ValueError: for an id gymnasium cannot make"""
    if not isinstance(env, str):
        return env
    try:
        return gym.make(env)
    except gym.error.Error as error:
        raise ValueError(f"Cannot make env {env!r}: {error}. Did you `import sb3_meta` first?") from None


def is_task_env(env: gym.Env) -> bool:
    """:return: whether ``env.unwrapped`` follows the task-env protocol."""
    unwrapped = getattr(env, "unwrapped", env)
    return (
        isinstance(getattr(unwrapped, "task_space", None), spaces.Box)
        and callable(getattr(unwrapped, "set_task", None))
        and callable(getattr(unwrapped, "get_task", None))
    )


def get_task_env(env: gym.Env) -> Any:
    """
    :param env: a task env, possibly wrapped
    :return: the unwrapped task env
    :raises ValueError: if ``env`` does not follow the task-env protocol
    """
    if not is_task_env(env):
        raise ValueError(
            f"{env!r} is not a task environment: its unwrapped env needs a Box `task_space`, `set_task(task)` and "
            "`get_task()`. Use one of the sb3_meta envs (e.g. 'sb3_meta/Navigation2D-v0') or subclass "
            "sb3_meta.envs.TaskEnv."
        )
    return env.unwrapped


def set_task(env: gym.Env, task: Any) -> None:
    """Set the task of a (possibly wrapped) task env, raising ``ValueError`` for a non-task env or a bad task."""
    get_task_env(env).set_task(task)


def get_task(env: gym.Env) -> np.ndarray:
    """:return: the current task of a (possibly wrapped) task env."""
    return get_task_env(env).get_task()


class TaskEnv(gym.Env):
    """
    Base class for task environments: stores and validates the task; subclasses call
    ``super().__init__(task_low, task_high, task_shape)`` and read ``self._task``.

    :param task_low: lower bound of the training task box
    :param task_high: upper bound of the training task box
    :param task_shape: shape of one task
    """

    def __init__(self, task_low: float | np.ndarray, task_high: float | np.ndarray, task_shape: tuple[int, ...]) -> None:
        self.task_space = make_task_space(task_low, task_high, task_shape)
        self._task: np.ndarray | None = None

    def set_task(self, task: Any) -> None:
        """Set the task used from the next ``reset()`` on; any finite task of the right shape is accepted."""
        self._task = check_task(task, self.task_space)

    def get_task(self) -> np.ndarray:
        """:return: a copy of the current task (one is drawn from ``task_space`` if none was set)."""
        if self._task is None:
            self._task = self.np_random.uniform(self.task_space.low, self.task_space.high)
        return self._task.copy()
