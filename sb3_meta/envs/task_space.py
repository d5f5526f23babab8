"""The task-environment protocol.

A *task environment* is a :class:`gymnasium.Env` whose unwrapped env has

- ``task_space``: a :class:`gymnasium.spaces.Box`, the support of the training task distribution;
- ``set_task(task)``: sets the task used from the next ``reset()`` on;
- ``get_task()``: returns the current task as a float64 array of ``task_space.shape``.

``set_task`` accepts any finite task of the right shape, also outside ``task_space``: out-of-distribution
evaluation needs it. The helpers here validate tasks and find the task env under wrappers.
"""

from __future__ import annotations

import difflib
import re
from typing import Any, TypeVar, overload

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_meta.utils.checks import check_finite_array

EnvT = TypeVar("EnvT")


def make_task_space(
    low: float | np.ndarray,
    high: float | np.ndarray,
    shape: tuple[int, ...],
    owner: str | None = None,
    zero_width: bool = False,
) -> spaces.Box:
    """
    Build the task box ``[low, high]`` of the given shape, broadcasting scalars.

    :param low: lower bound (a scalar, broadcast to ``shape``, or an array of shape ``shape``)
    :param high: upper bound, likewise
    :param shape: shape of one task
    :param owner: the env the box is for, named in the messages (``None``: none)
    :param zero_width: allow ``low == high`` in a dimension (a coordinate every task shares, as in Meta-World's boxes)
    :return: the task space as a float64 ``Box``
    :raises ValueError: naming ``task_low`` or ``task_high``, for a bound that is not finite, of the wrong shape or
        not below the other
    """
    low_arr = check_finite_array("task_low", low, tuple(shape), owner)
    high_arr = check_finite_array("task_high", high, tuple(shape), owner)
    prefix = f"{owner}: " if owner else ""
    if zero_width and np.any(low_arr > high_arr):
        raise ValueError(f"{prefix}task_low={low!r} must not exceed task_high={high!r} in any dimension.")
    if not zero_width and np.any(low_arr >= high_arr):
        raise ValueError(f"{prefix}task_low={low!r} must be strictly below task_high={high!r} in every dimension.")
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
    except gym.error.UnregisteredEnv:
        raise ValueError(unknown_env_message(env)) from None
    except gym.error.Error as error:
        raise ValueError(f"Cannot make env {env!r}: {error}") from None


def _bare_name(env_id: str) -> str:
    """:return: ``env_id`` without its namespace and version, lowercased (``sb3_meta/Navigation2D-v0`` -> ``navigation2d``)"""
    return re.sub(r"-v\d+$", "", env_id.rsplit("/", 1)[-1]).lower()


def unknown_env_message(env_id: str) -> str:
    """
    :param env_id: an id that is not in gymnasium's registry
    :return: one line naming it, with the nearest registered id in full (gymnasium's own message suggests the name
        without its namespace and version), and the hint to import sb3_meta only when its envs are not registered
    """
    # Compared on the bare names: a shared namespace and version would make any two ids look alike.
    ids = {_bare_name(name): name for name in gym.registry}
    # 0.75: a typo, a case slip or a missing namespace or version, not any id that shares a few letters.
    close = difflib.get_close_matches(_bare_name(env_id), list(ids), n=1, cutoff=0.75)
    message = f"Cannot make env {env_id!r}: it is not registered"
    if not any(name.startswith("sb3_meta/") for name in gym.registry):
        return f"{message}; sb3-meta's task envs are not registered either: `import sb3_meta` first."
    if close:
        return f"{message}; did you mean {ids[close[0]]!r}?"
    return f"{message}; `sb3-meta envs` lists sb3-meta's task envs."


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
        self.task_space = make_task_space(task_low, task_high, task_shape, owner=type(self).__name__)
        self._task: np.ndarray | None = None

    def set_task(self, task: Any) -> None:
        """Set the task used from the next ``reset()`` on; any finite task of the right shape is accepted."""
        self._task = check_task(task, self.task_space)

    def get_task(self) -> np.ndarray:
        """:return: a copy of the current task (one is drawn from ``task_space`` if none was set)."""
        if self._task is None:
            self._task = self.np_random.uniform(self.task_space.low, self.task_space.high)
        return self._task.copy()
