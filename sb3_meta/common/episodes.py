"""Episode batches and their batched collection.

Every tensor of an :class:`EpisodeBatch` is shaped ``[n_tasks, n_episodes, horizon, ...]``: the task axis
comes first so that per-task work (baselines, inner steps) runs batched over tasks. Steps after an episode's
end are zero-padded and have ``masks == 0``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from sb3_meta.common.threads import torch_threads
from sb3_meta.envs.vec_task_env import TaskVecEnv

#: ``obs [n_tasks, n_episodes, *obs_shape] -> (mean, log_std)``, both broadcastable to ``[n_tasks, n_episodes, act_dim]``
GaussianPolicyFn = Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]]
#: called after every vectorised step with that step's locals (see :func:`collect_episodes`); ``False`` stops
StepCallback = Callable[[dict[str, Any]], bool]


@dataclass(frozen=True)
class EpisodeBatch:
    """
    Padded episodes of several tasks.

    :param tasks: ``[n_tasks, *task_shape]``
    :param observations: ``[n_tasks, n_episodes, horizon, *obs_shape]`` observation before each step
    :param actions: ``[n_tasks, n_episodes, horizon, act_dim]`` the sampled (unclipped) actions
    :param rewards: ``[n_tasks, n_episodes, horizon]``
    :param next_observations: ``[n_tasks, n_episodes, horizon, *obs_shape]`` observation after each step
    :param masks: ``[n_tasks, n_episodes, horizon]`` 1.0 on real steps, 0.0 on padding
    :param successes: ``[n_tasks, n_episodes]`` whether each episode reported a true ``info["success"]`` at some step
        (Meta-World's success rate counts these), ``None`` where the env reports no success
    """

    tasks: np.ndarray
    observations: th.Tensor
    actions: th.Tensor
    rewards: th.Tensor
    next_observations: th.Tensor
    masks: th.Tensor
    successes: np.ndarray | None = None

    @property
    def n_tasks(self) -> int:
        return self.rewards.shape[0]

    @property
    def n_episodes(self) -> int:
        return self.rewards.shape[1]

    @property
    def horizon(self) -> int:
        return self.rewards.shape[2]

    @property
    def lengths(self) -> th.Tensor:
        """``[n_tasks, n_episodes]`` episode lengths."""
        return self.masks.sum(dim=-1)

    @property
    def n_transitions(self) -> int:
        return int(self.masks.sum().item())

    def episode_returns(self) -> th.Tensor:
        """:return: ``[n_tasks, n_episodes]`` undiscounted returns."""
        return (self.rewards * self.masks).sum(dim=-1)

    def success_rate(self) -> float | None:
        """:return: the share of episodes that succeeded (see ``successes``), ``None`` where the env reports no success"""
        return None if self.successes is None else float(self.successes.mean())

    def transitions(self, task_index: int | None = None) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        :param task_index: one task's transitions, or all of them when ``None``
        :return: ``(s, a, s')`` of the real (unpadded) steps, each flattened to ``[n, ...]``
        """
        select = slice(None) if task_index is None else slice(task_index, task_index + 1)
        valid = self.masks[select].bool()
        return self.observations[select][valid], self.actions[select][valid], self.next_observations[select][valid]


def collect_episodes(
    vec_env: TaskVecEnv,
    policy_fn: GaussianPolicyFn,
    tasks: np.ndarray,
    n_episodes: int,
    generator: th.Generator,
    device: th.device | str = "cpu",
    seed: int | None = None,
    on_step: StepCallback | None = None,
    policy_threads: int = 1,
) -> EpisodeBatch | None:
    """
    Run ``n_episodes`` episodes of every task at once with a diagonal-Gaussian policy: one batched policy call
    and one vectorised env step per time step.

    :param vec_env: the vectorised task env
    :param policy_fn: maps observations ``[n_tasks, n_episodes, *obs_shape]`` to the Gaussian's mean and log-std
    :param tasks: ``[n_tasks, *task_shape]``
    :param n_episodes: episodes per task
    :param generator: random generator of the action noise
    :param device: device of the policy
    :param seed: seed for the sub-envs' resets
    :param on_step: called after each vectorised step with a dict in the layout of an SB3 VecEnv step, one entry
        per sub-env: ``new_obs``, ``rewards`` (0 for sub-envs whose episode had already ended), ``dones`` (the episode
        ended at this step), ``infos`` (an ending episode's info holds Monitor's ``{"r", "l", "t"}`` under
        ``"episode"``, ``t`` counting seconds from the start of this collection, plus ``"terminal_observation"`` and
        ``"TimeLimit.truncated"``), ``actions``, and ``n_transitions`` (the new transitions); returning ``False``
        stops the collection
    :param policy_threads: torch threads of the policy forward during the collection (the count outside is
        restored afterwards)
    :return: the episodes, or ``None`` if ``on_step`` stopped the collection

    The policy runs on one torch thread by default, whatever the count outside: the actions then do not depend on
    the thread count or on how many cores the env step uses (a matrix product's last bits can depend on its
    threads, and training amplifies them), and torch's OpenMP workers, which spin for a while after each kernel,
    leave the cores to a threaded or multi-process step (``benchmarks/throughput.py`` on 2 cores: HalfCheetah's
    sampling 17% faster than with the policy on two threads, Humanoid's, whose forward is larger and physics
    slower, 3-13% slower).
    """
    with torch_threads(policy_threads):
        return _collect(vec_env, policy_fn, tasks, n_episodes, generator, device, seed, on_step)


def _collect(
    vec_env: TaskVecEnv,
    policy_fn: GaussianPolicyFn,
    tasks: np.ndarray,
    n_episodes: int,
    generator: th.Generator,
    device: th.device | str,
    seed: int | None,
    on_step: StepCallback | None,
) -> EpisodeBatch | None:
    n_tasks = len(tasks)
    horizon = vec_env.horizon
    env_tasks = np.repeat(tasks, n_episodes, axis=0)
    obs = vec_env.reset(env_tasks, seed=seed)
    n_envs = len(env_tasks)
    obs_shape = obs.shape[1:]
    act_dim = int(np.prod(vec_env.action_space.shape))
    observations = np.zeros((n_envs, horizon, *obs_shape), dtype=np.float32)
    next_observations = np.zeros_like(observations)
    actions = np.zeros((n_envs, horizon, act_dim), dtype=np.float32)
    rewards = np.zeros((n_envs, horizon), dtype=np.float32)
    masks = np.zeros((n_envs, horizon), dtype=np.float32)
    active = np.ones(n_envs, dtype=bool)
    running_returns = np.zeros(n_envs)
    start_time = time.time()
    for t in range(horizon):
        obs_tensor = th.as_tensor(obs, dtype=th.float32, device=device).reshape(n_tasks, n_episodes, *obs_shape)
        with th.no_grad():
            mean, log_std = policy_fn(obs_tensor)
            noise = th.randn(mean.shape, generator=generator).to(device)
            action = (mean + log_std.exp() * noise).reshape(n_envs, act_dim)
        action_np = action.cpu().numpy()
        observations[:, t] = obs
        actions[:, t] = action_np
        masks[:, t] = active
        obs, reward, terminated, truncated = vec_env.step(action_np.reshape(n_envs, *vec_env.action_space.shape))
        next_observations[:, t] = obs
        rewards[:, t] = np.where(active, reward, 0.0)
        n_new = int(active.sum())
        ended = active & (terminated | truncated | (t == horizon - 1))
        active = active & ~ended
        if on_step is not None:
            running_returns += rewards[:, t]
            step_locals = {
                "new_obs": obs,
                "actions": action_np,
                "rewards": rewards[:, t].copy(),
                "dones": ended,
                "infos": _step_infos(ended, terminated, obs, running_returns, t + 1, time.time() - start_time),
                "n_transitions": n_new,
            }
            if not on_step(step_locals):
                return None
        if not active.any():
            break

    def to_tensor(array: np.ndarray) -> th.Tensor:
        return th.as_tensor(array, device=device).reshape(n_tasks, n_episodes, *array.shape[1:])

    successes = vec_env.episode_successes()
    return EpisodeBatch(
        tasks=np.asarray(tasks, dtype=np.float64),
        observations=to_tensor(observations),
        actions=to_tensor(actions),
        rewards=to_tensor(rewards),
        next_observations=to_tensor(next_observations),
        masks=to_tensor(masks),
        successes=None if successes is None else successes.reshape(n_tasks, n_episodes),
    )


def _step_infos(
    ended: np.ndarray, terminated: np.ndarray, obs: np.ndarray, returns: np.ndarray, length: int, seconds: float
) -> list[dict[str, Any]]:
    """Per-sub-env infos of one vectorised step, as SB3's Monitor and VecEnv write them for ending episodes."""
    infos: list[dict[str, Any]] = [{} for _ in range(len(ended))]
    for index in np.flatnonzero(ended):
        infos[index] = {
            "episode": {"r": float(returns[index]), "l": length, "t": round(seconds, 6)},
            "terminal_observation": obs[index].copy(),
            "TimeLimit.truncated": not bool(terminated[index]),
        }
    return infos
