"""Exact curvature products of a diagonal-Gaussian MLP policy, batched over tasks, from cached activations.

MAML-TRPO's outer step spends nearly all its time in two products, applied ~11 times per iteration:

- ``S v``: the Hessian of the REINFORCE inner loss (pre-adaptation data) times a vector, which gives the inner
  update's Jacobian ``J = I - fast_lr * S``;
- ``F u``: the Fisher matrix (post-adaptation data) times a vector.

Autograd recomputes or re-traverses generic graphs for each product. Here the forward pass and the gradient's
backward pass are run once and cached; each product then only propagates tangents: forward-mode through the
layers (``R{z}``), then the R-operator of the backward pass (Pearlmutter, 1994, "Fast exact multiplication by
the Hessian"). The results are exact, equal to autograd's to float precision (see the tests).

A network qualifies when it is ``Linear`` layers with one activation from ``ACTIVATIONS`` between consecutive
ones, as SB3's ``create_mlp`` builds them; other networks use the autograd products.

Shapes: ``n`` tasks, ``N`` samples per task; weights ``[n, out, in]``, biases ``[n, out]``, data ``[n, N, ...]``.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch as th
from torch import nn

from sb3_meta.common.type_aliases import Params


def tanh(z: th.Tensor) -> th.Tensor:
    """
    ``tanh z`` as ``2 sigmoid(2 z) - 1``, equal to float rounding: torch's float32 ``tanh`` on CPU takes about
    twice as long as these three passes (``benchmarks/activation_speed.py``).
    """
    s = th.sigmoid(2 * z)
    # sigmoid's backward reads its output: it is overwritten only where no graph can record it
    return 2 * s - 1 if th.is_grad_enabled() else s.mul_(2).sub_(1)


def _tanh(z: th.Tensor, second: bool) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
    h = tanh(z)
    d1 = th.addcmul(h.new_ones(()), h, h, value=-1)
    return h, d1, (h * d1).mul_(-2) if second else None


def _relu(z: th.Tensor, second: bool) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
    d1 = (z > 0).to(z.dtype)
    return z * d1, d1, th.zeros_like(z) if second else None


Activation = Callable[[th.Tensor, bool], tuple[th.Tensor, th.Tensor, th.Tensor | None]]

#: activation -> ``(z, second) -> (value, first derivative, second derivative or None)`` at the pre-activation
ACTIVATIONS: dict[type[nn.Module], Activation] = {
    nn.Tanh: _tanh,
    nn.ReLU: _relu,
}


#: activation -> its value alone (forward passes that need no derivative)
ACTIVATION_VALUES: dict[type[nn.Module], Callable[[th.Tensor], th.Tensor]] = {nn.Tanh: tanh, nn.ReLU: th.relu}


class LinearNames(NamedTuple):
    """The parameter names of one Linear layer, as its module names them."""

    weight: str
    bias: str


@dataclass(frozen=True)
class MLPPlan:
    """
    The layers of a supported MLP: the parameter names of its Linear layers and the activations between, with
    their derivatives (:data:`ACTIVATIONS`) and alone (:data:`ACTIVATION_VALUES`).
    """

    layers: list[LinearNames]
    activations: list[Activation]
    values: list[Callable[[th.Tensor], th.Tensor]]

    @property
    def steps(self) -> list[LinearNames | Callable[[th.Tensor], th.Tensor]]:
        """:return: the layers and the activations' values in forward order (for :func:`mlp_forward`)"""
        steps: list[LinearNames | Callable[[th.Tensor], th.Tensor]] = []
        for k, layer in enumerate(self.layers):
            steps.append(layer)
            if k < len(self.values):
                steps.append(self.values[k])
        return steps


def mlp_plan(network: nn.Module, prefix: str) -> MLPPlan | None:
    """
    :param network: the mean network (an ``nn.Sequential``)
    :param prefix: name of ``network`` inside the policy (e.g. ``"mean_net"``)
    :return: its plan, or ``None`` when it is not Linear/activation layers alternating and ending with Linear
    """
    if not isinstance(network, nn.Sequential) or len(network) == 0:
        return None
    layers, activations, values = [], [], []
    expect_linear = True
    for name, module in network.named_children():
        if expect_linear and isinstance(module, nn.Linear) and module.bias is not None:
            layers.append(LinearNames(*dict(module.named_parameters(prefix=f"{prefix}.{name}"))))
        elif not expect_linear and type(module) in ACTIVATIONS:
            activations.append(ACTIVATIONS[type(module)])
            values.append(ACTIVATION_VALUES[type(module)])
        else:
            return None
        expect_linear = not expect_linear
    return MLPPlan(layers, activations, values) if not expect_linear else None


