"""Is Meta-ADR's reward informative? Per meta-iteration, how the particles' rewards rank the tasks against how hard
the tasks are after adaptation, measured on fresh episodes."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import stats
from stable_baselines3.common.callbacks import BaseCallback

from sb3_meta.evaluation.adaptation import evaluate_adaptation
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.utils.checks import check_count


def rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """
    :return: Spearman's rank correlation of ``x`` and ``y`` (``scipy.stats.spearmanr``), ``nan`` when either is
        constant or has fewer than two values (it ranks nothing)
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 2 or np.all(x == x[0]) or np.all(y == y[0]):
        return float("nan")
    return float(stats.spearmanr(x, y).statistic)


def diagnostics_record(
    iteration: int, tasks: np.ndarray, rewards: np.ndarray, pre_returns: np.ndarray, post_returns: np.ndarray
) -> dict[str, Any]:
    """
    :param iteration: the meta-iteration (0-based: completed iterations before it)
    :param tasks: ``[n_tasks, d]`` its tasks
    :param rewards: ``[n_tasks]`` the sampler's reward of each task
    :param pre_returns: ``[n_tasks]`` mean pre-adaptation return of each task on fresh episodes
    :param post_returns: ``[n_tasks]`` mean post-adaptation return likewise
    :return: the iteration's record (lists, JSON-ready): the inputs, ``reward_spread`` (standard deviation of the
        rewards), ``rank_corr_post`` (rank correlation of reward and post-adaptation return) and ``rank_corr_gain``
        (of reward and post - pre)
    """
    rewards, pre, post = (np.asarray(a, dtype=np.float64) for a in (rewards, pre_returns, post_returns))
    return {
        "iteration": int(iteration),
        "tasks": np.asarray(tasks, dtype=np.float64).tolist(),
        "rewards": rewards.tolist(),
        "pre_return": pre.tolist(),
        "post_return": post.tolist(),
        "reward_spread": float(rewards.std()),
        "rank_corr_post": rank_correlation(rewards, post),
        "rank_corr_gain": rank_correlation(rewards, post - pre),
    }


class CurriculumDiagnosticsCallback(BaseCallback):
    """
    Whether :class:`~sb3_meta.samplers.MetaADR`'s rewards say how hard a task is after adaptation. At the end of the
    rollout of every ``every``-th meta-iteration it takes the iteration's tasks and the reward each gets from the
    discriminator (:meth:`MetaADR.task_rewards`, the rewards the sampler's update is about to give), measures each
    task afresh with :func:`~sb3_meta.evaluation.evaluate_adaptation` (``n_episodes`` new pre-adaptation episodes
    with the current meta-policy, the model's inner steps on them, ``n_episodes`` new post-adaptation episodes), and
    logs the Spearman rank correlation of reward and post-adaptation return (``diagnostics/rank_corr_post``) and of
    reward and post - pre gain (``diagnostics/rank_corr_gain``); :attr:`records` keeps each iteration's record
    (:func:`diagnostics_record`) for plots.

    The tasks are re-adapted on fresh episodes rather than measured with the iteration's adapted parameters: the
    reward was computed from the episodes of that very adaptation, so reusing it would share its noise (a lucky
    inner step scores high on both) and correlate reward with luck; fresh data measures the task under the current
    meta-policy. Iteration 0 has no record: the discriminator is built in the first update.

    It does not change training: the evaluation has its own random generator (seeded from ``seed`` and the
    iteration), the env is reset with its own seed, and the sampler's rewards make no random draw.

    :param n_episodes: fresh episodes per task, for the inner step(s) and for the post-adaptation return
    :param every: meta-iterations between diagnostics
    :param seed: seed of the evaluations' action noise and env resets
    :param verbose: 1 prints each iteration's correlations
    """

    def __init__(self, n_episodes: int = 10, every: int = 1, seed: int = 0, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.n_episodes = check_count("n_episodes", n_episodes)
        self.every = check_count("every", every, why="meta-iterations")
        self.seed = check_count("seed", seed, least=0)
        #: one :func:`diagnostics_record` per diagnosed meta-iteration
        self.records: list[dict[str, Any]] = []

    def _init_callback(self) -> None:
        if not isinstance(getattr(self.model, "sampler", None), MetaADR):
            raise ValueError(
                "CurriculumDiagnosticsCallback needs a model whose sampler is MetaADR (it reads the discriminator's "
                f"rewards), got {type(getattr(self.model, 'sampler', None)).__name__}."
            )

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        model: Any = self.model
        sampler: MetaADR = model.sampler
        iteration = model.n_iterations
        if iteration % self.every != 0 or sampler.discriminator is None:
            return
        tasks = self.locals["tasks"]
        rewards = sampler.task_rewards(self.locals["post_episodes"])
        # One seed per iteration, from (seed, iteration), so that a resumed run measures what an uninterrupted one does.
        seed = int(np.random.SeedSequence([self.seed, iteration]).generate_state(1)[0])
        results = evaluate_adaptation(model, None, tasks, n_episodes=self.n_episodes, n_steps=model.n_inner_steps, seed=seed)
        record = diagnostics_record(iteration, tasks, rewards, results.pre_mean, results.post_mean)
        self.records.append(record)
        self.logger.record("diagnostics/rank_corr_post", record["rank_corr_post"])
        self.logger.record("diagnostics/rank_corr_gain", record["rank_corr_gain"])
        if self.verbose:
            print(
                f"iteration {iteration}: rank correlation of reward with post return {record['rank_corr_post']:+.2f}, "
                f"with gain {record['rank_corr_gain']:+.2f}"
            )
