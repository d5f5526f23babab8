"""The policy-dependent maths of MAML's steps behind one interface, chosen once per policy by :func:`curvature_for`.

Every product the inner and outer steps need (the inner loss's gradient and Hessian products, the adapted
policies' Fisher product, the surrogate's gradient, the line search's re-adaptation) has two implementations:

- :class:`MLPCurvature`, for the default MLP policy: cached blocks of activations and their derivatives
  (:mod:`sb3_meta.maml.mlp_curvature`), with no autograd graph, about 3x cheaper;
- :class:`AutogradCurvature`, for any other :class:`~sb3_meta.maml.policies.MetaPolicy`: autograd's backward and
  double backward through :meth:`~sb3_meta.maml.policies.MetaPolicy.distribution_params`.

Both give the same numbers to rounding (``tests/test_maths.py`` compares them on every step).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch as th

from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.policy_gradient import gaussian_log_prob, reinforce_loss, reinforce_weights, surrogate_loss
from sb3_meta.common.type_aliases import Params
from sb3_meta.maml.mlp_curvature import (
    MLPCache,
    MLPPlan,
    mlp_fisher_product,
    mlp_inner_loss_hessian_product,
    mlp_mean,
    mlp_nll_gradient,
)
from sb3_meta.maml.policies import LOG_STD
from sb3_meta.maml.trpo import gaussian_fisher_product, hessian_vector_product

if TYPE_CHECKING:
    from sb3_meta.maml.policies import MetaPolicy

ParamsProduct = Callable[[Params], Params]


def flat_samples(tensor: th.Tensor) -> th.Tensor:
    """``[n_tasks, n_episodes, horizon, ...]`` -> ``[n_tasks, n_episodes * horizon, features]``."""
    return tensor.flatten(1, 2).flatten(2)


@dataclass(frozen=True)
class InnerStep:
    """
    One inner step of every task.

    :param batch: the episodes it adapts on
    :param advantages: their advantages ``[n_tasks, n_episodes, horizon]``
    :param params: the task-batched parameters the step starts from (detached)
    :param caches: with the default MLP policy, the passes of its gradient, kept for the outer step's curvature
        products (see :func:`~sb3_meta.maml.inner_loop.take_inner_step`); ``None``: they are computed again when needed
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
        batch, dtype = self.batch, self.params[LOG_STD].dtype
        weights = reinforce_weights(self.advantages.to(dtype), batch.masks.to(dtype))
        return flat_samples(batch.observations).to(dtype), flat_samples(batch.actions), weights.flatten(1)


def inner_losses(policy: MetaPolicy, params: Params, batch: EpisodeBatch, advantages: th.Tensor) -> th.Tensor:
    """:return: ``[n_tasks]`` REINFORCE losses of task-batched ``params`` on their tasks' episodes (autograd)."""
    mean, log_std = policy.distribution_params(params, batch.observations, batched=True)
    return reinforce_loss(gaussian_log_prob(mean, log_std, batch.actions), advantages, batch.masks)


@dataclass(frozen=True)
class SurrogatePass:
    """
    The adapted policies' pass on the post-adaptation episodes that TRPO's surrogate starts from.

    :param gradient: the surrogate's gradient at the adapted parameters (the REINFORCE gradient, mean over tasks)
    :param old_mean: the adapted policies' means, shaped like the actions
    :param old_log_std: their log-stds, broadcastable to the means
    :param caches: the MLP's forward pass, which :meth:`PolicyCurvature.fisher_product` reuses (``None``: none)
    """

    gradient: Params
    old_mean: th.Tensor
    old_log_std: th.Tensor
    caches: list[MLPCache] | None = None


class PolicyCurvature(ABC):
    """The policy-dependent products of MAML's inner and outer steps (see the module docstring)."""

    @abstractmethod
    def inner_gradient(self, step: InnerStep, keep_curvature: bool) -> tuple[Params, list[MLPCache] | None]:
        """
        :return: the gradient of each task's inner loss at the step's starting parameters, with no graph, and
            (``keep_curvature``, MLP only) the passes that :meth:`inner_hessian_product` can reuse
        """

    @abstractmethod
    def inner_hessian_product(self, step: InnerStep) -> ParamsProduct:
        """:return: ``v -> S v``, the Hessian of each task's inner loss at the step's starting parameters"""

    @abstractmethod
    def surrogate_pass(self, adapted: Params, post: EpisodeBatch, advantages: th.Tensor) -> SurrogatePass:
        """:return: the adapted policies' pass on ``post`` and the surrogate's gradient there"""

    @abstractmethod
    def fisher_product(self, adapted: Params, post: EpisodeBatch, caches: list[MLPCache] | None) -> ParamsProduct:
        """
        :param caches: :attr:`SurrogatePass.caches`, reused
        :return: ``u -> F u``, the Fisher matrix of the mean KL of the adapted policies on ``post``
        """

    @abstractmethod
    def distribution(self, adapted: Params, post: EpisodeBatch) -> tuple[th.Tensor, th.Tensor]:
        """:return: the means (shaped like ``post``'s actions) and log-stds of task-batched ``adapted``, no graph"""

    @abstractmethod
    def readaptation(self, inner_steps: list[InnerStep], fast_lr: float) -> Callable[[Params], Params]:
        """:return: ``params -> adapted``: the inner steps of ``inner_steps`` taken again from other parameters"""


def _kl_weights(post: EpisodeBatch) -> th.Tensor:
    """Per-step weights of the mean KL over tasks, episodes and steps."""
    return post.masks / (post.lengths.clamp(min=1.0).unsqueeze(-1) * post.n_episodes * post.n_tasks)


