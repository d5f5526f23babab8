"""Prioritized level replay adapted to continuous tasks: replay the seen tasks with the most to learn."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.task_scores import check_score, task_scores
from sb3_meta.utils.checks import check_count, check_finite_number, is_number

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch

#: the buffer index of a task drawn new from the box
NEW_TASK = -1


def replay_distribution(
    scores: np.ndarray, last_sampled: np.ndarray, now: int, temperature: float, staleness_coef: float
) -> np.ndarray:
    """
    PLR's replay distribution ``(1 - rho) P_S + rho P_C`` (Jiang et al. 2021, Eq. 1-2).

    :param scores: ``[m]`` the buffer's scores (higher: more worth replaying)
    :param last_sampled: ``[m]`` the update at which each task was last trained on
    :param now: the current update
    :param temperature: ``beta`` of the rank prioritisation ``h(S_i)^(1/beta)``, ``h = 1 / rank``
    :param staleness_coef: ``rho``, the weight of the staleness term ``P_C ~ now - last_sampled``
    :return: ``[m]`` replay probabilities
    """
    ranks = np.empty(len(scores))
    ranks[np.argsort(-scores, kind="stable")] = np.arange(1, len(scores) + 1)
    weights = (1.0 / ranks) ** (1.0 / temperature)
    by_score = weights / weights.sum()
    staleness = now - last_sampled.astype(np.float64)
    by_staleness = staleness / staleness.sum() if staleness.sum() > 0 else np.full(len(scores), 1 / len(scores))
    return (1 - staleness_coef) * by_score + staleness_coef * by_staleness


class PrioritizedTasks(TaskSampler):
    """
    Prioritized level replay (Jiang, Grefenstette, Rocktäschel, 2021) for a continuous task box: each task is, with
    probability ``replay_probability``, replayed from a buffer of seen tasks (drawn from :func:`replay_distribution`:
    rank-based priorities on their latest score, mixed with a staleness term), and otherwise drawn new, uniformly from
    the box. After the meta-iteration, a replayed task's score is replaced by its new one; a new task enters the
    buffer, taking the place of the lowest-scored task once the buffer is full (if it scores higher). PLR scores
    levels by an estimate of regret (the positive value loss); for MAML the natural scores are what one inner step
    buys on the task (``"gain"``, the default) or the post-adaptation regret (``"regret"``). Replay starts once the
    buffer holds a task.

    Paper: https://arxiv.org/abs/2010.03934 (Jiang et al., "Prioritized Level Replay", ICML 2021); the continuous
    adaptation (a bounded buffer of seen tasks instead of a finite level set, a fixed replay probability) follows
    Robust PLR (Jiang et al., NeurIPS 2021).

    :param replay_probability: probability that a task is replayed from the buffer rather than drawn new
    :param buffer_size: most tasks kept in the buffer
    :param score: ``"gain"`` (post - pre return), ``"regret"`` (minus the post-adaptation return) or ``"post"`` (see
        :func:`~sb3_meta.samplers.task_scores.task_scores`); higher scores are replayed more
    :param temperature: ``beta`` of the rank prioritisation (the paper: 0.1)
    :param staleness_coef: ``rho``, weight of the staleness term (the paper: 0.1)
    :param low: lower bound of the task box (``None``: the env's ``task_space``)
    :param high: upper bound, likewise
    """

    def __init__(
        self,
        replay_probability: float = 0.5,
        buffer_size: int = 200,
        score: str = "gain",
        temperature: float = 0.1,
        staleness_coef: float = 0.1,
        low: float | np.ndarray | None = None,
        high: float | np.ndarray | None = None,
    ) -> None:
        super().__init__(low, high)
        for name, value in (("replay_probability", replay_probability), ("staleness_coef", staleness_coef)):
            if not is_number(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"PrioritizedTasks {name} must be a number in [0, 1], got {value!r}.")
        check_count("buffer_size", buffer_size, owner="PrioritizedTasks")
        check_finite_number("temperature", temperature, above=0, owner="PrioritizedTasks")
        self.replay_probability = float(replay_probability)
        self.buffer_size = int(buffer_size)
        self.score = check_score(score)
        self.temperature = float(temperature)
        self.staleness_coef = float(staleness_coef)
        #: the buffer: tasks (unit box), their latest scores, and the update at which each was last trained on
        self.buffer_tasks = np.zeros((0, 0))
        self.buffer_scores = np.zeros(0)
        self.buffer_last_sampled = np.zeros(0, dtype=np.int64)
        self._drawn: np.ndarray = np.zeros(0, dtype=np.int64)
        self.iteration = 0
        #: tasks of every completed meta-iteration (task units), for plots of the curriculum
        self.history: list[np.ndarray] = []

    def _setup(self) -> None:
        self.buffer_tasks = np.zeros((0, self._require_flat_task_space()))

    def replay_probabilities(self) -> np.ndarray:
        """:return: ``[len(buffer)]`` the probability of replaying each buffered task, given that one is replayed"""
        return replay_distribution(
            self.buffer_scores, self.buffer_last_sampled, self.iteration, self.temperature, self.staleness_coef
        )

    def sample_tasks(self, n: int) -> np.ndarray:
        task_space = self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None
        unit = self.rng.uniform(0.0, 1.0, size=(n, task_space.shape[0]))
        drawn = np.full(n, NEW_TASK, dtype=np.int64)
        if len(self.buffer_scores):
            replay = self.rng.uniform(size=n) < self.replay_probability
            indices = self.rng.choice(len(self.buffer_scores), size=n, p=self.replay_probabilities())
            drawn[replay] = indices[replay]
            unit[replay] = self.buffer_tasks[indices[replay]]
        self._drawn = drawn
        return self.from_unit(unit)

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """Rescore the replayed tasks, offer the new ones to the buffer."""
        if len(self._drawn) != len(tasks):
            raise RuntimeError("PrioritizedTasks.update needs the tasks of the last sample_tasks call.")
        scores = task_scores(self.score, pre_episodes, post_episodes)
        replayed = self._drawn != NEW_TASK
        for index in np.unique(self._drawn[replayed]):
            # A task replayed twice in one iteration gets the mean of its two scores.
            self.buffer_scores[index] = scores[self._drawn == index].mean()
            self.buffer_last_sampled[index] = self.iteration
        for task, value in zip(self.to_unit(tasks)[~replayed], scores[~replayed]):
            self._offer(task, float(value))
        stats: dict[str, Any] = {
            "curriculum/replay_fraction": float(replayed.mean()),
            "curriculum/buffer_size": len(self.buffer_scores),
            "curriculum/buffer_score_mean": float(self.buffer_scores.mean()),
            "curriculum/task_spread": float(self.to_unit(tasks).std(axis=0).mean()),
        }
        self._drawn = np.zeros(0, dtype=np.int64)
        self.history.append(np.array(tasks, dtype=float))
        self.iteration += 1
        return stats

    def _offer(self, task: np.ndarray, value: float) -> None:
        if len(self.buffer_scores) < self.buffer_size:
            self.buffer_tasks = np.vstack([self.buffer_tasks, task])
            self.buffer_scores = np.append(self.buffer_scores, value)
            self.buffer_last_sampled = np.append(self.buffer_last_sampled, self.iteration)
            return
        weakest = int(np.argmin(self.buffer_scores))
        if value > self.buffer_scores[weakest]:
            self.buffer_tasks[weakest], self.buffer_scores[weakest] = task, value
            self.buffer_last_sampled[weakest] = self.iteration

    def sampling_state(self) -> dict[str, Any]:
        state = super().sampling_state()
        state["drawn"] = copy.deepcopy(self._drawn)
        return state

    def restore_sampling_state(self, state: dict[str, Any]) -> None:
        super().restore_sampling_state(state)
        self._drawn = copy.deepcopy(state["drawn"])

    def __repr__(self) -> str:
        return (
            f"PrioritizedTasks(replay_probability={self.replay_probability}, buffer_size={self.buffer_size}, "
            f"score={self.score!r})"
        )
