"""The teacher benchmark's harness: does a task sampler find the tasks that score best, with no MAML involved?

Each scenario is a synthetic task score of known shape over the normalised task box ``[0, 1]^d``: a static bump
(1D, 2D, 3D, off-centre), a noisy bump, two bumps of different heights, and a bump that jumps every
:data:`MOVE_EVERY` updates (a learner whose weak region moves). A sampler gets it through its own interface:
``sample_tasks(n)``, then ``update(tasks, pre, post)`` with a one-step fake episode per task; for Meta-ADR a
:class:`SyntheticScore` stands in for the discriminator, so the proposals, their assignment to tasks, the rewards'
averaging and the SVPG step are the package's own code. ``benchmarks/teacher.py`` runs it over samplers and seeds
and prints the table; the tests run short versions.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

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


SCENARIOS = {
    "bump-1d": Scenario(1, ((0.8,),)),
    "bump-2d": Scenario(2, ((0.8, 0.3),)),
    "bump-3d": Scenario(3, ((0.8, 0.3, 0.7),)),
    "noisy-bump-2d": Scenario(2, ((0.8, 0.3),), noise=0.2),
    "two-bumps-2d": Scenario(2, ((0.8, 0.25), (0.2, 0.75)), heights=(1.0, 0.6), width=0.15),
    "moving-2d": Scenario(2, ((0.8, 0.3), (0.2, 0.7), (0.7, 0.8), (0.3, 0.2)), moving=True, updates=4 * MOVE_EVERY),
}


class SyntheticScore:
    """
    Stands in for Meta-ADR's discriminator: the reward of a task's "post-adaptation transitions" is its score.

    :param scenario: the score
    :param seed: seed of the score's noise
    """

    def __init__(self, scenario: Scenario, seed: int) -> None:
        self.scenario = scenario
        #: the update the scores are of (set by the caller before each update)
        self.update = 0
        self.rng = np.random.default_rng(seed)

    def reward(self, transitions: tuple[th.Tensor, th.Tensor, th.Tensor]) -> float:
        """:return: the score of the task whose transitions these are"""
        # The fake episodes carry their task as the observation of their single step.
        return float(self.scenario.score(transitions[0][:1].double().numpy(), self.update, self.rng)[0])

    def accuracy(self, pre: Any, post: Any) -> float:
        """:return: NaN: there is nothing to tell apart"""
        return float("nan")

    def train(self, pre: Any, post: Any, n_updates: int) -> dict[str, float]:
        """Nothing to train: :return: a zero loss"""
        return {"loss": 0.0}


def fake_episodes(tasks: np.ndarray) -> EpisodeBatch:
    """:return: one one-step episode per task whose observation is the task."""
    n, d = tasks.shape
    observations = th.as_tensor(tasks, dtype=th.float32).reshape(n, 1, 1, d)
    return EpisodeBatch(tasks, observations, th.zeros(n, 1, 1, 1), th.zeros(n, 1, 1), observations, th.ones(n, 1, 1))


def run_teacher(sampler: TaskSampler, scenario: Scenario, seed: int, n_tasks: int) -> dict[str, np.ndarray]:
    """
    Feed ``scenario``'s scores to ``sampler`` for ``scenario.updates`` updates.

    :param sampler: an unbound sampler (bound here to ``[0, 1]^dim``)
    :param scenario: the task score
    :param seed: seed of the sampler and of the score's noise
    :param n_tasks: tasks sampled per update
    :return: per-update metrics over the proposed tasks (arrays of length ``updates``): ``mean_error``, the
        distance of their mean to the best point; ``distance``, their mean distance to it; ``inside``, the fraction
        within :data:`INSIDE_RADIUS` of it; ``spread``, their mean per-dimension std; ``particle_distance``, for
        Meta-ADR the particles' mean pairwise distance in the box (NaN for other samplers)
    """
    sampler.bind(spaces.Box(0.0, 1.0, (scenario.dim,)))
    sampler.seed(seed)
    score = SyntheticScore(scenario, seed + 10_000)
    if isinstance(sampler, MetaADR):
        sampler.discriminator = score  # type: ignore[assignment]
    metrics: dict[str, list[float]] = {k: [] for k in ("mean_error", "distance", "inside", "spread", "particle_distance")}
    for update in range(scenario.updates):
        score.update = update
        tasks = sampler.sample_tasks(n_tasks)
        batch = fake_episodes(tasks)
        sampler.update(tasks, batch, batch)
        distances = np.linalg.norm(tasks - scenario.best(update), axis=1)
        metrics["mean_error"].append(float(np.linalg.norm(tasks.mean(axis=0) - scenario.best(update))))
        metrics["distance"].append(float(distances.mean()))
        metrics["inside"].append(float((distances < INSIDE_RADIUS).mean()))
        metrics["spread"].append(float(tasks.std(axis=0).mean()))
        if isinstance(sampler, MetaADR) and sampler.svpg is not None:
            positions = th.as_tensor(sampler.svpg.states)
            metrics["particle_distance"].append(float(pairwise_squared_distances(positions).sqrt().mean()))
        else:
            metrics["particle_distance"].append(float("nan"))
    return {k: np.array(v) for k, v in metrics.items()}


def recovery_updates(mean_error: np.ndarray, updates: int) -> list[float]:
    """:return: per jump of the target, the updates until the proposals' mean is first within 0.1 of it (nan: never)."""
    out = []
    for start in range(MOVE_EVERY, updates, MOVE_EVERY):
        hits = np.flatnonzero(mean_error[start : start + MOVE_EVERY] < INSIDE_RADIUS)
        out.append(float(hits[0]) if len(hits) else float("nan"))
    return out


def summarise(runs: list[dict[str, np.ndarray]], scenario: Scenario) -> dict[str, float]:
    """
    :param runs: :func:`run_teacher`'s metrics of each seed
    :param scenario: the scenario they ran
    :return: means over seeds of the metrics over the last 10 updates (for the moving target: before each jump);
        for the moving target also ``recovered`` (the fraction of jumps recovered from) and ``recovery_updates``
        (their median number of updates)
    """
    if scenario.moving:
        windows = [slice(end - 10, end) for end in range(MOVE_EVERY, scenario.updates + 1, MOVE_EVERY)]
    else:
        windows = [slice(scenario.updates - 10, scenario.updates)]
    summary = {
        key: float(np.nanmean([np.mean([r[key][w] for w in windows]) for r in runs]))
        if not all(np.isnan(r[key]).all() for r in runs)
        else float("nan")
        for key in runs[0]
    }
    if scenario.moving:
        recoveries = [x for r in runs for x in recovery_updates(r["mean_error"], scenario.updates)]
        summary["recovered"] = float(np.mean([not np.isnan(x) for x in recoveries]))
        summary["recovery_updates"] = float(np.nanmedian(recoveries)) if any(not np.isnan(x) for x in recoveries) else np.nan
    return summary