def _with_ones(tensor: th.Tensor) -> th.Tensor:
    """:return: ``tensor`` with a column of ones appended (its last dim + 1), so that one ``bmm`` adds the bias."""
    return th.cat([tensor, tensor.new_ones(*tensor.shape[:-1], 1)], dim=-1)


def _augmented(weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """:return: ``[weight | bias]``, ``[n, out, in + 1]``: the layer as one matrix acting on :func:`_with_ones` inputs."""
    return th.cat([weight, bias.unsqueeze(-1)], dim=-1)


class MLPCache:
    """
    Forward pass of the mean network at task-batched parameters on one block of samples, with what the tangent
    passes reuse.

    Layer inputs are stored with a column of ones (``[h, 1]``) and layers act as ``[W | b]``: each affine map, and
    each gradient of a weight together with its bias, is then one ``bmm``, with no pass that broadcasts a bias
    into the output. The per-sample tensors of the tangent passes are the memory traffic that bounds these
    products, so they are accumulated in place.
    """

    @th.no_grad()
    def __init__(self, plan: MLPPlan, params: Params, inputs: th.Tensor, second_derivatives: bool = False) -> None:
        """:param second_derivatives: also keep the activations' second derivatives (``backward(..., keep=True)``)"""
        self.plan = plan
        self.weights = [params[layer.weight] for layer in plan.layers]
        self.layer_inputs: list[th.Tensor] = []  # input of each Linear layer, with a ones column
        self.d1: list[th.Tensor] = []  # activation derivatives at each hidden pre-activation
        self.d2: list[th.Tensor | None] = []
        #: after ``backward(..., keep=True)``: the gradient at each Linear output, and ``q_k * d2_k``
        self.g: list[th.Tensor] = []
        self.q_d2: list[th.Tensor] = []
        hidden = inputs
        for k, layer in enumerate(plan.layers):
            self.layer_inputs.append(_with_ones(hidden))
            hidden = th.bmm(self.layer_inputs[k], _augmented(self.weights[k], params[layer.bias]).transpose(1, 2))
            if k < len(plan.activations):
                hidden, d1, d2 = plan.activations[k](hidden, second_derivatives)
                self.d1.append(d1)
                self.d2.append(d2)
        self.output = hidden

    def forward_tangent(self, tangent: Params) -> tuple[list[th.Tensor], list[th.Tensor]]:
        """
        :return: ``R{z_k}``, the directional derivatives of every Linear layer's output along ``tangent``, and
            ``R{h_k}``, those of every hidden layer's output (the next Linear layer's input)
        """
        r_z: list[th.Tensor] = []
        r_inputs: list[th.Tensor] = []
        for k, layer in enumerate(self.plan.layers):
            direction = _augmented(tangent[layer.weight], tangent[layer.bias])
            r = th.bmm(self.layer_inputs[k], direction.transpose(1, 2))
            if k > 0:
                r.baddbmm_(r_inputs[-1], self.weights[k].transpose(1, 2))
            r_z.append(r)
            if k < len(self.d1):
                r_inputs.append(self.d1[k] * r)
        return r_z, r_inputs

    def _parameter_grads(self, grads: Params, k: int, output_grad: th.Tensor) -> th.Tensor:
        """Store layer ``k``'s weight and bias gradients for ``output_grad`` (w.r.t. its output); :return: both."""
        layer = self.plan.layers[k]
        inputs = self.layer_inputs[k]
        # MKL's bmm is ~4x slower with a narrow right operand than with a narrow left one (the first layer's
        # in + 1 = 3 columns, the output layer's 2 rows): the narrow side goes left.
        if 2 * output_grad.shape[-1] < inputs.shape[-1]:
            both = th.bmm(output_grad.transpose(1, 2), inputs)
        else:
            both = th.bmm(inputs.transpose(1, 2), output_grad).transpose(1, 2)
        grads[layer.weight] = both[..., :-1]
        grads[layer.bias] = both[..., -1]
        return both

    def backward(self, output_grad: th.Tensor, keep: bool = False) -> Params:
        """
        Backpropagate ``output_grad`` (gradient w.r.t. the network output) to the parameters.

        :param keep: store ``g_k`` (gradient w.r.t. each Linear output) and ``q_k * d2_k`` for
            :meth:`backward_tangent` (the cache must keep second derivatives)
        :return: parameter gradients
        """
        grads: Params = {}
        g = output_grad
        kept_g: list[th.Tensor] = []
        kept_q_d2: list[th.Tensor] = []
        for k in reversed(range(len(self.plan.layers))):
            self._parameter_grads(grads, k, g)
            if keep:
                kept_g.insert(0, g)
            if k > 0:
                q = th.bmm(g, self.weights[k])
                if keep:
                    d2 = self.d2[k - 1]
                    assert d2 is not None, "backward(keep=True) needs a cache with second_derivatives=True"
                    kept_q_d2.insert(0, q * d2)
                g = q.mul_(self.d1[k - 1])
        if keep:
            self.g, self.q_d2 = kept_g, kept_q_d2
        return grads

    def backward_tangent(
        self,
        tangent: Params,
        r_z: list[th.Tensor],
        r_inputs: list[th.Tensor],
        r_output_grad: th.Tensor,
        folded: bool = False,
    ) -> Params:
        """
        R-operator of :meth:`backward` (after ``backward(..., keep=True)``): the directional derivative of the
        parameter gradients along ``tangent``, given the forward tangents and the derivative ``r_output_grad`` of
        the output gradient.

        :param folded: leave out the two terms of the second layer that :func:`first_layer_moments` gives
            (``g_1 R{h_0}^T`` in its weight's derivative and ``dW_1^T g_1`` in the first layer's)
        """
        out: Params = {}
        r_g = r_output_grad
        for k in reversed(range(len(self.plan.layers))):
            both = self._parameter_grads(out, k, r_g)
            if k > 0:
                if folded and k == 1:
                    r_q = th.bmm(r_g, self.weights[k])
                else:
                    both[..., :-1].add_(th.bmm(self.g[k].transpose(1, 2), r_inputs[k - 1]))
                    r_q = th.bmm(self.g[k], tangent[self.plan.layers[k].weight])
                    r_q.baddbmm_(r_g, self.weights[k])
                r_g = r_q.mul_(self.d1[k - 1]).addcmul_(self.q_d2[k - 1], r_z[k - 1])
        return out

    def first_layer_moments(self) -> th.Tensor:
        """
        ``M[n, c, a, b] = sum_s g_1[s, a] d1_0[s, b] x[s, c]`` (after ``backward(..., keep=True)``): with ``x`` the
        first layer's input (ones column included), ``d1_0`` its activation's derivative and ``g_1`` the gradient
        at the second layer's output. ``R{h_0} = d1_0 * (dW_0 x)`` makes the second layer's terms that involve the
        first layer's tangent contractions of ``M`` (:func:`fold_first_layer`): sums over the samples done once
        per cache instead of two matrix products per sample per product.
        """
        inputs, d1, g = self.layer_inputs[0], self.d1[0], self.g[1]
        n, samples, width = d1.shape
        outer = (inputs.unsqueeze(-1) * d1.unsqueeze(2)).view(n, samples, -1)  # [n, N, (in + 1) * H_0]
        return th.bmm(g.transpose(1, 2), outer).view(n, g.shape[-1], inputs.shape[-1], width).transpose(1, 2)


#: Samples per task in one block of a product. The tangent passes are memory-bound; blocks small enough to
#: stay in cache make them about twice as fast as whole-batch tensors (2-core benchmark, 20 tasks x 64 units).
BLOCK_SIZE = 256


def _blocks(*tensors: th.Tensor) -> Iterator[tuple[th.Tensor, ...]]:
    """:return: the per-sample ``tensors`` (dim 1) split together into blocks of :data:`BLOCK_SIZE` samples"""
    return zip(*(t.split(BLOCK_SIZE, dim=1) for t in tensors))


def _summed(products: list[Callable[[Params], Params]]) -> Callable[[Params], Params]:
    """:return: the sum of the blocks' ``products``"""

    def product(tangent: Params) -> Params:
        total = products[0](tangent)
        for block_product in products[1:]:
            for name, value in block_product(tangent).items():
                total[name] += value
        return total

    return product


def mlp_nll_gradient(
    plan: MLPPlan,
    log_std_name: str,
    params: Params,
    observations: th.Tensor,
    actions: th.Tensor,
    weights: th.Tensor,
    keep_curvature: bool = False,
) -> tuple[th.Tensor, Params, list[MLPCache]]:
    """
    The gradient of the weighted negative log-likelihood ``L = sum_n w_n (-log N(a_n; mu(s_n), exp(log_std)))`` of
    each task (the REINFORCE loss with ``w = advantage * mask / (episode length * n_episodes)``; TRPO's surrogate
    at the old policy has the same gradient), with no autograd graph.

    :param params: task-batched parameters
    :param observations: ``[n, N, obs_dim]``
    :param actions: ``[n, N, act_dim]``
    :param weights: ``[n, N]``
    :param keep_curvature: keep in the caches what :func:`mlp_inner_loss_hessian_product` needs of them
    :return: the mean network's output ``[n, N, act_dim]``, the task-batched gradient, and the forward pass's
        caches (one per block of samples), which :func:`mlp_fisher_product` and (``keep_curvature``)
        :func:`mlp_inner_loss_hessian_product` can reuse
    """
    inv_var = th.exp(-2 * params[log_std_name]).unsqueeze(1)  # [n, 1, act_dim]
    caches: list[MLPCache] = []
    total: Params = {}
    for o, a, w in _blocks(observations, actions, weights):
        cache = MLPCache(plan, params, o, second_derivatives=keep_curvature)
        diff = cache.output - a  # mu - a
        w_inv_var = w.unsqueeze(-1) * inv_var
        grads = cache.backward(w_inv_var * diff, keep=keep_curvature)
        grads[log_std_name] = (w.unsqueeze(-1) - w_inv_var * diff * diff).sum(dim=1)
        caches.append(cache)
        for name, value in grads.items():
            total[name] = total[name] + value if name in total else value
    return th.cat([cache.output for cache in caches], dim=1), {name: total[name] for name in params}, caches


#: one step of an MLP's batched forward: a Linear layer (by its parameter names) or an activation
ForwardStep = LinearNames | Callable[[th.Tensor], th.Tensor]


def mlp_forward(steps: list[ForwardStep], params: Params, inputs: th.Tensor) -> th.Tensor:
    """
    The MLP's forward with one parameter set per task, as batched matrix products (autograd sees it).

    :param steps: the layers and activations in order (:meth:`MLPPlan.steps`, or a policy's own)
    :param params: task-batched parameters
    :param inputs: ``[n, N, in]``
    :return: ``[n, N, out]``
    """
    hidden = inputs
    for step in steps:
        if isinstance(step, LinearNames):
            hidden = th.baddbmm(params[step.bias].unsqueeze(1), hidden, params[step.weight].transpose(1, 2))
        else:
            hidden = step(hidden)
    return hidden


@th.no_grad()
def mlp_mean(plan: MLPPlan, params: Params, observations: th.Tensor) -> th.Tensor:
    """
    :param params: task-batched parameters
    :param observations: ``[n, N, obs_dim]``
    :return: the mean network's output ``[n, N, act_dim]``, with no autograd graph, in blocks of samples
    """
    return th.cat([mlp_forward(plan.steps, params, block) for block in observations.split(BLOCK_SIZE, dim=1)], dim=1)


#: Widest first-layer input (ones column included) whose tangent terms are folded into per-cache moments
#: (:meth:`MLPCache.first_layer_moments`): they cost ``in + 1`` matrix products per cache, and save two per sample
#: per product, of which the outer step takes ~21 per cache (Navigation2D's 2-feature input: 3).
MAX_FOLDED_INPUTS = 16


def fold_first_layer(moments: th.Tensor, plan: MLPPlan, tangent: Params, out: Params) -> None:
    """
    Add to ``out`` (a ``backward_tangent(..., folded=True)`` sum) the terms it left out, from the moments of
    :meth:`MLPCache.first_layer_moments` summed over the samples.
    """
    first, second = plan.layers[0], plan.layers[1]
    first_direction = _augmented(tangent[first.weight], tangent[first.bias])  # [n, H_0, in + 1]
    out[second.weight] = out[second.weight] + (moments * first_direction.transpose(1, 2).unsqueeze(2)).sum(1)
    both = (moments * tangent[second.weight].unsqueeze(1)).sum(2).transpose(1, 2)  # [n, H_0, in + 1]
    out[first.weight] = out[first.weight] + both[..., :-1]
    out[first.bias] = out[first.bias] + both[..., -1]


def mlp_inner_loss_hessian_product(
    plan: MLPPlan,
    log_std_name: str,
    params: Params,
    observations: th.Tensor,
    actions: th.Tensor,
    weights: th.Tensor,
    caches: list[MLPCache] | None = None,
) -> Callable[[Params], Params]:
    """
    ``v -> S v`` for the weighted negative log-likelihood ``L = sum_n w_n (-log N(a_n; mu(s_n), exp(log_std)))``
    of each task (the REINFORCE loss with ``w = advantage * mask / (episode length * n_episodes)``).

    :param plan: the mean network's plan
    :param log_std_name: name of the log-std parameter
    :param params: task-batched parameters
    :param observations: ``[n, N, obs_dim]``
    :param actions: ``[n, N, act_dim]``
    :param weights: ``[n, N]``
    :param caches: the caches of ``mlp_nll_gradient(..., keep_curvature=True)`` on the same arguments, so that its
        forward and backward passes are not run again
    :return: the task-batched Hessian-vector product
    """
    if caches is None:
        caches = mlp_nll_gradient(plan, log_std_name, params, observations, actions, weights, keep_curvature=True)[2]
    folded = len(plan.layers) > 1 and observations.shape[-1] + 1 <= MAX_FOLDED_INPUTS
    inv_var = th.exp(-2 * params[log_std_name]).unsqueeze(1)  # [n, 1, act_dim]
    blocks = _cached_blocks(caches, actions, weights)
    sum_of_blocks = _summed([_inner_loss_hessian_block(cache, log_std_name, inv_var, a, w, folded) for cache, a, w in blocks])
    if not folded:
        return sum_of_blocks
    moments = functools.reduce(operator.add, [cache.first_layer_moments() for cache in caches])

    def product(tangent: Params) -> Params:
        out = sum_of_blocks(tangent)
        fold_first_layer(moments, plan, tangent, out)
        return out

    return product


def _cached_blocks(caches: list[MLPCache], *tensors: th.Tensor) -> list[tuple[Any, ...]]:
    """:return: each cache with its block of the per-sample ``tensors``"""
    blocks = list(_blocks(*tensors))
    if len(blocks) != len(caches) or any(c.output.shape[1] != b[0].shape[1] for c, b in zip(caches, blocks)):
        raise ValueError(f"{len(caches)} caches do not cover the {len(blocks)} blocks of the samples given with them.")
    return [(cache, *block) for cache, block in zip(caches, blocks)]


def _inner_loss_hessian_block(
    cache: MLPCache, log_std_name: str, inv_var: th.Tensor, actions: th.Tensor, weights: th.Tensor, folded: bool
) -> Callable[[Params], Params]:
    """:return: ``v -> S v`` on one block of samples (without the folded terms when ``folded``)"""
    if not cache.g:
        raise ValueError("S v needs the caches of mlp_nll_gradient(..., keep_curvature=True).")
    diff = cache.output - actions  # mu - a
    w_inv_var = weights.unsqueeze(-1) * inv_var

    def product(tangent: Params) -> Params:
        r_z, r_inputs = cache.forward_tangent(tangent)
        r_mean = r_z[-1]
        sigma = tangent[log_std_name].unsqueeze(1)
        r_output_grad = w_inv_var * (r_mean - 2 * diff * sigma)
        out = cache.backward_tangent(tangent, r_z, r_inputs, r_output_grad, folded=folded)
        out[log_std_name] = (2 * w_inv_var * diff * (diff * sigma - r_mean)).sum(dim=1)
        return out

    return product


def mlp_fisher_product(
    plan: MLPPlan,
    log_std_name: str,
    params: Params,
    observations: th.Tensor,
    step_weights: th.Tensor,
    caches: list[MLPCache] | None = None,
) -> Callable[[Params], Params]:
    """
    ``u -> F u`` with ``F = J^T diag(w / sigma**2, 2 w) J``: the Hessian of ``sum_n w_n KL(pi_new || pi_params)``
    at ``pi_new = pi_params`` (see :func:`sb3_meta.maml.trpo.gaussian_fisher_product`, its autograd twin).

    :param observations: ``[n, N, obs_dim]``
    :param step_weights: ``[n, N]``
    :param caches: the forward pass of ``params`` on ``observations`` (e.g. :func:`mlp_nll_gradient`'s), reused
    """
    if caches is None:
        caches = [MLPCache(plan, params, block) for block in observations.split(BLOCK_SIZE, dim=1)]
    inv_var = th.exp(-2 * params[log_std_name]).unsqueeze(1)  # [n, 1, act_dim]
    return _summed([_fisher_block(cache, log_std_name, inv_var, w) for cache, w in _cached_blocks(caches, step_weights)])


def _fisher_block(
    cache: MLPCache, log_std_name: str, inv_var: th.Tensor, step_weights: th.Tensor
) -> Callable[[Params], Params]:
    mean_weights = step_weights.unsqueeze(-1) * inv_var
    log_std_weights = 2 * step_weights.sum(dim=1, keepdim=True)  # [n, 1]

    def product(tangent: Params) -> Params:
        r_mean = cache.forward_tangent(tangent)[0][-1]
        out = cache.backward(mean_weights * r_mean)
        out[log_std_name] = log_std_weights * tangent[log_std_name]
        return out

    return product
