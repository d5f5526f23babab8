"""Pieces of the TRPO outer step: parameter flattening, the Gaussian Fisher-vector product and the
backtracking line search (Schulman et al., 2015)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch as th

from sb3_meta.common.type_aliases import Params


def flatten_params(tensors: Sequence[th.Tensor], n_batch_dims: int = 0) -> th.Tensor:
    """:return: the tensors flattened (after ``n_batch_dims`` leading dims) and concatenated."""
    return th.cat([t.reshape(*t.shape[:n_batch_dims], -1) for t in tensors], dim=-1)


def unflatten_params(vector: th.Tensor, like: Params) -> Params:
    """:return: ``vector`` split and reshaped like the tensors of ``like``."""
    out, offset = {}, 0
    for name, tensor in like.items():
        out[name] = vector[offset : offset + tensor.numel()].view_as(tensor)
        offset += tensor.numel()
    return out


def gaussian_fisher_product(
    distribution_fn: Callable[[Params], tuple[th.Tensor, th.Tensor]], params: Params, step_weights: th.Tensor
) -> Callable[[Params], Params]:
    """
    Fisher-vector product ``F u = J^T D J u`` of a diagonal-Gaussian policy, where ``J`` is the Jacobian of the
    distribution parameters ``(mean, log_std)`` and ``D = diag(w / sigma**2, 2 w)`` with per-step weights ``w``.
    This equals the Hessian of ``sum_steps w KL(pi_new || pi_params)`` at ``pi_new = pi_params`` exactly: there the
    KL's gradient vanishes, so only this Gauss-Newton term remains (Martens, 2014, sec. 9).

    The graph of ``J^T z`` is built once; each product then runs ``J u = d<J^T z, u>/dz`` and ``J^T (D J u)``
    through the cached graphs, without recomputing the forward pass.

    :param distribution_fn: parameters -> mean ``[..., act_dim]`` and log-std (broadcastable to the mean)
    :param params: the point of the product
    :param step_weights: weights of the KL's average, shaped like the mean without its last dimension
    :return: a function mapping a tangent (same structure as ``params``) to ``F u``
    """
    leaves = [p.detach().requires_grad_(True) for p in params.values()]
    mean, log_std = distribution_fn(dict(zip(params, leaves)))
    dummies = (th.zeros_like(mean, requires_grad=True), th.zeros_like(log_std, requires_grad=True))
    transposed = th.autograd.grad((mean, log_std), leaves, grad_outputs=dummies, create_graph=True)
    mean_weights = step_weights.unsqueeze(-1) * th.exp(-2 * log_std.detach())
    log_std_weights = (2 * step_weights.unsqueeze(-1)).expand_as(mean).sum_to_size(log_std.shape)

    def product(tangent: Params) -> Params:
        d_mean, d_log_std = th.autograd.grad(transposed, dummies, grad_outputs=list(tangent.values()), retain_graph=True)
        out = th.autograd.grad(
            (mean, log_std), leaves, grad_outputs=(mean_weights * d_mean, log_std_weights * d_log_std), retain_graph=True
        )
        return dict(zip(params, out))

    return product


def hessian_vector_product(loss_fn: Callable[[Params], th.Tensor], params: Params) -> Callable[[Params], Params]:
    """
    ``v -> (d^2 loss / d params^2) v`` by double backward through a cached gradient graph (the generic
    counterpart of :func:`sb3_meta.maml.mlp_curvature.mlp_inner_loss_hessian_product`).

    :param loss_fn: parameters -> losses (summed before differentiating; task-batched losses stay separate)
    :param params: the point of the product
    """
    leaves = [p.detach().requires_grad_(True) for p in params.values()]
    grads = th.autograd.grad(loss_fn(dict(zip(params, leaves))).sum(), leaves, create_graph=True)

    def product(tangent: Params) -> Params:
        out = th.autograd.grad(grads, leaves, grad_outputs=list(tangent.values()), retain_graph=True, allow_unused=True)
        return {name: th.zeros_like(leaf) if o is None else o for name, leaf, o in zip(params, leaves, out)}

    return product


def conjugate_gradient(
    matrix_vector_product: Callable[[th.Tensor], th.Tensor], b: th.Tensor, max_iter: int = 10, residual_tol: float = 1e-10
) -> th.Tensor:
    """
    Conjugate gradient for ``A x = b`` (``A`` symmetric positive definite) started at ``x = 0``, as
    pytorch-maml-rl's and rllab's TRPO. sb3-contrib's solver starts at ``1e-4 * randn``: that makes the TRPO
    step a random function of the data (about 9% of its norm after 100 Navigation2D iterations) and breaks the
    Galerkin identity ``x^T A x = x^T b`` that the step's scaling relies on; from zero both hold exactly.

    :param matrix_vector_product: ``v -> A v``
    :param b: right-hand side
    :param max_iter: iterations (matrix-vector products)
    :param residual_tol: stop once the squared residual norm is below this
    :return: the approximate solution
    """
    x = th.zeros_like(b)
    residual = b.clone()
    direction = b.clone()
    residual_norm = th.dot(residual, residual)
    for _ in range(max_iter):
        if residual_norm < residual_tol:
            break
        product = matrix_vector_product(direction)
        alpha = residual_norm / th.dot(direction, product)
        x += alpha * direction
        residual -= alpha * product
        new_residual_norm = th.dot(residual, residual)
        direction = residual + (new_residual_norm / residual_norm) * direction
        residual_norm = new_residual_norm
    return x


@dataclass(frozen=True)
class LineSearchResult:
    """Outcome of :func:`backtracking_line_search`."""

    accepted: bool
    step_fraction: float
    n_steps: int
    loss: float
    kl: float


def backtracking_line_search(
    evaluate: Callable[[float], tuple[float, float]],
    old_loss: float,
    target_kl: float,
    shrinking_factor: float = 0.8,
    max_iter: int = 15,
) -> LineSearchResult:
    """
    Try the step fractions ``1, c, c**2, ...`` and accept the first one whose loss is finite and lower than
    ``old_loss`` and whose KL is finite and at most ``target_kl``.

    :param evaluate: step fraction -> (loss, KL) at ``theta + fraction * full_step``
    :param old_loss: loss at ``theta``
    :param target_kl: KL bound
    :param shrinking_factor: ``c``
    :param max_iter: number of fractions tried
    :return: the accepted fraction, or ``accepted=False`` (keep ``theta``) when none qualifies
    """
    fraction = 1.0
    for step in range(1, max_iter + 1):
        loss, kl = evaluate(fraction)
        if math.isfinite(loss) and math.isfinite(kl) and loss < old_loss and kl <= target_kl:
            return LineSearchResult(True, fraction, step, loss, kl)
        fraction *= shrinking_factor
    return LineSearchResult(False, 0.0, max_iter, old_loss, 0.0)
