"""MAML's inner loop as functions: advantages, the REINFORCE inner loss, and inner updates batched over tasks."""

from __future__ import annotations

import dataclasses

import torch as th

from sb3_meta.common.baselines import linear_baseline_values
from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.returns import generalized_advantages, normalize_advantages
from sb3_meta.common.type_aliases import Params
from sb3_meta.maml.curvature import InnerStep, curvature_for, inner_losses
from sb3_meta.maml.policies import MetaPolicy


def repeat_over_tasks(params: Params, n_tasks: int) -> Params:
    """:return: leaf copies of ``params`` with a leading task axis, requiring grad."""
    return {k: v.detach().unsqueeze(0).repeat(n_tasks, *([1] * v.dim())).requires_grad_(True) for k, v in params.items()}


def compute_advantages(batch: EpisodeBatch, gamma: float, gae_lambda: float, normalize: bool) -> th.Tensor:
    """
    Advantages of a batch: the linear baseline refitted per task, GAE, and (``normalize``) per-task standardisation.

    :return: ``[n_tasks, n_episodes, horizon]``
    """
    _check_finite(batch)
    values = linear_baseline_values(batch.observations, batch.rewards, batch.masks, gamma)
    advantages = generalized_advantages(batch.rewards, values, batch.masks, gamma, gae_lambda)
    if normalize:
        advantages = normalize_advantages(advantages, batch.masks, n_batch_dims=1)
    return advantages


def _check_finite(batch: EpisodeBatch) -> None:
    """:raises ValueError: naming the first task whose real steps have a NaN or infinite observation or reward"""
    real = batch.masks > 0
    for name, values in (("observations", batch.observations.flatten(3)), ("rewards", batch.rewards.unsqueeze(-1))):
        bad = (~th.isfinite(values).all(dim=-1) & real).flatten(1).any(dim=1)
        if bad.any():
            task = int(bad.nonzero()[0])
            raise ValueError(
                f"The episodes of task {task} ({batch.tasks[task].tolist()}) have non-finite {name} (NaN or inf): "
                "check the env's step() and reset() for this task."
            )


def inner_update(
    policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor, fast_lr: float, create_graph: bool
) -> Params:
    """
    One inner step per task, ``theta'_i = theta_i - fast_lr * grad L_i(theta_i)`` (Eq. 1 of Finn et al., 2017).

    :param params: task-batched parameters (requiring grad when ``create_graph``)
    :param create_graph: keep the graph of the gradient, for second-order meta-gradients through autograd; without
        it the gradient is a constant (:meth:`~sb3_meta.maml.curvature.PolicyCurvature.inner_gradient`)
    :return: the adapted task-batched parameters
    """
    if create_graph:
        losses = inner_losses(policy, params, batch, advantages)
        grads = dict(zip(params, th.autograd.grad(losses.sum(), list(params.values()), create_graph=True)))
    else:
        grads = curvature_for(policy).inner_gradient(InnerStep(batch, advantages, params), keep_curvature=False)[0]
    return {name: p - fast_lr * grads[name] for name, p in params.items()}


def take_inner_step(
    policy: MetaPolicy,
    params: Params,
    batch: EpisodeBatch,
    advantages: th.Tensor,
    fast_lr: float,
    keep_curvature: bool = False,
) -> tuple[InnerStep, Params]:
    """
    One inner step per task, with no graph; with the default MLP policy the step keeps (``keep_curvature``) the
    passes of its gradient, which the outer step's ``S v`` products reuse.

    :param params: task-batched parameters
    :return: the step's record and the adapted task-batched parameters (detached)
    """
    step = InnerStep(batch, advantages, {k: v.detach() for k, v in params.items()})
    grads, caches = curvature_for(policy).inner_gradient(step, keep_curvature)
    adapted = {k: v - fast_lr * grads[k] for k, v in step.params.items()}
    return (dataclasses.replace(step, caches=caches) if keep_curvature else step), adapted


def replay_inner_steps(
    policy: MetaPolicy, params: Params, inner_steps: list[InnerStep], fast_lr: float, create_graph: bool
) -> Params:
    """
    Take the inner steps of ``inner_steps`` again, on their episodes, from other task-batched ``params``.

    :return: the adapted task-batched parameters
    """
    for step in inner_steps:
        params = inner_update(policy, params, step.batch, step.advantages, fast_lr, create_graph=create_graph)
    return params
