"""ALP-GMM: a Gaussian mixture over (task, absolute learning progress) that samples where progress is fastest."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.task_scores import check_score, task_scores
from sb3_meta.utils.checks import check_count, is_number

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch


def absolute_learning_progress(
    history_tasks: np.ndarray, history_scores: np.ndarray, tasks: np.ndarray, scores: np.ndarray
) -> np.ndarray:
    """
    ALP of each new (task, score): ``|score - score of the nearest task seen before|``, 0 with no history.

    :param history_tasks: ``[m, d]`` earlier tasks (unit box)
    :param history_scores: ``[m]`` their scores
    :param tasks: ``[n, d]`` new tasks (unit box)
    :param scores: ``[n]`` their scores
    :return: ``[n]`` absolute learning progress
    """
    if len(history_tasks) == 0:
        return np.zeros(len(tasks))
    squared = ((tasks[:, None, :] - history_tasks[None]) ** 2).sum(-1)
    return np.abs(scores - history_scores[squared.argmin(axis=1)])


class ALPGMM(TaskSampler):
    """
    ALP-GMM (Portelas et al., 2019): every task's absolute learning progress (ALP) is the change of its score from
    the nearest task seen before; a Gaussian mixture is fitted to the recent (task, ALP) points every ``fit_every``
    updates, its number of components chosen by AIC; tasks come from a component drawn with probability
    proportional to its mean ALP, or with probability ``random_task_ratio`` uniformly from the box. Before the first
    fit, every task is uniform. ALP is divided by the range of scores seen so far, so that one mixture fits tasks and
    progress on comparable scales whatever the env's returns (the paper normalises by known reward bounds).

    Paper: https://arxiv.org/abs/1910.07224 (Portelas, Colas, Hofmann, Oudeyer, CoRL 2019), Algorithm 1; the mixture
    is scikit-learn's :class:`~sklearn.mixture.GaussianMixture` with full covariances.

    :param fit_every: updates (meta-iterations) between two fits of the mixture (the paper refits every 250 tasks)
    :param fit_window: the most recent tasks the mixture is fitted on (the paper: 250)
    :param min_components: fewest mixture components tried
    :param max_components: most mixture components tried (the paper tries 2 to 10 and keeps the lowest AIC)
    :param random_task_ratio: share of tasks drawn uniformly from the box (the paper: 0.2)
    :param score: what progress is measured on: ``"post"`` (post-adaptation return, the student's return),
        ``"gain"`` (post - pre) or ``"regret"`` (see :func:`~sb3_meta.samplers.task_scores.task_scores`)
    :param low: lower bound of the task box (``None``: the env's ``task_space``)
    :param high: upper bound, likewise
    """

    def __init__(
        self,
        fit_every: int = 5,
        fit_window: int = 250,
        min_components: int = 2,
        max_components: int = 10,
        random_task_ratio: float = 0.2,
        score: str = "post",
        low: float | np.ndarray | None = None,
        high: float | np.ndarray | None = None,
    ) -> None:
        super().__init__(low, high)
        for name, value in (("fit_every", fit_every), ("fit_window", fit_window), ("min_components", min_components)):
            check_count(name, value, owner="ALPGMM")
        check_count("max_components", max_components, least=min_components, owner="ALPGMM", why="min_components")
        if fit_window < max_components:
            raise ValueError(f"ALPGMM fit_window ({fit_window}) must be at least max_components ({max_components}).")
        if not is_number(random_task_ratio) or not 0.0 <= random_task_ratio <= 1.0:
            raise ValueError(f"ALPGMM random_task_ratio must be a number in [0, 1], got {random_task_ratio!r}.")
        self.fit_every = int(fit_every)
        self.fit_window = int(fit_window)
        self.min_components = int(min_components)
        self.max_components = int(max_components)
        self.random_task_ratio = float(random_task_ratio)
        self.score = check_score(score)
        self.gmm: GaussianMixture | None = None
        #: every task seen (unit box), its score and its ALP
        self.tasks_seen = np.zeros((0, 0))
        self.scores_seen = np.zeros(0)
        self.alp_seen = np.zeros(0)
        self.iteration = 0
        #: tasks of every completed meta-iteration (task units), for plots of the curriculum
        self.history: list[np.ndarray] = []

    def _setup(self) -> None:
        self.tasks_seen = np.zeros((0, self._require_flat_task_space()))

    def sample_tasks(self, n: int) -> np.ndarray:
        task_space = self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None
        dim = task_space.shape[0]
        unit = self.rng.uniform(0.0, 1.0, size=(n, dim))
        if self.gmm is not None:
            mean_alp = np.maximum(self.gmm.means_[:, -1], 0.0)
            weights = mean_alp / mean_alp.sum() if mean_alp.sum() > 0 else np.full(len(mean_alp), 1 / len(mean_alp))
            from_mixture = self.rng.uniform(size=n) >= self.random_task_ratio
            components = self.rng.choice(len(weights), size=n, p=weights)
            for i in np.flatnonzero(from_mixture):
                k = components[i]
                unit[i] = self.rng.multivariate_normal(self.gmm.means_[k, :dim], self.gmm.covariances_[k, :dim, :dim])
        return self.from_unit(np.clip(unit, 0.0, 1.0))

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """Record the tasks' ALP; refit the mixture every ``fit_every`` updates."""
        assert self.task_space is not None
        unit = self.to_unit(tasks)
        scores = task_scores(self.score, pre_episodes, post_episodes)
        alp = absolute_learning_progress(self.tasks_seen, self.scores_seen, unit, scores)
        self.tasks_seen = np.concatenate([self.tasks_seen, unit])
        self.scores_seen = np.concatenate([self.scores_seen, scores])
        self.alp_seen = np.concatenate([self.alp_seen, alp])
        self.history.append(np.array(tasks, dtype=float))
        self.iteration += 1
        if self.iteration % self.fit_every == 0 and len(self.alp_seen) >= self.min_components:
            self._fit()
        stats: dict[str, Any] = {
            "curriculum/alp_mean": float(alp.mean()),
            "curriculum/n_components": 0 if self.gmm is None else int(self.gmm.n_components),
            "curriculum/task_spread": float(unit.std(axis=0).mean()),
        }
        return stats

    def _fit(self) -> None:
        """Fit mixtures of ``min_components..max_components`` to the recent (task, normalised ALP) points; keep the
        lowest AIC."""
        assert self.rng is not None
        score_range = float(np.ptp(self.scores_seen))
        alp = self.alp_seen[-self.fit_window :] / (score_range if score_range > 0 else 1.0)
        points = np.column_stack([self.tasks_seen[-self.fit_window :], alp])
        seed = int(self.rng.integers(2**31 - 1))
        best: tuple[float, GaussianMixture] | None = None
        for k in range(self.min_components, min(self.max_components, len(points)) + 1):
            gmm = GaussianMixture(k, covariance_type="full", random_state=seed)
            # One thread: k-means' OpenMP threads on a few hundred points cost 40x more than they save when the
            # other cores are busy sampling. Few points or duplicate tasks can stop EM early; AIC still ranks the fits.
            with warnings.catch_warnings(), threadpool_limits(1):
                warnings.simplefilter("ignore", ConvergenceWarning)
                gmm.fit(points)
            aic = float(gmm.aic(points))
            if best is None or aic < best[0]:
                best = (aic, gmm)
        assert best is not None
        self.gmm = best[1]

    def __repr__(self) -> str:
        return f"ALPGMM(fit_every={self.fit_every}, random_task_ratio={self.random_task_ratio}, score={self.score!r})"
