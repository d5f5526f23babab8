"""Policies for MAML: a diagonal-Gaussian MLP whose parameters can be swapped functionally."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn
from torch.func import functional_call

from sb3_meta.common.type_aliases import Params
from sb3_meta.maml.mlp_curvature import ACTIVATION_VALUES, ForwardStep, LinearNames, MLPPlan, mlp_forward, mlp_plan
from sb3_meta.utils.checks import check_finite_number, is_integer

#: the name of the state-independent log-std parameter (the MLP caches treat it apart from the mean network's)
LOG_STD = "log_std"


def _layer_function(module: nn.Module) -> Callable[[th.Tensor], th.Tensor]:
    """:return: ``module`` as a function: the faster equivalent of its activation (:data:`ACTIVATION_VALUES`), or itself"""
    return ACTIVATION_VALUES.get(type(module), module)


def check_policy_kwargs(policy_kwargs: Any, strict: bool) -> None:
    """
    Check :class:`MetaPolicy`'s arguments in ``policy_kwargs`` before anything is built.

    :param strict: also reject names MetaPolicy does not take (``False`` for a subclass, which may take others)
    :raises ValueError: naming the argument at fault and what it must be
    """
    if policy_kwargs is None:
        return
    if not isinstance(policy_kwargs, dict):
        raise ValueError(f"policy_kwargs must be a dict such as {{'net_arch': [64, 64]}}, got {policy_kwargs!r}.")
    known = {"net_arch", "activation_fn", "log_std_init"}
    if strict and set(policy_kwargs) - known:
        raise ValueError(f"Unknown policy_kwargs {sorted(set(policy_kwargs) - known)}: MetaPolicy takes {sorted(known)}.")
    net_arch = policy_kwargs.get("net_arch", [])
    if not isinstance(net_arch, (list, tuple)) or not all(is_integer(size) and size >= 1 for size in net_arch):
        raise ValueError(f"policy_kwargs['net_arch'] must be a list of layer sizes >= 1 such as [64, 64], got {net_arch!r}.")
    activation = policy_kwargs.get("activation_fn", nn.Tanh)
    if not (isinstance(activation, type) and issubclass(activation, nn.Module)):
        raise ValueError(
            f"policy_kwargs['activation_fn'] must be a torch.nn.Module class such as torch.nn.Tanh (not an instance "
            f"or a name; run configs take the names), got {activation!r}."
        )
    log_std_init = policy_kwargs.get("log_std_init", 0.0)
    check_finite_number("policy_kwargs['log_std_init']", log_std_init)


class MetaPolicy(BasePolicy):
    """
    Gaussian MLP policy of pytorch-maml-rl: ``mean = MLP(obs)``, a state-independent log-std that is a
    parameter (adapted in the inner loop too), Xavier-uniform weights and zero biases.

    ``forward(obs)`` returns ``(mean, log_std)``; :meth:`distribution_params` evaluates it with any
    parameter dict (``torch.func.functional_call``), batched over tasks when the parameters carry a task axis.

    :param observation_space: observation space
    :param action_space: action space (Box)
    :param net_arch: hidden layer sizes
    :param activation_fn: activation function
    :param log_std_init: initial log standard deviation
    :param normalize_images: unused (vector observations); kept for SB3's signature
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int] | tuple[int, ...] = (64, 64),
        activation_fn: type[nn.Module] = nn.Tanh,
        log_std_init: float = 0.0,
        normalize_images: bool = True,
    ) -> None:
        if not isinstance(action_space, spaces.Box):
            raise ValueError(f"MetaPolicy needs a Box action space, got {action_space!r}.")
        super().__init__(observation_space, action_space, normalize_images=normalize_images)
        self.net_arch = list(net_arch)
        self.activation_fn = activation_fn
        self.log_std_init = log_std_init
        obs_dim = int(np.prod(observation_space.shape))  # type: ignore[arg-type]
        act_dim = int(np.prod(action_space.shape))
        self.mean_net = nn.Sequential(*create_mlp(obs_dim, act_dim, self.net_arch, activation_fn))
        self.log_std = nn.Parameter(th.full((act_dim,), float(log_std_init)))
        for module in self.mean_net.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                nn.init.zeros_(module.bias)
        self.action_dist = DiagGaussianDistribution(act_dim)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(net_arch=self.net_arch, activation_fn=self.activation_fn, log_std_init=self.log_std_init)
        return data

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:  # type: ignore[override]
        """:return: mean ``[..., act_dim]`` and log-std ``[act_dim]`` of the action distribution."""
        flat = obs.to(self.log_std.dtype).flatten(start_dim=obs.dim() - len(self.observation_space.shape))  # type: ignore[arg-type]
        hidden = flat
        for module in self.mean_net:
            hidden = _layer_function(module)(hidden)
        return hidden, self.log_std

    def meta_parameters(self) -> Params:
        """:return: the parameters MAML adapts and meta-learns, by name."""
        return dict(self.named_parameters())

    def distribution_params(self, params: Params, obs: th.Tensor, batched: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """
        Evaluate the policy with parameters ``params``.

        :param params: parameter dict; with ``batched=True`` each tensor has a leading task axis
        :param obs: ``[n_tasks, ...]`` when batched, else any leading shape
        :return: mean and log-std
        """
        if not batched:
            return functional_call(self, params, (obs,), tie_weights=False)
        n_tasks = obs.shape[0]
        flat = obs.to(params[LOG_STD].dtype).reshape(n_tasks, -1, *self.observation_space.shape)  # type: ignore[misc]
        flat = flat.flatten(start_dim=2)
        if self._is_plain_mlp:
            mean = self._batched_mlp(params, flat)
        else:
            shape = self.observation_space.shape
            mean = th.func.vmap(lambda p, o: functional_call(self, p, (o.unflatten(-1, shape),), tie_weights=False)[0])(
                params, flat
            )
        mean = mean.reshape(*obs.shape[: obs.dim() - len(self.observation_space.shape)], mean.shape[-1])  # type: ignore[arg-type]
        log_std = params[LOG_STD]
        # [n_tasks, act_dim] -> [n_tasks, 1, ..., 1, act_dim] so that it broadcasts against the mean
        return mean, log_std.reshape(n_tasks, *([1] * (mean.dim() - 2)), log_std.shape[-1])

    def curvature_plan(self) -> MLPPlan | None:
        """:return: the mean network's plan for the exact cached curvature products, ``None`` if unsupported."""
        return mlp_plan(self.mean_net, "mean_net")

    @property
    def _is_plain_mlp(self) -> bool:
        """Whether ``mean_net`` is Linear layers and parameter-free activations only."""
        return all(isinstance(m, nn.Linear) or not any(True for _ in m.parameters()) for m in self.mean_net)

    def _batched_mlp(self, params: Params, obs: th.Tensor) -> th.Tensor:
        """
        ``mean_net`` with one weight set per task (:func:`~sb3_meta.maml.mlp_curvature.mlp_forward`): the same maths
        as ``vmap`` over ``functional_call``, but its double-backward (the TRPO step's hot path) is about 10% faster.

        :param params: task-batched parameters
        :param obs: ``[n_tasks, n, obs_dim]``
        :return: ``[n_tasks, n, act_dim]``
        """
        steps: list[ForwardStep] = []
        for name, module in self.mean_net.named_children():
            if isinstance(module, nn.Linear):
                steps.append(LinearNames(*dict(module.named_parameters(prefix=f"mean_net.{name}"))))
            else:
                steps.append(_layer_function(module))
        return mlp_forward(steps, params, obs)

    def get_distribution(self, obs: th.Tensor) -> DiagGaussianDistribution:
        """:return: a new SB3 distribution object (not the shared ``self.action_dist``)."""
        mean, log_std = self(obs)
        return DiagGaussianDistribution(mean.shape[-1]).proba_distribution(mean, log_std)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:  # type: ignore[override]
        mean, log_std = self(observation)
        if deterministic:
            return mean
        return mean + log_std.exp() * th.randn_like(mean)


MlpPolicy = MetaPolicy
