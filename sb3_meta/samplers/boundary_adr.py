"""Automatic domain randomisation: a task box that grows where the learner does well at its boundaries."""

from __future__ import annotations

import copy
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.task_scores import check_score, task_scores
from sb3_meta.utils.checks import check_count, is_number

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch

#: the boundary a task was pinned to: (dimension, 0 for the low side or 1 for the high side); (-1, -1) for none
NOT_PINNED = (-1, -1)
#: the thresholds an error message shows as an example: Navigation2D's (see :data:`sb3_meta.presets.BOUNDARY_ADR_THRESHOLDS`)
EXAMPLE_THRESHOLDS = {"threshold_low": -80.0, "threshold_high": -40.0}


class BoundaryADR(TaskSampler):
    """
    ADR as in OpenAI et al. (2019), Sec. 5 and Algorithm 1: tasks are uniform in a box ``[phi_L, phi_H]`` that starts
    as the single point ``initial_task``. With probability ``boundary_probability`` a task has one dimension, chosen
    uniformly, pinned to its low or high boundary; its score goes to that boundary's buffer. When a buffer holds
    ``buffer_size`` scores, their mean decides: at least ``threshold_high`` moves the boundary outwards by ``step``,
    at most ``threshold_low`` moves it inwards by ``step``; then the buffer is emptied. Boundaries stay inside the
    task space and never cross ``initial_task``. A zero-width dimension of the task space (Meta-World's boxes have
    some) is never pinned: all its tasks are one value, so its boundaries have nothing to learn.

    Paper: https://arxiv.org/abs/1910.07113 (OpenAI, "Solving Rubik's Cube with a Robot Hand", 2019).

    :param threshold_low: mean boundary score at or below which the boundary shrinks (in the score's units, e.g. the
        env's post-adaptation return); required: the presets of :mod:`sb3_meta.presets` give the command line and run
        configs a value per family (:data:`~sb3_meta.presets.BOUNDARY_ADR_THRESHOLDS`)
    :param threshold_high: mean boundary score at or above which the boundary grows (> ``threshold_low``); required
    :param initial_task: the task the box starts from, in task units (``None``: the centre of the task space)
    :param step: how far a boundary moves, as a fraction of the task space's width in that dimension
    :param boundary_probability: probability that a task is pinned to a boundary (the paper: 0.5)
    :param buffer_size: scores a boundary collects before it moves (the paper's ``m``)
    :param score: ``"post"`` (post-adaptation return), ``"gain"`` or ``"regret"`` (see
        :func:`~sb3_meta.samplers.task_scores.task_scores`); the thresholds are in its units
    :param low: lower bound of the task space (``None``: the env's ``task_space``)
    :param high: upper bound, likewise
    """

    def __init__(
        self,
        threshold_low: float | None = None,
        threshold_high: float | None = None,
        initial_task: float | np.ndarray | None = None,
        step: float = 0.05,
        boundary_probability: float = 0.5,
        buffer_size: int = 10,
        score: str = "post",
        low: float | np.ndarray | None = None,
        high: float | np.ndarray | None = None,
    ) -> None:
        super().__init__(low, high)
        if threshold_low is None or threshold_high is None:
            # Keyword defaults only so that this one line replaces Python's "missing 2 required positional arguments".
            raise ValueError(
                "BoundaryADR needs threshold_low and threshold_high, the mean boundary scores (in the env's returns for "
                'score="post") at which a boundary shrinks and grows; give both, e.g. '
                f"{json.dumps(EXAMPLE_THRESHOLDS)} (Navigation2D's)."
            )
        if not (is_number(threshold_low) and is_number(threshold_high) and threshold_low < threshold_high):
            raise ValueError(
                f"BoundaryADR needs numbers threshold_low < threshold_high, got {threshold_low!r} and {threshold_high!r}."
            )
        if not is_number(step) or not 0.0 < step <= 1.0:
            raise ValueError(f"BoundaryADR step must be a fraction of the box width in (0, 1], got {step!r}.")
        if not is_number(boundary_probability) or not 0.0 < boundary_probability <= 1.0:
            raise ValueError(f"BoundaryADR boundary_probability must be in (0, 1], got {boundary_probability!r}.")
        check_count("buffer_size", buffer_size, owner="BoundaryADR")
        self.threshold_low = float(threshold_low)
        self.threshold_high = float(threshold_high)
        self.initial_task = initial_task
        self.step = float(step)
        self.boundary_probability = float(boundary_probability)
        self.buffer_size = int(buffer_size)
        self.score = check_score(score)
        #: the box, in the unit box of the task space
        self.box_low = np.zeros(0)
        self.box_high = np.zeros(0)
        self._origin = np.zeros(0)
        #: scores collected at each boundary: ``buffers[dim][side]``
        self.buffers: list[list[list[float]]] = []
        self._pinned: list[tuple[int, int]] = []
        self.iteration = 0
        #: tasks of every completed meta-iteration (task units), for plots of the curriculum
        self.history: list[np.ndarray] = []

    def _setup(self) -> None:
        dim = self._require_flat_task_space()
        assert self.task_space is not None
        if self.initial_task is None:
            origin = np.full(dim, 0.5)
        else:
            try:
                point = np.broadcast_to(np.asarray(self.initial_task, dtype=np.float64), (dim,))
            except ValueError:
                raise ValueError(
                    f"BoundaryADR initial_task must be a number or {dim} numbers, got {self.initial_task!r}."
                ) from None
            if not np.all((point >= self.task_space.low) & (point <= self.task_space.high)):
                raise ValueError(
                    f"BoundaryADR initial_task {point.tolist()} lies outside the task space "
                    f"[{self.task_space.low.tolist()}, {self.task_space.high.tolist()}]."
                )
            origin = self.to_unit(point)
        self._origin = origin
        self.box_low, self.box_high = origin.copy(), origin.copy()
        self.buffers = [[[], []] for _ in range(dim)]

    def sample_tasks(self, n: int) -> np.ndarray:
        self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None
        dim = len(self.box_low)
        unit = self.rng.uniform(self.box_low, self.box_high, size=(n, dim))
        pinned = self.rng.uniform(size=n) < self.boundary_probability
        live = self._live_dims()
        if len(live):
            dims = live[self.rng.integers(len(live), size=n)]
        else:
            dims, pinned = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
        sides = self.rng.integers(2, size=n)
        self._pinned = []
        for i in range(n):
            if pinned[i]:
                unit[i, dims[i]] = (self.box_low, self.box_high)[sides[i]][dims[i]]
                self._pinned.append((int(dims[i]), int(sides[i])))
            else:
                self._pinned.append(NOT_PINNED)
        return self.from_unit(unit)

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """Add the pinned tasks' scores to their boundaries' buffers and move the boundaries whose buffer is full."""
        if len(self._pinned) != len(tasks):
            raise RuntimeError("BoundaryADR.update needs the tasks of the last sample_tasks call.")
        scores = task_scores(self.score, pre_episodes, post_episodes)
        moved = 0
        for (dim, side), value in zip(self._pinned, scores):
            if dim < 0:
                continue
            buffer = self.buffers[dim][side]
            buffer.append(float(value))
            if len(buffer) >= self.buffer_size:
                moved += self._move(dim, side, float(np.mean(buffer)))
                buffer.clear()
        self._pinned = []
        self.history.append(np.array(tasks, dtype=float))
        self.iteration += 1
        stats: dict[str, Any] = {"curriculum/boundaries_moved": moved}
        box_low, box_high = self.from_unit(self.box_low), self.from_unit(self.box_high)
        for dim in range(len(self.box_low)):
            stats[f"curriculum/box_low_{dim}"] = float(box_low[dim])
            stats[f"curriculum/box_high_{dim}"] = float(box_high[dim])
        stats["curriculum/box_volume"] = float(np.prod((self.box_high - self.box_low)[self._live_dims()]))
        return stats

    def _live_dims(self) -> np.ndarray:
        """:return: the dimensions of non-zero width, which boundaries are pinned to and the box volume spans"""
        assert self.task_space is not None
        return np.flatnonzero(self.task_space.high > self.task_space.low)

    def _move(self, dim: int, side: int, mean_score: float) -> int:
        """:return: 1 if the boundary moved"""
        direction = 1 if mean_score >= self.threshold_high else -1 if mean_score <= self.threshold_low else 0
        if direction == 0:
            return 0
        if side == 0:
            self.box_low[dim] = float(np.clip(self.box_low[dim] - direction * self.step, 0.0, self._origin[dim]))
        else:
            self.box_high[dim] = float(np.clip(self.box_high[dim] + direction * self.step, self._origin[dim], 1.0))
        return 1

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """:return: the current box's low and high corners, in task units"""
        return self.from_unit(self.box_low), self.from_unit(self.box_high)

    def sampling_state(self) -> dict[str, Any]:
        state = super().sampling_state()
        state["pinned"] = copy.deepcopy(self._pinned)
        return state

    def restore_sampling_state(self, state: dict[str, Any]) -> None:
        super().restore_sampling_state(state)
        self._pinned = copy.deepcopy(state["pinned"])

    def __repr__(self) -> str:
        return f"BoundaryADR(threshold_low={self.threshold_low}, threshold_high={self.threshold_high}, step={self.step})"
