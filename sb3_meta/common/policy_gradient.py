"""Losses of MAML-TRPO on padded episode batches, per task.

Averaging follows pytorch-maml-rl: a quantity is summed over an episode's steps and divided by its length,
then averaged over episodes; MAML then averages over tasks.
"""

from __future__ import annotations

import math

import torch as th


def _check_log_std(log_std: th.Tensor, mean: th.Tensor) -> None:
    """Refuse a ``log_std`` that does not broadcast to ``mean``'s shape (e.g. one per task, ``[n, 1, 1, act_dim]``)."""
    try:
        shape = th.broadcast_shapes(log_std.shape, mean.shape)
    except RuntimeError:
        shape = None
    if shape != mean.shape:
        raise ValueError(f"log_std of shape {tuple(log_std.shape)} does not broadcast to the means' {tuple(mean.shape)}.")


def gaussian_log_prob(mean: th.Tensor, log_std: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """
    :param log_std: broadcasts to ``mean``'s shape
    :return: log-density of ``actions`` under ``N(mean, exp(log_std)**2)``, summed over the last dimension
    """
    _check_log_std(log_std, mean)
    # log_std is broadcast, not expanded: torch's exp on an expanded view is not vectorised (about 4x slower)
    return (-0.5 * ((actions - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(dim=-1)


def gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """
    :param log_std_p: broadcasts to ``mean_p``'s shape (``log_std_q`` likewise)
    :return: ``KL(p || q)`` of diagonal Gaussians, summed over the last dimension
    """
    _check_log_std(log_std_p, mean_p)
    _check_log_std(log_std_q, mean_q)
    var_ratio = th.exp(2 * (log_std_p - log_std_q))
    return (log_std_q - log_std_p + 0.5 * (var_ratio + ((mean_p - mean_q) / log_std_q.exp()) ** 2) - 0.5).sum(dim=-1)


def episode_mean(values: th.Tensor, masks: th.Tensor, n_batch_dims: int | None = None, keepdim: bool = False) -> th.Tensor:
    """
    The masked mean over episodes that pytorch-maml-rl uses everywhere: each episode's time average over its real
    steps, then their mean, so that an episode that ends early weighs as much as a full-length one.

    :param values: ``[..., n_episodes, horizon]``
    :param masks: same shape, 1 on real steps
    :param n_batch_dims: leading dimensions kept apart (``None``: all but the episode dimension); the dimensions
        between them and the time dimension are all episodes
    :param keepdim: keep the averaged dimensions with size 1 (to broadcast against ``values``)
    :return: ``[...]`` (``keepdim``: ``values``' shape with the averaged dimensions of size 1)
    """
    lengths = masks.sum(dim=-1, keepdim=True).clamp(min=1.0)
    per_episode = (values * masks).sum(dim=-1, keepdim=True) / lengths
    episode_dims = (values.dim() - 2,) if n_batch_dims is None else tuple(range(n_batch_dims, values.dim() - 1))
    mean = per_episode.mean(dim=episode_dims, keepdim=True) if episode_dims else per_episode
    return mean if keepdim else mean.reshape(values.shape[: values.dim() - 1 - len(episode_dims)])


def reinforce_loss(log_probs: th.Tensor, advantages: th.Tensor, masks: th.Tensor) -> th.Tensor:
    """
    Inner-loop loss, the vanilla policy gradient (Williams, 1992): ``-mean_i (1/T_i) sum_t log pi(a_t|s_t) A_t``.

    :return: one loss per leading index (task)
    """
    return -episode_mean(log_probs * advantages, masks)


def surrogate_loss(log_probs: th.Tensor, old_log_probs: th.Tensor, advantages: th.Tensor, masks: th.Tensor) -> th.Tensor:
    """
    TRPO surrogate (Schulman et al., 2015): ``-mean_i (1/T_i) sum_t exp(log pi - log pi_old) A_t``.

    :return: one loss per leading index (task)
    """
    return -episode_mean(th.exp(log_probs - old_log_probs) * advantages, masks)


def reinforce_weights(advantages: th.Tensor, masks: th.Tensor) -> th.Tensor:
    """
    :return: ``w`` with :func:`reinforce_loss` ``= -sum(w * log_probs)`` per task: ``A * mask / (T_i * n_episodes)``
    """
    lengths = masks.sum(dim=-1, keepdim=True).clamp(min=1.0)
    return advantages * masks / (lengths * masks.shape[-2])
