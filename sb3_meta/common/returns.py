"""Discounted returns and advantages on padded episodes, computed with one matrix product (no loop over time)."""

from __future__ import annotations

import torch as th

from sb3_meta.common.policy_gradient import episode_mean


def discount_matrix(horizon: int, discount: float, dtype: th.dtype = th.float32, device: th.device | str = "cpu") -> th.Tensor:
    """
    :return: ``[horizon, horizon]`` matrix ``M`` with ``M[s, t] = discount**(s - t)`` for ``s >= t``, else 0,
        so that ``x @ M`` gives ``sum_{s >= t} discount**(s-t) x_s`` in column ``t``.
    """
    steps = th.arange(horizon, device=device)
    exponents = (steps[:, None] - steps[None, :]).to(th.float64)
    matrix = th.where(exponents >= 0, discount ** exponents.clamp(min=0), th.zeros((), dtype=th.float64, device=device))
    return matrix.to(dtype)


def discounted_returns(rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """
    Reward-to-go ``G_t = sum_{s >= t} gamma**(s-t) r_s`` within each episode (no bootstrap at the horizon).

    :param rewards: ``[..., horizon]``
    :param masks: ``[..., horizon]`` 1 on real steps
    :param gamma: discount factor
    :return: ``[..., horizon]`` returns, zero on padding
    """
    matrix = discount_matrix(rewards.shape[-1], gamma, rewards.dtype, rewards.device)
    return ((rewards * masks) @ matrix) * masks


def generalized_advantages(
    rewards: th.Tensor, values: th.Tensor, masks: th.Tensor, gamma: float, gae_lambda: float
) -> th.Tensor:
    """
    GAE (Schulman et al., 2016): ``A_t = sum_l (gamma lambda)^l delta_{t+l}`` with
    ``delta_t = r_t + gamma V_{t+1} - V_t`` and ``V = 0`` after the episode's last step.
    With ``gae_lambda = 1`` this is ``G_t - V_t``.

    :param rewards: ``[..., horizon]``
    :param values: ``[..., horizon]`` baseline values
    :param masks: ``[..., horizon]``
    :return: ``[..., horizon]`` advantages, zero on padding
    """
    values = values * masks
    next_values = th.cat([values[..., 1:], th.zeros_like(values[..., :1])], dim=-1)
    deltas = (rewards + gamma * next_values - values) * masks
    matrix = discount_matrix(rewards.shape[-1], gamma * gae_lambda, rewards.dtype, rewards.device)
    return (deltas @ matrix) * masks


def normalize_advantages(advantages: th.Tensor, masks: th.Tensor, n_batch_dims: int = 1, eps: float = 1e-8) -> th.Tensor:
    """
    Standardise advantages within each batch of episodes as pytorch-maml-rl's ``weighted_normalize`` does: the
    mean and the (population) variance are averages over episodes of each episode's own time average, so an
    episode that ends early (goal reached) weighs as much as a full-length one.

    :param advantages: ``[*batch, *episodes, horizon]``
    :param masks: same shape, 1 on real steps
    :param n_batch_dims: leading dimensions that index separate batches (1: one batch per task)
    :return: normalised advantages, zero on padding
    """

    def mean(values: th.Tensor) -> th.Tensor:
        return episode_mean(values, masks, n_batch_dims, keepdim=True)

    centered = (advantages - mean(advantages)) * masks
    return centered / (mean(centered**2).sqrt() + eps)
