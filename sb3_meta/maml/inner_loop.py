"""MAML's inner loop as functions: advantages, the REINFORCE inner loss, and inner updates batched over tasks."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch as th

from sb3_meta.common.baselines import linear_baseline_values
from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.mlp_curvature import MLPCache, MLPPlan, mlp_nll_gradient
from sb3_meta.common.policy_gradient import gaussian_log_prob, reinforce_loss, reinforce_weights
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
    :param caches: with the default MLP policy, the passes of its gradient, kept for the outer step's curvature
        products (see :func:`take_inner_step`); ``None``: they are computed again when needed
    """

    batch: EpisodeBatch
    advantages: th.Tensor
    params: Params
    caches: list[MLPCache] | None = None

    def loss_samples(self) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        :return: the inner loss's observations ``[n_tasks, N, obs_dim]`` (in the parameters' dtype), actions
            ``[n_tasks, N, act_dim]`` and REINFORCE weights ``[n_tasks, N]``, ``N = n_episodes * horizon``
        """
        batch, dtype = self.batch, self.params["log_std"].dtype
        weights = reinforce_weights(self.advantages.to(dtype), batch.masks.to(dtype))
        return flat_samples(batch.observations).to(dtype), flat_samples(batch.actions), weights.flatten(1)


def flat_samples(tensor: th.Tensor) -> th.Tensor:
    """``[n_tasks, n_episodes, horizon, ...]`` -> ``[n_tasks, n_episodes * horizon, features]``."""
    return tensor.flatten(1, 2).flatten(2)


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


def inner_losses(policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor) -> th.Tensor:
    """:return: ``[n_tasks]`` REINFORCE losses of task-batched ``params`` on their tasks' episodes."""
    mean, log_std = policy.distribution_params(params, batch.observations, batched=True)
    return reinforce_loss(gaussian_log_prob(mean, log_std, batch.actions), advantages, batch.masks)


def inner_update(
    policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor, fast_lr: float, create_graph: bool
) -> Params:
    """
    One inner step per task, ``theta'_i = theta_i - fast_lr * grad L_i(theta_i)`` (Eq. 1 of Finn et al., 2017).

    :param params: task-batched parameters (requiring grad, unless the policy is the default MLP and not
        ``create_graph``)
    :param create_graph: keep the graph of the gradient, for second-order meta-gradients through autograd; without
        it the gradient is a constant, and with the default MLP policy it comes from cached passes
        (:func:`take_inner_step`)
    :return: the adapted task-batched parameters
    """
    plan = policy.curvature_plan()
    if create_graph or plan is None:
        losses = inner_losses(policy, params, batch, advantages)
        grads = dict(zip(params, th.autograd.grad(losses.sum(), list(params.values()), create_graph=create_graph)))
    else:
        grads = _cached_gradient(plan, InnerStep(batch, advantages, params), keep_curvature=False)[0]
    return {name: p - fast_lr * grads[name] for name, p in params.items()}


def _cached_gradient(plan: MLPPlan, step: InnerStep, keep_curvature: bool) -> tuple[Params, list[MLPCache]]:
    """:return: the inner loss's gradient at the step's parameters, from cached passes, and those passes"""
    params = {k: v.detach() for k, v in step.params.items()}
    _, grads, caches = mlp_nll_gradient(plan, "log_std", params, *step.loss_samples(), keep_curvature=keep_curvature)
    return grads, caches


def take_inner_step(
    policy: MetaPolicy,
    params: Params,
    batch: EpisodeBatch,
    advantages: th.Tensor,
    fast_lr: float,
    keep_curvature: bool = False,
) -> tuple[InnerStep, Params]:
    """
    One inner step per task, with no graph. With the default MLP policy its gradient comes from cached passes
    (:func:`~sb3_meta.common.mlp_curvature.mlp_nll_gradient`, no autograd), which the outer step's ``S v``
    products reuse when ``keep_curvature``; other policies use autograd.

    :param params: task-batched parameters
    :return: the step's record and the adapted task-batched parameters (detached)
    """
    step = InnerStep(batch, advantages, {k: v.detach() for k, v in params.items()})
    plan = policy.curvature_plan()
    if plan is None:
        leaves = {k: v.clone().requires_grad_(True) for k, v in step.params.items()}
        adapted = inner_update(policy, leaves, batch, advantages, fast_lr, create_graph=False)
        return step, {k: v.detach() for k, v in adapted.items()}
    grads, caches = _cached_gradient(plan, step, keep_curvature)
    adapted = {k: v - fast_lr * grads[k] for k, v in step.params.items()}
    return (dataclasses.replace(step, caches=caches) if keep_curvature else step), adapted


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
