"""Evaluation of a trained meta-RL model (MAML, Reptile) on task grids: returns before and after adaptation, per task."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.utils import check_for_correct_spaces
from tqdm.auto import tqdm

from sb3_meta.common.episodes import EpisodeBatch, collect_episodes
from sb3_meta.common.random import TorchRNG
from sb3_meta.common.results import AdaptationResults
from sb3_meta.envs.task_space import check_tasks, get_task_env, make_env
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.maml.meta_algorithm import MetaAlgorithm
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.deprecation import renamed_kwargs


@renamed_kwargs(num_steps="n_steps")
def evaluate_adaptation(
    model: MetaAlgorithm,
    env: gym.Env | str | None,
    tasks: Any,
    n_episodes: int = 20,
    n_steps: int = 1,
    seed: int | None = None,
    max_tasks_per_batch: int = 100,
    progress_bar: bool = False,
) -> AdaptationResults:
    """
    Evaluate the final meta-policy on each task: pre-adaptation returns on ``n_episodes`` episodes, which are
    also the data of the first inner step; ``n_steps`` inner steps; post-adaptation returns on ``n_episodes``
    fresh episodes. All tasks of a batch are evaluated in one batched pass.

    :param model: a trained :class:`~sb3_meta.MAML` or :class:`~sb3_meta.Reptile`
    :param env: the task env (id or instance; its wrappers' samplers are ignored), ``None`` for the model's
    :param tasks: ``[n, d]`` tasks, e.g. from :func:`task_grid`; tasks outside the training box are allowed
    :param n_episodes: episodes per task per inner step, and for the post-adaptation estimate
    :param n_steps: adaptation steps: MAML's inner gradient steps, Reptile's inner-algorithm updates (0 evaluates
        the meta-policy twice)
    :param seed: seed of the action noise and env resets (the model's own generator is left untouched)
    :param max_tasks_per_batch: tasks evaluated together (bounds memory)
    :param progress_bar: show a progress bar over tasks (tqdm)
    :return: the per-task results
    """
    if not isinstance(model, MetaAlgorithm):
        raise ValueError(f"evaluate_adaptation needs a sb3_meta model (MAML, Reptile), got {type(model).__name__}.")
    counts = {"n_episodes": (n_episodes, 1), "n_steps": (n_steps, 0), "max_tasks_per_batch": (max_tasks_per_batch, 1)}
    for name, (value, least) in counts.items():
        check_count(name, value, least, owner="evaluate_adaptation")
    if env is not None:
        env = _check_env_of(model, env)
    own_vec_env = env is not None
    vec_env = model.make_collection_env(env) if env is not None else model.collection_env
    tasks = check_tasks(tasks, vec_env.task_space)
    rng = TorchRNG(seed)
    bar = tqdm(total=len(tasks), desc="evaluating tasks", unit="task", disable=not progress_bar)
    try:
        stats = _evaluate_chunks(model, vec_env, tasks, n_episodes, n_steps, rng, max_tasks_per_batch, bar)
    finally:
        bar.close()
        if own_vec_env:
            vec_env.close()

    box = model.sampler.task_space
    assert box is not None
    in_distribution = np.all((tasks >= box.low) & (tasks <= box.high), axis=tuple(range(1, tasks.ndim)))
    return AdaptationResults(
        tasks=tasks.reshape(len(tasks), -1),
        **{name: np.concatenate(values) for name, values in stats.items()},
        in_distribution=in_distribution,
        info={
            "n_episodes": n_episodes,
            "n_steps": n_steps,
            "seed": seed,
            "training_box": [box.low.tolist(), box.high.tolist()],
        },
    )


def _check_env_of(model: MetaAlgorithm, env: gym.Env | str) -> gym.Env:
    """:return: ``env`` (made from its id), checked to have the model's observation, action and task spaces"""
    env = make_env(env)
    task_shape = get_task_env(env).task_space.shape
    check_for_correct_spaces(env, model.observation_space, model.action_space)
    model_shape = model.sampler.task_space.shape if model.sampler.task_space is not None else task_shape
    if task_shape != model_shape:
        raise ValueError(f"The env's tasks have shape {task_shape}, the model's {model_shape}: evaluate on its task family.")
    return env


def _evaluate_chunks(
    model: MetaAlgorithm,
    vec_env: TaskVecEnv,
    tasks: np.ndarray,
    n_episodes: int,
    n_steps: int,
    rng: TorchRNG,
    max_tasks_per_batch: int,
    bar: tqdm,
) -> dict[str, list[np.ndarray]]:
    """:return: per-chunk pre/post means and stds of the episode returns, chunk by chunk."""
    stats: dict[str, list[np.ndarray]] = {"pre_mean": [], "pre_std": [], "post_mean": [], "post_std": []}
    for start in range(0, len(tasks), max_tasks_per_batch):
        chunk = tasks[start : start + max_tasks_per_batch]
        pre: EpisodeBatch | None
        if n_steps > 0:
            result = model.adapt_to_tasks(chunk, n_episodes, n_steps, vec_env=vec_env, rng=rng)
            assert result is not None
            inner_data, adapted = result
            pre = inner_data[0].batch
            policy_fn = model.policy_fn(adapted)
        else:
            policy_fn = model.policy_fn(None)
            pre = collect_episodes(vec_env, policy_fn, chunk, n_episodes, rng.generator, model.device, seed=rng.integers())
        post = collect_episodes(vec_env, policy_fn, chunk, n_episodes, rng.generator, model.device, seed=rng.integers())
        assert pre is not None and post is not None
        for prefix, batch in (("pre", pre), ("post", post)):
            returns = batch.episode_returns().cpu().numpy()
            stats[f"{prefix}_mean"].append(returns.mean(axis=1))
            stats[f"{prefix}_std"].append(returns.std(axis=1))
            if batch.successes is not None:  # envs that report info["success"] (Meta-World)
                stats.setdefault(f"{prefix}_success", []).append(batch.successes.mean(axis=1))
        bar.update(len(chunk))
    return stats
