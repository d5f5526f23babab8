"""MAML's inner loop as functions: advantages, the REINFORCE inner loss, and inner updates batched over tasks."""

from __future__ import annotations

from dataclasses import dataclass

import torch as th

from sb3_meta.common.baselines import linear_baseline_values
from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.policy_gradient import gaussian_log_prob, reinforce_loss
from sb3_meta.common.returns import generalized_advantages, normalize_advantages
from sb3_meta.common.type_aliases import Params
from sb3_meta.maml.policies import MetaPolicy


@dataclass(frozen=True)
class InnerStep:
    """
    One inner step of every task.

    :param batch: the episodes it adapts on
    :param advantages: their advantages ``[n_tasks, n_episodes, horizon]``
    :param params: the task-batched parameters the step starts from (detached)
    """

    batch: EpisodeBatch
    advantages: th.Tensor
    params: Params


def repeat_over_tasks(params: Params, n_tasks: int) -> Params:
    """:return: leaf copies of ``params`` with a leading task axis, requiring grad."""
    return {k: v.detach().unsqueeze(0).repeat(n_tasks, *([1] * v.dim())).requires_grad_(True) for k, v in params.items()}


def compute_advantages(batch: EpisodeBatch, gamma: float, gae_lambda: float, normalize: bool) -> th.Tensor:
    """
    Advantages of a batch: the linear baseline refitted per task, GAE, and (``normalize``) per-task standardisation.

    :return: ``[n_tasks, n_episodes, horizon]``
    """
    values = linear_baseline_values(batch.observations, batch.rewards, batch.masks, gamma)
    advantages = generalized_advantages(batch.rewards, values, batch.masks, gamma, gae_lambda)
    if normalize:
        advantages = normalize_advantages(advantages, batch.masks, n_batch_dims=1)
    return advantages


def inner_losses(policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor) -> th.Tensor:
    """:return: ``[n_tasks]`` REINFORCE losses of task-batched ``params`` on their tasks' episodes."""
    mean, log_std = policy.distribution_params(params, batch.observations, batched=True)
    return reinforce_loss(gaussian_log_prob(mean, log_std, batch.actions), advantages, batch.masks)


def inner_update(
    policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor, fast_lr: float, create_graph: bool
) -> Params:
    """
    One inner step per task, ``theta'_i = theta_i - fast_lr * grad L_i(theta_i)`` (Eq. 1 of Finn et al., 2017).

    :param params: task-batched parameters (requiring grad)
    :param create_graph: keep the graph of the gradient, for second-order meta-gradients
    :return: the adapted task-batched parameters
    """
    losses = inner_losses(policy, params, batch, advantages)
    grads = th.autograd.grad(losses.sum(), list(params.values()), create_graph=create_graph)
    return {name: p - fast_lr * g for (name, p), g in zip(params.items(), grads)}


def replay_inner_steps(
    policy: MetaPolicy, params: Params, inner_steps: list[InnerStep], fast_lr: float, create_graph: bool
) -> Params:
    """
    Take the inner steps of ``inner_steps`` again, on their episodes, from other task-batched ``params`` (the
    outer step's candidates).

    :return: the adapted task-batched parameters
    """
    for step in inner_steps:
        params = inner_update(policy, params, step.batch, step.advantages, fast_lr, create_graph=create_graph)
    return params