class MLPCurvature(PolicyCurvature):
    """
    The products from cached MLP passes (:mod:`sb3_meta.maml.mlp_curvature`).

    :param plan: the mean network's plan (:meth:`~sb3_meta.maml.policies.MetaPolicy.curvature_plan`)
    """

    def __init__(self, plan: MLPPlan) -> None:
        self.plan = plan

    def inner_gradient(self, step: InnerStep, keep_curvature: bool) -> tuple[Params, list[MLPCache] | None]:
        params = {k: v.detach() for k, v in step.params.items()}
        _, grads, caches = mlp_nll_gradient(self.plan, LOG_STD, params, *step.loss_samples(), keep_curvature=keep_curvature)
        return grads, caches

    def inner_hessian_product(self, step: InnerStep) -> ParamsProduct:
        return mlp_inner_loss_hessian_product(self.plan, LOG_STD, step.params, *step.loss_samples(), caches=step.caches)

    def surrogate_pass(self, adapted: Params, post: EpisodeBatch, advantages: th.Tensor) -> SurrogatePass:
        observations = flat_samples(post.observations).to(adapted[LOG_STD].dtype)
        # At the old policy the ratio's gradient is the log-likelihood's: the REINFORCE gradient, mean over tasks.
        weights = reinforce_weights(advantages, post.masks).flatten(1) / post.n_tasks
        actions = flat_samples(post.actions)
        mean, gradient, caches = mlp_nll_gradient(self.plan, LOG_STD, adapted, observations, actions, weights)
        log_std = adapted[LOG_STD].reshape(post.n_tasks, 1, 1, -1)
        return SurrogatePass(gradient, mean.view(*post.actions.shape), log_std, caches)

    def fisher_product(self, adapted: Params, post: EpisodeBatch, caches: list[MLPCache] | None) -> ParamsProduct:
        observations = flat_samples(post.observations).to(adapted[LOG_STD].dtype)
        return mlp_fisher_product(self.plan, LOG_STD, adapted, observations, _kl_weights(post).flatten(1), caches)

    def distribution(self, adapted: Params, post: EpisodeBatch) -> tuple[th.Tensor, th.Tensor]:
        observations = flat_samples(post.observations).to(adapted[LOG_STD].dtype)
        mean = mlp_mean(self.plan, adapted, observations).view(*post.actions.shape)
        return mean, adapted[LOG_STD].reshape(post.n_tasks, 1, 1, -1)

    def readaptation(self, inner_steps: list[InnerStep], fast_lr: float) -> Callable[[Params], Params]:
        samples = [step.loss_samples() for step in inner_steps]

        @th.no_grad()
        def readapt(params: Params) -> Params:
            for observations, actions, weights in samples:
                grads = mlp_nll_gradient(self.plan, LOG_STD, params, observations, actions, weights)[1]
                params = {name: value - fast_lr * grads[name] for name, value in params.items()}
            return params

        return readapt


class AutogradCurvature(PolicyCurvature):
    """
    The products by autograd through the policy's functional call, for any :class:`MetaPolicy`.

    :param policy: the policy
    """

    def __init__(self, policy: MetaPolicy) -> None:
        self.policy = policy

    def inner_gradient(self, step: InnerStep, keep_curvature: bool) -> tuple[Params, list[MLPCache] | None]:
        leaves = {k: v.detach().clone().requires_grad_(True) for k, v in step.params.items()}
        losses = inner_losses(self.policy, leaves, step.batch, step.advantages)
        return dict(zip(leaves, th.autograd.grad(losses.sum(), list(leaves.values())))), None

    def inner_hessian_product(self, step: InnerStep) -> ParamsProduct:
        return hessian_vector_product(lambda p: inner_losses(self.policy, p, step.batch, step.advantages), step.params)

    def surrogate_pass(self, adapted: Params, post: EpisodeBatch, advantages: th.Tensor) -> SurrogatePass:
        leaves = {k: v.detach().requires_grad_(True) for k, v in adapted.items()}
        mean, log_std = self.policy.distribution_params(leaves, post.observations, batched=True)
        with th.no_grad():
            old_log_probs = gaussian_log_prob(mean, log_std, post.actions)
        loss = surrogate_loss(gaussian_log_prob(mean, log_std, post.actions), old_log_probs, advantages, post.masks)
        gradient = dict(zip(leaves, th.autograd.grad(loss.mean(), list(leaves.values()))))
        return SurrogatePass(gradient, mean.detach(), log_std.detach())

    def fisher_product(self, adapted: Params, post: EpisodeBatch, caches: list[MLPCache] | None) -> ParamsProduct:
        distribution = lambda p: self.policy.distribution_params(p, post.observations, batched=True)  # noqa: E731
        return gaussian_fisher_product(distribution, adapted, _kl_weights(post))

    @th.no_grad()
    def distribution(self, adapted: Params, post: EpisodeBatch) -> tuple[th.Tensor, th.Tensor]:
        return self.policy.distribution_params(adapted, post.observations, batched=True)

    def readaptation(self, inner_steps: list[InnerStep], fast_lr: float) -> Callable[[Params], Params]:
        def readapt(params: Params) -> Params:
            for step in inner_steps:
                leaves = {k: v.detach().requires_grad_(True) for k, v in params.items()}
                losses = inner_losses(self.policy, leaves, step.batch, step.advantages)
                grads = th.autograd.grad(losses.sum(), list(leaves.values()))
                params = {name: p - fast_lr * g for (name, p), g in zip(leaves.items(), grads)}
            return params

        return readapt


def curvature_for(policy: MetaPolicy) -> PolicyCurvature:
    """:return: the policy's products: the cached MLP ones where its mean network has a plan, autograd otherwise"""
    plan = policy.curvature_plan()
    return AutogradCurvature(policy) if plan is None else MLPCurvature(plan)
