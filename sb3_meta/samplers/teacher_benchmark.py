"""The teacher benchmark's harness: does a task sampler find the tasks worth training on, with no MAML involved?

Two kinds of scenario over the normalised task box ``[0, 1]^d``. A :class:`Scenario` is a synthetic task score of
known shape: a static bump (1D, 2D, 3D, off-centre), a noisy bump, two bumps of different heights, and a bump that
jumps every :data:`MOVE_EVERY` updates (a learner whose weak region moves); its metric is how close the proposals
come to the best point. A :class:`FrontierScenario` is a simulated student in the manner of TeachMyAgent's
(Romac et al. 2021): it masters a small region at first and can learn only tasks next to what it masters, so that
training far from that frontier teaches nothing; its metric is the share of a test set mastered.

A sampler gets either through its own interface: ``sample_tasks(n)``, then ``update(tasks, pre, post)`` with a
one-step fake episode per task whose rewards are the task's pre- and post-adaptation returns (0 and the score for a
:class:`Scenario`; the student's competence before and after the update for a :class:`FrontierScenario`). For
Meta-ADR a :class:`SyntheticScore` stands in for the discriminator and rewards each task with its post - pre gain,
so the proposals, their assignment to tasks, the rewards' averaging and the SVPG step are the package's own code.
``benchmarks/teacher.py`` runs it over samplers and seeds and prints the table; the tests run short versions.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from scipy.spatial.distance import cdist

from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.svpg import pairwise_squared_distances

#: a proposal within this distance of the best point is "inside"
INSIDE_RADIUS = 0.1
#: updates between two jumps of a moving scenario's bump
MOVE_EVERY = 100


@dataclasses.dataclass(frozen=True)
class Scenario:
    """
    A task score ``sum_k height_k exp(-||x - centre_k||^2 / (2 width^2)) + noise``; the best point is the centre of
    the highest bump. With ``moving``, one bump jumps to the next of ``centres`` every :data:`MOVE_EVERY` updates.

    :param dim: dimension of the task box
    :param centres: the bumps' centres in ``[0, 1]^dim`` (with ``moving``: the positions of the one bump in turn)
    :param heights: the bumps' heights (ignored with ``moving``: 1)
    :param width: the bumps' width
    :param noise: standard deviation of the Gaussian noise added to each score
    :param moving: one bump that jumps every :data:`MOVE_EVERY` updates
    :param updates: updates of a run
    """

    dim: int
    centres: tuple[tuple[float, ...], ...]
    heights: tuple[float, ...] = (1.0,)
    width: float = 0.25
    noise: float = 0.0
    moving: bool = False
    updates: int = 200

    def active(self, update: int) -> tuple[np.ndarray, np.ndarray]:
        """:return: ``[k, d]`` centres and ``[k]`` heights of the bumps at ``update``."""
        if self.moving:
            return np.array([self.centres[(update // MOVE_EVERY) % len(self.centres)]]), np.ones(1)
        return np.array(self.centres), np.array(self.heights)

    def best(self, update: int) -> np.ndarray:
        """:return: ``[d]`` the best point at ``update``: the centre of the highest bump."""
        centres, heights = self.active(update)
        return centres[int(np.argmax(heights))]

    def score(self, tasks: np.ndarray, update: int, rng: np.random.Generator) -> np.ndarray:
        """
        :param tasks: ``[n, d]`` tasks in the normalised box
        :param update: the update (where the bumps are)
        :param rng: the noise's generator
        :return: ``[n]`` the tasks' scores
        """
        centres, heights = self.active(update)
        squared = ((tasks[:, None, :] - centres[None]) ** 2).sum(-1)
        clean = (heights * np.exp(-squared / (2 * self.width**2))).sum(-1)
        return clean + self.noise * rng.standard_normal(len(tasks))


@dataclasses.dataclass(frozen=True)
class FrontierScenario:
    """
    A student whose competence ``m`` over a grid of ``cells^dim`` cells is 1 within ``start_radius`` of ``start`` and 0
    elsewhere at first. A task trains the cells within ``practice_radius`` of it that are learnable (within ``reach``
    of a mastered cell, ``m >= mastery``): ``m += rate (1 - m)``. A task's return is the competence of its cell plus
    Gaussian noise; the test set is every cell's centre.

    :param dim: dimension of the task box
    :param cells: cells per dimension
    :param start: the centre of the region mastered at first
    :param start_radius: its radius
    :param reach: how far from a mastered cell a cell is learnable
    :param practice_radius: the cells a task trains
    :param rate: the learning rate of a practised cell
    :param mastery: competence at which a cell counts as mastered
    :param noise: standard deviation of the returns' noise
    :param updates: updates of a run
    """

    dim: int = 2
    cells: int = 20
    start: tuple[float, ...] = (0.1, 0.1)
    start_radius: float = 0.15
    reach: float = 0.1
    practice_radius: float = 0.06
    rate: float = 0.2
    mastery: float = 0.8
    noise: float = 0.05
    updates: int = 100


class Student:
    """
    The learner of a :class:`FrontierScenario`.

    :param scenario: its settings
    :param rng: generator of the returns' noise
    """

    def __init__(self, scenario: FrontierScenario, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.rng = rng
        axes = [(np.arange(scenario.cells) + 0.5) / scenario.cells] * scenario.dim
        #: ``[cells^dim, dim]`` the cells' centres, the test set
        self.centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, scenario.dim)
        start = np.linalg.norm(self.centres - np.array(scenario.start), axis=1) <= scenario.start_radius
        #: ``[cells^dim]`` competence per cell
        self.competence = start.astype(np.float64)

    def cell_of(self, tasks: np.ndarray) -> np.ndarray:
        """:return: ``[n]`` the index of each task's cell"""
        index = np.clip((tasks * self.scenario.cells).astype(int), 0, self.scenario.cells - 1)
        return np.ravel_multi_index(tuple(index.T), (self.scenario.cells,) * self.scenario.dim)

    def learnable(self) -> np.ndarray:
        """:return: ``[cells^dim]`` whether each cell is within ``reach`` of a mastered cell"""
        mastered = self.centres[self.competence >= self.scenario.mastery]
        if len(mastered) == 0:
            return np.zeros(len(self.centres), dtype=bool)
        return cdist(self.centres, mastered).min(axis=1) <= self.scenario.reach + 1e-12

    def train(self, tasks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Practise ``tasks``.

        :return: ``[n]`` pre- and post-practice returns of the tasks
        """
        cells = self.cell_of(tasks)
        noise = self.scenario.noise * self.rng.standard_normal((2, len(tasks)))
        pre = self.competence[cells] + noise[0]
        learnable = self.learnable()
        for task in tasks:
            near = np.linalg.norm(self.centres - task, axis=1) <= self.scenario.practice_radius
            trained = near & learnable
            self.competence[trained] += self.scenario.rate * (1.0 - self.competence[trained])
        return pre, self.competence[cells] + noise[1]

    def mastered(self) -> float:
        """:return: the share of the test set mastered"""
        return float((self.competence >= self.scenario.mastery).mean())


SCENARIOS = {
    "bump-1d": Scenario(1, ((0.8,),)),
    "bump-2d": Scenario(2, ((0.8, 0.3),)),
    "bump-3d": Scenario(3, ((0.8, 0.3, 0.7),)),
    "noisy-bump-2d": Scenario(2, ((0.8, 0.3),), noise=0.2),
    "two-bumps-2d": Scenario(2, ((0.8, 0.25), (0.2, 0.75)), heights=(1.0, 0.6), width=0.15),
    "moving-2d": Scenario(2, ((0.8, 0.3), (0.2, 0.7), (0.7, 0.8), (0.3, 0.2)), moving=True, updates=4 * MOVE_EVERY),
    "frontier-2d": FrontierScenario(),
}


class SyntheticScore:
    """
    Stands in for Meta-ADR's discriminator: a task's reward is its post - pre gain, which the fake post-adaptation
    episodes carry as their action (see :func:`fake_episodes`).
    """

    def reward(self, transitions: tuple[th.Tensor, th.Tensor, th.Tensor]) -> float:
        """:return: the gain of the task whose transitions these are"""
        return float(transitions[1].reshape(-1)[0])

    def accuracy(self, pre: Any, post: Any) -> float:
        """:return: NaN: there is nothing to tell apart"""
        return float("nan")

    def train(self, pre: Any, post: Any, n_updates: int) -> dict[str, float]:
        """Nothing to train: :return: a zero loss"""
        return {"loss": 0.0}


def fake_episodes(tasks: np.ndarray, returns: np.ndarray | None = None, actions: np.ndarray | None = None) -> EpisodeBatch:
    """
    :param tasks: ``[n, d]`` tasks
    :param returns: ``[n]`` each episode's reward (its return); zeros if ``None``
    :param actions: ``[n]`` each episode's (one-dimensional) action; zeros if ``None``
    :return: one one-step episode per task whose observation is the task
    """
    n, d = tasks.shape
    observations = th.as_tensor(tasks, dtype=th.float32).reshape(n, 1, 1, d)
    rewards = th.zeros(n, 1, 1) if returns is None else th.as_tensor(returns, dtype=th.float32).reshape(n, 1, 1)
    action = th.zeros(n, 1, 1, 1) if actions is None else th.as_tensor(actions, dtype=th.float32).reshape(n, 1, 1, 1)
    return EpisodeBatch(tasks, observations, action, rewards, observations, th.ones(n, 1, 1))


def run_teacher(sampler: TaskSampler, scenario: Scenario | FrontierScenario, seed: int, n_tasks: int) -> dict[str, np.ndarray]:
    """
    Feed ``scenario``'s returns to ``sampler`` for ``scenario.updates`` updates.

    :param sampler: an unbound sampler (bound here to ``[0, 1]^dim``)
    :param scenario: the task score or the student
    :param seed: seed of the sampler and of the returns' noise
    :param n_tasks: tasks sampled per update
    :return: per-update metrics over the proposed tasks (arrays of length ``updates``): ``mean_error``, the
        distance of their mean to the best point; ``distance``, their mean distance to it; ``inside``, the fraction
        within :data:`INSIDE_RADIUS` of it (for a student: the fraction on learnable, not yet mastered cells);
        ``spread``, their mean per-dimension std; ``particle_distance``, for Meta-ADR the particles' mean pairwise
        distance in the box; ``mastered``, for a student the share of the test set mastered (NaN where undefined)
    """
    sampler.bind(spaces.Box(0.0, 1.0, (scenario.dim,)))
    sampler.seed(seed)
    rng = np.random.default_rng(seed + 10_000)
    student = Student(scenario, rng) if isinstance(scenario, FrontierScenario) else None
    if isinstance(sampler, MetaADR):
        sampler.discriminator = SyntheticScore()  # type: ignore[assignment]
    keys = ("mean_error", "distance", "inside", "spread", "particle_distance", "mastered")
    metrics: dict[str, list[float]] = {k: [] for k in keys}
    nan = float("nan")
    for update in range(scenario.updates):
        tasks = sampler.sample_tasks(n_tasks)
        if student is None:
            assert isinstance(scenario, Scenario)
            pre, post = np.zeros(len(tasks)), scenario.score(tasks, update, rng)
            distances = np.linalg.norm(tasks - scenario.best(update), axis=1)
            metrics["mean_error"].append(float(np.linalg.norm(tasks.mean(axis=0) - scenario.best(update))))
            metrics["distance"].append(float(distances.mean()))
            metrics["inside"].append(float((distances < INSIDE_RADIUS).mean()))
            metrics["mastered"].append(nan)
        else:
            cells = student.cell_of(tasks)
            on_frontier = student.learnable()[cells] & (student.competence[cells] < student.scenario.mastery)
            pre, post = student.train(tasks)
            metrics["mean_error"].append(nan)
            metrics["distance"].append(nan)
            metrics["inside"].append(float(on_frontier.mean()))
            metrics["mastered"].append(student.mastered())
        sampler.update(tasks, fake_episodes(tasks, pre), fake_episodes(tasks, post, actions=post - pre))
        metrics["spread"].append(float(tasks.std(axis=0).mean()))
        if isinstance(sampler, MetaADR) and sampler.svpg is not None:
            positions = th.as_tensor(sampler.svpg.states)
            metrics["particle_distance"].append(float(pairwise_squared_distances(positions).sqrt().mean()))
        else:
            metrics["particle_distance"].append(nan)
    return {k: np.array(v) for k, v in metrics.items()}


def recovery_updates(mean_error: np.ndarray, updates: int) -> list[float]:
    """:return: per jump of the target, the updates until the proposals' mean is first within 0.1 of it (nan: never)."""
    out = []
    for start in range(MOVE_EVERY, updates, MOVE_EVERY):
        hits = np.flatnonzero(mean_error[start : start + MOVE_EVERY] < INSIDE_RADIUS)
        out.append(float(hits[0]) if len(hits) else float("nan"))
    return out


def summarise(runs: list[dict[str, np.ndarray]], scenario: Scenario | FrontierScenario) -> dict[str, float]:
    """
    :param runs: :func:`run_teacher`'s metrics of each seed
    :param scenario: the scenario they ran
    :return: means over seeds of the metrics over the last 10 updates (for the moving target: before each jump);
        for the moving target also ``recovered`` (the fraction of jumps recovered from) and ``recovery_updates``
        (their median number of updates)
    """
    moving = isinstance(scenario, Scenario) and scenario.moving
    if moving:
        windows = [slice(end - 10, end) for end in range(MOVE_EVERY, scenario.updates + 1, MOVE_EVERY)]
    else:
        windows = [slice(scenario.updates - 10, scenario.updates)]
    summary = {
        key: float(np.nanmean([np.mean([r[key][w] for w in windows]) for r in runs]))
        if not all(np.isnan(r[key]).all() for r in runs)
        else float("nan")
        for key in runs[0]
    }
    if moving:
        recoveries = [x for r in runs for x in recovery_updates(r["mean_error"], scenario.updates)]
        summary["recovered"] = float(np.mean([not np.isnan(x) for x in recoveries]))
        summary["recovery_updates"] = float(np.nanmedian(recoveries)) if any(not np.isnan(x) for x in recoveries) else np.nan
    return summary
