"""Reptile's inner learner: an SB3 on-policy algorithm built from a picklable description, and one task's adaptation.

The model's process and its worker processes (:mod:`sb3_meta.reptile.parallel`) build their learners with
:meth:`InnerLearnerSpec.build` and adapt with :func:`adapt_inner`, so that both compute the same bits for a task and
seed.
"""

from __future__ import annotations

import copy
import random
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_meta.common.threads import torch_threads
from sb3_meta.common.type_aliases import Params
from sb3_meta.envs.task_space import set_task


@dataclass(frozen=True)
class InnerLearnerSpec:
    """
    What an inner learner is built from; picklable (with cloudpickle) so that a worker process builds its own.

    :param algorithm: the on-policy SB3 algorithm class
    :param policy_class: its policy class
    :param policy_kwargs: the policy's arguments
    :param inner_kwargs: the algorithm's own arguments
    :param n_envs: copies of the task env the learner steps
    :param env_spec: the registered task env's spec, made with ``env_kwargs`` (``None``: copies of ``env``)
    :param env_kwargs: the arguments ``gymnasium.make`` gets with ``env_spec``
    :param env: a task env instance to copy, for an env not made from a registered id
    """

    algorithm: type[OnPolicyAlgorithm]
    policy_class: type[ActorCriticPolicy]
    policy_kwargs: dict[str, Any]
    inner_kwargs: dict[str, Any]
    n_envs: int
    env_spec: EnvSpec | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env: gym.Env | None = None

    def make_env(self) -> gym.Env:
        """:return: a new instance of the task env"""
        if self.env_spec is not None:
            # The spec, not its id: a worker process need not have imported the module that registered the id.
            return gym.make(self.env_spec, **self.env_kwargs)
        return copy.deepcopy(self.env)  # type: ignore[arg-type]  # given whenever env_spec is not

    def build(self, seed: int | None, device: th.device | str) -> OnPolicyAlgorithm:
        """:return: a new learner on ``n_envs`` copies of the task env, logging nowhere"""
        inner = self.algorithm(
            self.policy_class,
            DummyVecEnv([self.make_env for _ in range(self.n_envs)]),
            policy_kwargs=self.policy_kwargs,
            seed=seed,
            device=device,
            verbose=0,
            **self.inner_kwargs,
        )
        inner.set_logger(Logger(None, []))
        return inner


@contextmanager
def _global_generators_kept(device: th.device) -> Iterator[None]:
    """Restore python's, numpy's and torch's global generators after the block, which reseeds them."""
    python_state, numpy_state = random.getstate(), np.random.get_state()
    try:
        with th.random.fork_rng(devices=[device] if device.type == "cuda" else []):
            yield
    finally:
        random.setstate(python_state)
        np.random.set_state(numpy_state)


def adapt_inner(inner: OnPolicyAlgorithm, theta: dict[str, th.Tensor], task: np.ndarray, n_updates: int, seed: int) -> Params:
    """
    Load ``theta`` into ``inner``, give it a fresh optimizer and ``seed``, and run ``n_updates`` of its own updates
    on ``task`` through its ``learn``.

    :param inner: the learner (from :meth:`InnerLearnerSpec.build`); nothing of a previous task carries over
    :param theta: the meta-policy's state dict
    :param task: the task
    :param n_updates: the algorithm's updates (each one rollout of ``n_steps`` on each env and its training)
    :param seed: the seed of the learner's action noise, minibatches and env resets
    :return: the adapted parameters, by name
    """
    for env in inner.get_env().envs:  # type: ignore[union-attr]
        set_task(env, task)
    inner.policy.load_state_dict(theta)
    # A fresh optimizer per task: Adam's moments from the previous task would bias this one's steps.
    inner.policy.optimizer = inner.policy.optimizer_class(
        inner.policy.parameters(), lr=inner.lr_schedule(1.0), **inner.policy.optimizer_kwargs
    )
    # One thread, as in the worker processes: torch's sums over threads group their terms by the thread count, so
    # any other count here would make n_workers=1 differ from n_workers > 1 in the last bits (and the adaptive count
    # of threads="auto" would make runs differ from each other). On these small networks one thread is as fast.
    # The global generators are kept: the seed below reseeds them, which a worker process does in its own copy,
    # so that whatever the model's process draws from them later does not depend on n_workers either.
    with torch_threads(1), _global_generators_kept(inner.device):
        inner.set_random_seed(seed)
        inner.learn(n_updates * inner.n_steps * inner.n_envs, reset_num_timesteps=True)
    return {name: value.detach().clone() for name, value in inner.policy.named_parameters()}
