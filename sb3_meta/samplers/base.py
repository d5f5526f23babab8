"""The task-sampler protocol: how the tasks of each meta-iteration are chosen.

A :class:`TaskSampler` is configuration plus the state it learns (RNG, particles, discriminator...). It is
bound to a task box once, either its own ``low``/``high`` or the env's ``task_space``. MAML talks to it through a
:class:`~sb3_meta.samplers.wrappers.TaskSamplerWrapper` around the task env:

``tasks = sample_tasks(n)`` -> MAML collects pre/post-adaptation episodes -> ``update(tasks, pre, post)``.

A new sampler subclasses :class:`TaskSampler`, implements ``_setup``, ``sample_tasks`` and maybe ``update``,
and lists in ``torch_state_names`` the attributes whose ``state_dict`` MAML must save.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from sb3_meta.envs.task_space import make_task_space

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch


def _below_or_unknown(low: Any, high: Any) -> bool | None:
    """:return: whether ``low <= high`` everywhere; ``None`` where the bounds do not compare (``bind`` says why)"""
    try:
        return bool(np.all(np.asarray(low, dtype=np.float64) <= np.asarray(high, dtype=np.float64)))
    except (ValueError, TypeError):
        return None


class TaskSampler(ABC):
    """
    Base class of task samplers.

    :param low: lower bound of the box tasks are drawn from (scalar or array); ``None`` uses the env's
        ``task_space``. A dimension where it equals ``high`` (a zero-width dimension, as in Meta-World's task boxes)
        is the same in every task.
    :param high: upper bound, likewise
    """

    def __init__(self, low: float | np.ndarray | None = None, high: float | np.ndarray | None = None) -> None:
        if (low is None) != (high is None):
            raise ValueError("Pass both `low` and `high` to a task sampler, or neither (to use the env's task_space).")
        if low is not None and _below_or_unknown(low, high) is False:
            raise ValueError(
                f"{type(self).__name__}: low={low!r} must be strictly below high={high!r} in every dimension (or equal to "
                "it, to fix that dimension)."
            )
        self.low = low
        self.high = high
        self.task_space: spaces.Box | None = None
        self.rng: np.random.Generator | None = None

    @property
    def is_bound(self) -> bool:
        """Whether the sampler knows its task box."""
        return self.task_space is not None

    def bind(self, env_task_space: spaces.Box) -> None:
        """
        Fix the task box: ``[low, high]`` if given, else the env's ``task_space``; builds the learned state.

        :param env_task_space: the env's task space
        """
        if not isinstance(env_task_space, spaces.Box):
            raise ValueError(f"Task samplers need a Box task space, got {env_task_space!r}.")
        if self.is_bound:
            assert self.task_space is not None
            if self.task_space.shape != env_task_space.shape:
                raise ValueError(
                    f"This {type(self).__name__} samples tasks of shape {self.task_space.shape}, but the env's tasks "
                    f"have shape {env_task_space.shape}."
                )
            return
        low, high = (env_task_space.low, env_task_space.high) if self.low is None else (self.low, self.high)
        self.task_space = make_task_space(low, high, env_task_space.shape, zero_width=True)  # type: ignore[arg-type]
        self._setup()

    def check_unused(self, env_task_space: spaces.Box) -> None:
        """
        :raises ValueError: if the sampler already took its box from another env than one of ``env_task_space``
            (a second model given the first one's sampler would train on the first one's box)
        """
        box = self.task_space
        if (
            self.low is None
            and box is not None
            and (box.low.tolist(), box.high.tolist())
            != (
                env_task_space.low.tolist(),
                env_task_space.high.tolist(),
            )
        ):
            raise ValueError(
                f"This {type(self).__name__} is bound to the task box [{box.low}, {box.high}] of the env it was first used "
                f"with, not this env's [{env_task_space.low}, {env_task_space.high}]; a sampler holds one model's "
                "curriculum: give this model a new sampler (or copy.deepcopy(sampler) to start from that state)."
            )

    def seed(self, seed: int | None = None) -> None:
        """Reset the sampler's random generator."""
        self.rng = np.random.default_rng(seed)

    def _setup(self) -> None:  # noqa: B027 (optional hook)
        """Build the state that depends on the task box (networks, particles); nothing for uniform sampling."""

    def _require_flat_task_space(self) -> int:
        """:return: the task dimension; :raises ValueError: unless the bound task space is 1-D (a teacher's box)"""
        assert self.task_space is not None
        if len(self.task_space.shape) != 1:
            raise ValueError(f"{type(self).__name__} needs a flat (1-D) Box task space, got shape {self.task_space.shape}.")
        return self.task_space.shape[0]

    def _check_ready(self) -> spaces.Box:
        if self.task_space is None:
            raise RuntimeError(f"{type(self).__name__} is not bound to a task space; wrap an env with it first.")
        if self.rng is None:
            self.seed()
        return self.task_space

    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        """:return: ``tasks`` mapped from the task box to ``[0, 1]^d`` (where teachers keep their state); 0.5 in a
        zero-width dimension, whose every unit value maps back to its one task value"""
        assert self.task_space is not None
        low, width = self.task_space.low.astype(np.float64), (self.task_space.high - self.task_space.low).astype(np.float64)
        offset = np.asarray(tasks, dtype=np.float64) - low
        return np.divide(offset, width, out=np.full(np.broadcast(offset, width).shape, 0.5), where=width > 0)

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """:return: points of ``[0, 1]^d`` mapped to the task box, float64"""
        assert self.task_space is not None
        low, high = self.task_space.low.astype(np.float64), self.task_space.high.astype(np.float64)
        return low + (high - low) * np.asarray(unit, dtype=np.float64)

    @abstractmethod
    def sample_tasks(self, n: int) -> np.ndarray:
        """
        :param n: number of tasks
        :return: ``[n, *task_shape]`` float64 tasks
        """

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """
        Feedback after a meta-iteration (curriculum learning).

        :param tasks: the tasks returned by the last ``sample_tasks``
        :param pre_episodes: pre-adaptation episodes of those tasks
        :param post_episodes: post-adaptation episodes of those tasks
        :return: statistics to log (key -> number)
        """
        return {}

    def sampling_state(self) -> dict[str, Any]:
        """
        :return: a copy of everything :meth:`sample_tasks` changes (RNG states, particle positions...): MAML takes it
            before sampling and hands it to :meth:`restore_sampling_state` when a callback cancels the iteration, so
            that a stopped run resumes exactly where an uninterrupted one would be. Subclasses with more such state
            extend both methods.
        """
        return {"rng": None if self.rng is None else copy.deepcopy(self.rng.bit_generator.state)}

    def restore_sampling_state(self, state: dict[str, Any]) -> None:
        """Undo every :meth:`sample_tasks` since ``state = sampling_state()``."""
        if state["rng"] is None:
            self.rng = None
        else:
            if self.rng is None:
                self.seed()
            assert self.rng is not None
            self.rng.bit_generator.state = copy.deepcopy(state["rng"])

    def torch_state_names(self) -> list[str]:
        """:return: attributes of this sampler with a ``state_dict`` that must be saved with the model."""
        return []

    def __repr__(self) -> str:
        box = "env task_space" if self.low is None else f"[{self.low}, {self.high}]"
        return f"{type(self).__name__}({box})"
