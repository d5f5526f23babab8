"""MAML's outer step as functions: the TRPO step on the post-adaptation surrogate, differentiated through the
inner updates.

The Hessian-vector product uses that, at the current parameters, the Hessian of the mean KL between old and new
*adapted* policies is exactly ``J^T F' J``, with ``F'`` the Fisher matrix at the adapted parameters and ``J`` the
Jacobian of the inner updates (``I - fast_lr * S`` per step, ``S`` the Hessian of the inner loss): no third-order
derivative is needed. ``S v``, ``F u`` and the surrogate's passes come from the policy's
:class:`~sb3_meta.maml.curvature.PolicyCurvature` (cached MLP passes, or autograd for other policies).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch as th

from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.policy_gradient import episode_mean, gaussian_kl, gaussian_log_prob, surrogate_loss
from sb3_meta.common.type_aliases import Params
from sb3_meta.maml.curvature import PolicyCurvature, curvature_for
from sb3_meta.maml.inner_loop import InnerStep, repeat_over_tasks
from sb3_meta.maml.mlp_curvature import MLPCache
from sb3_meta.maml.policies import MetaPolicy
from sb3_meta.maml.trpo import backtracking_line_search, conjugate_gradient, flatten_params, unflatten_params

ParamsProduct = Callable[[Params], Params]


@dataclass(frozen=True)
class JacobianProducts:
    """
    Products with the Jacobian of the inner updates, ``J = J_K ... J_1``, each ``J_k = I - fast_lr * S_k`` symmetric.

    :param jvp: ``v -> J v``
    :param vjp: ``w -> J^T w``
    """

    jvp: ParamsProduct
    vjp: ParamsProduct


@dataclass
class OuterStep:
    """
    The result of :func:`trpo_outer_step`.

    :param parameters: the new meta-parameters (the old ones when the line search found no acceptable step)
    :param stats: what SB3's logger records (``train/...``)
    :param timings: seconds of the step's phases: ``meta_gradient``, ``conjugate_gradient``, ``line_search``
    """

    parameters: Params
    stats: dict[str, float]
    timings: dict[str, float] = field(default_factory=dict)


def inner_jacobian_products(
    policy: MetaPolicy | PolicyCurvature, inner_steps: list[InnerStep], fast_lr: float, first_order: bool
) -> JacobianProducts:
    """
    :param policy: the meta-policy, or its curvature products (:func:`~sb3_meta.maml.curvature.curvature_for`)
    :param first_order: FOMAML: the Jacobian is taken as the identity
    :return: the products with the Jacobian of the inner updates of ``inner_steps``
    """
    if first_order:
        return JacobianProducts(jvp=lambda v: v, vjp=lambda w: w)
    curvature = _curvature(policy)
    hessians = [curvature.inner_hessian_product(step) for step in inner_steps]

    def apply(vector: Params, order: list[ParamsProduct]) -> Params:
        for hessian in order:
            product = hessian(vector)
            vector = {k: v - fast_lr * product[k] for k, v in vector.items()}
        return vector

    return JacobianProducts(jvp=lambda v: apply(v, hessians), vjp=lambda w: apply(w, hessians[::-1]))


def fisher_product(
    policy: MetaPolicy | PolicyCurvature, adapted: Params, post: EpisodeBatch, caches: list[MLPCache] | None = None
) -> ParamsProduct:
    """
    ``u -> F u``, the Fisher matrix of the mean KL of the adapted policies on the post-adaptation episodes.

    :param caches: the adapted policies' forward pass on ``post`` (:attr:`PostAdaptationSurrogate.caches`), reused
    """
    return _curvature(policy).fisher_product(adapted, post, caches)


def _curvature(policy: MetaPolicy | PolicyCurvature) -> PolicyCurvature:
    return policy if isinstance(policy, PolicyCurvature) else curvature_for(policy)


def meta_hessian_vector_product(
    jacobians: JacobianProducts, fisher: ParamsProduct, adapted: Params, damping: float
) -> Callable[[th.Tensor], th.Tensor]:
    """
    ``v -> H v + damping v`` with ``H = mean_i J_i^T F_i J_i``, the exact Hessian of the mean KL between old and
    new adapted policies at the current parameters, on flat meta-parameter vectors.

    :param jacobians: the inner updates' Jacobian products (:func:`inner_jacobian_products`)
    :param fisher: the adapted policies' Fisher product (:func:`fisher_product`)
    :param adapted: the task-batched adapted parameters (for their shapes)
    """
    shapes = {k: v[0] for k, v in adapted.items()}

    def product(vector: th.Tensor) -> th.Tensor:
        tangent = {k: t.expand_as(adapted[k]).contiguous() for k, t in unflatten_params(vector, shapes).items()}
        out = jacobians.vjp(fisher(jacobians.jvp(tangent)))
        return flatten_params([out[name].sum(dim=0) for name in shapes]) + damping * vector

    return product


class PostAdaptationSurrogate:
    """
    TRPO's surrogate on the post-adaptation episodes, relative to the adapted policies that collected them: its
    value and gradient there, and the value and mean KL of other adapted parameters (the line search's).

    :param policy: the meta-policy, or its curvature products (:func:`~sb3_meta.maml.curvature.curvature_for`)
    """

    def __init__(
        self, policy: MetaPolicy | PolicyCurvature, adapted: Params, post: EpisodeBatch, advantages: th.Tensor
    ) -> None:
        self.curvature, self.post, self.advantages = _curvature(policy), post, advantages
        start = self.curvature.surrogate_pass(adapted, post, advantages)
        self.gradient, self.old_mean, self.old_log_std = start.gradient, start.old_mean, start.old_log_std
        #: the adapted policies' forward pass, where the curvature keeps one (for :func:`fisher_product`)
        self.caches = start.caches
        with th.no_grad():
            self.old_log_probs = gaussian_log_prob(self.old_mean, self.old_log_std, post.actions)
            #: the surrogate's value at the adapted parameters (ratio 1)
            self.loss = float(surrogate_loss(self.old_log_probs, self.old_log_probs, advantages, post.masks).mean())

    @th.no_grad()
    def loss_and_kl(self, adapted: Params) -> tuple[float, float]:
        """:return: the surrogate and the mean KL(old || new) of the task-batched ``adapted`` parameters"""
        mean, log_std = self.curvature.distribution(adapted, self.post)
        log_probs = gaussian_log_prob(mean, log_std, self.post.actions)
        loss = surrogate_loss(log_probs, self.old_log_probs, self.advantages, self.post.masks).mean()
        kl = episode_mean(gaussian_kl(mean, log_std, self.old_mean, self.old_log_std), self.post.masks).mean()
        return float(loss), float(kl)


def trpo_outer_step(
    policy: MetaPolicy,
    inner_steps: list[InnerStep],
    adapted: Params,
    post: EpisodeBatch,
    post_advantages: th.Tensor,
    *,
    fast_lr: float,
    first_order: bool,
    damping: float,
    target_kl: float,
    cg_max_steps: int,
    line_search_shrinking_factor: float,
    line_search_max_iter: int,
) -> OuterStep:
    """
    The outer TRPO step of MAML on the post-adaptation surrogate (the policy is not changed: apply the result's
    ``parameters``).

    :param policy: the meta-policy, at the parameters the inner steps started from
    :param inner_steps: the iteration's inner steps (episodes, advantages, starting parameters); empty for joint
        training
    :param adapted: the task-batched adapted parameters, from which ``post`` was collected
    :param post: the post-adaptation episodes
    :param post_advantages: their advantages
    :param fast_lr: the inner steps' learning rate
    :param first_order: FOMAML (no second derivatives through the inner steps)
    :param damping: damping added to the Hessian-vector product
    :param target_kl: trust-region bound on the mean KL between old and new adapted policies
    :param cg_max_steps: conjugate gradient iterations
    :param line_search_shrinking_factor: step-fraction shrink factor of the backtracking line search
    :param line_search_max_iter: step fractions the line search tries at most
    """
    start = time.perf_counter()
    theta = policy.meta_parameters()
    products = curvature_for(policy)
    surrogate = PostAdaptationSurrogate(products, adapted, post, post_advantages)
    jacobians = inner_jacobian_products(products, inner_steps, fast_lr, first_order)
    # The meta-gradient by the chain rule through the inner steps: J^T times the gradient at the adapted parameters.
    meta_grads = jacobians.vjp(surrogate.gradient)
    gradient = flatten_params([meta_grads[name].sum(dim=0) for name in theta])
    timings = {"meta_gradient": time.perf_counter() - start}

    start = time.perf_counter()
    fisher = products.fisher_product(adapted, post, surrogate.caches)
    product = meta_hessian_vector_product(jacobians, fisher, adapted, damping)
    # Started at zero as in the reference (sb3-contrib's solver starts from noise): the step depends on the data only.
    direction = conjugate_gradient(product, -gradient, max_iter=cg_max_steps)
    # CG's iterate satisfies d^T H d = d^T b (Galerkin condition), saving one Hessian-vector product.
    curvature = float(th.dot(direction, -gradient).detach())
    timings["conjugate_gradient"] = time.perf_counter() - start
    old_loss = surrogate.loss
    theta_now = {name: p.detach().clone() for name, p in theta.items()}
    if not (np.isfinite(curvature) and curvature > 0):
        stats = {
            "train/surrogate_loss": old_loss,
            "train/kl": 0.0,
            "train/surrogate_improvement": 0.0,
            "train/line_search_steps": 0,
            "train/is_line_search_success": 0.0,
        }
        return OuterStep(theta_now, stats, {**timings, "line_search": 0.0})

    start = time.perf_counter()
    full_step = np.sqrt(2 * target_kl / curvature) * direction
    theta_flat = flatten_params(list(theta_now.values()))

    readapt = products.readaptation(inner_steps, fast_lr)

    def evaluate(fraction: float) -> tuple[float, float]:
        candidate = unflatten_params(theta_flat + fraction * full_step, theta_now)
        return surrogate.loss_and_kl(readapt(repeat_over_tasks(candidate, post.n_tasks)))

    result = backtracking_line_search(evaluate, old_loss, target_kl, line_search_shrinking_factor, line_search_max_iter)
    parameters = unflatten_params(theta_flat + result.step_fraction * full_step, theta_now) if result.accepted else theta_now
    timings["line_search"] = time.perf_counter() - start
    stats = {
        "train/surrogate_loss": old_loss,
        "train/kl": result.kl,
        "train/surrogate_improvement": old_loss - result.loss,
        "train/line_search_steps": result.n_steps,
        "train/is_line_search_success": float(result.accepted),
        "train/step_size": float(result.step_fraction * full_step.norm()),
    }
    return OuterStep(parameters, stats, timings)
