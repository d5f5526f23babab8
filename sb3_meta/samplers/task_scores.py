"""What a teacher learns from: one number per task of a meta-iteration, from its pre/post-adaptation episodes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch

#: the scores a teacher can rank tasks by (see :func:`task_scores`)
SCORES = ("post", "gain", "regret")


def check_score(score: str) -> str:
    """:raises ValueError: unless ``score`` is one of :data:`SCORES`"""
    if score not in SCORES:
        raise ValueError(f"score must be one of {', '.join(repr(s) for s in SCORES)}, got {score!r}.")
    return score


def task_returns(episodes: EpisodeBatch) -> np.ndarray:
    """:return: ``[n_tasks]`` each task's mean undiscounted episode return, float64"""
    return episodes.episode_returns().double().mean(dim=1).numpy()


def task_scores(score: str, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> np.ndarray:
    """
    :param score: ``"post"``, the post-adaptation return; ``"gain"``, post minus pre-adaptation return (what one
        inner step buys on the task); ``"regret"``, minus the post-adaptation return, which ranks tasks as their
        regret against any optimum shared by all tasks does (rank-based teachers need no more)
    :param pre_episodes: pre-adaptation episodes of the tasks
    :param post_episodes: post-adaptation episodes of the same tasks
    :return: ``[n_tasks]`` the tasks' scores
    """
    post = task_returns(post_episodes)
    if score == "post":
        return post
    if score == "regret":
        return -post
    return post - task_returns(pre_episodes)
