"""The Meta-ADR discriminator: tells pre-adaptation transitions (label 0) from post-adaptation ones (label 1)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_meta.utils.checks import check_count, check_finite_number, is_number

Transitions = tuple[th.Tensor, th.Tensor, th.Tensor]


def log_probability_reward(logits: th.Tensor) -> float:
    """
    The paper's reward, ``log(mean sigmoid(logit)) - log(0.5)``: in ``(-inf, log 2]``, positive when the transitions
    look post-adaptation. It saturates: as the discriminator grows confident on post transitions, every task's
    reward tends to ``log 2`` and the differences between tasks shrink with ``1 - D``.

    :param logits: ``[n]`` the discriminator's logits of one task's post-adaptation transitions
    """
    mean = float(th.sigmoid(logits).mean())
    return math.log(max(mean, 1e-8)) - math.log(0.5)


def mean_logit_reward(logits: th.Tensor) -> float:
    """
    ``mean logit``: the mean log-odds of "post-adaptation", 0 where the discriminator cannot tell; unbounded, so a
    confident discriminator still ranks the tasks by how far apart their pre/post transitions look.

    :param logits: ``[n]`` the discriminator's logits of one task's post-adaptation transitions
    """
    return float(logits.mean())


#: the particle rewards a discriminator can give, by name (see :meth:`TransitionDiscriminator.reward`)
REWARD_FORMS = {"log_probability": log_probability_reward, "mean_logit": mean_logit_reward}


def check_discriminator_options(reward_form: str, label_smoothing: float) -> None:
    """:raises ValueError: unless ``reward_form`` is one of :data:`REWARD_FORMS` and ``0 <= label_smoothing < 1``"""
    if reward_form not in REWARD_FORMS:
        raise ValueError(f"reward_form must be one of {', '.join(repr(f) for f in REWARD_FORMS)}, got {reward_form!r}.")
    if not (is_number(label_smoothing) and 0 <= label_smoothing < 1):
        raise ValueError(f"label_smoothing must be a number in [0, 1), got {label_smoothing!r}.")


def smoothed_labels(n_pre: int, n_post: int, label_smoothing: float) -> th.Tensor:
    """
    :return: BCE targets of ``n_pre`` pre-adaptation then ``n_post`` post-adaptation transitions: ``eps / 2`` and
        ``1 - eps / 2`` with ``eps = label_smoothing`` (0 and 1 without smoothing), which keep the optimal logit
        finite, at ``log((1 - eps / 2) / (eps / 2))``
    """
    return th.cat([th.full((n_pre,), label_smoothing / 2), th.full((n_post,), 1 - label_smoothing / 2)])


class TransitionDiscriminator:
    """
    ``D(s, a, s') = P(post-adaptation | s, a, s')``: an MLP with tanh hidden layers and one logit, trained with
    binary cross-entropy on minibatches drawn over *transitions* (the ADR code drew indices over the feature
    dimension, a bug).

    :param input_dim: ``2 * obs_dim + act_dim``
    :param hidden_sizes: hidden layers
    :param lr: Adam learning rate
    :param batch_size: transitions drawn per class for each update
    :param seed: seed of initialisation and minibatch draws
    :param reward_form: the particle reward of a task's post-adaptation transitions: ``"log_probability"`` (the
        paper's ``log(mean D) - log 0.5``, :func:`log_probability_reward`) or ``"mean_logit"``
        (:func:`mean_logit_reward`)
    :param label_smoothing: ``eps`` of the BCE targets ``eps / 2`` (pre) and ``1 - eps / 2`` (post), in ``[0, 1)``
    """

    def __init__(
        self,
        input_dim: int,
        hidden_sizes: Sequence[int] = (128, 128),
        lr: float = 3e-3,
        batch_size: int = 320,
        seed: int | None = None,
        reward_form: str = "log_probability",
        label_smoothing: float = 0.0,
    ) -> None:
        check_discriminator_options(reward_form, label_smoothing)
        check_count("discriminator_batch_size", batch_size)
        check_finite_number("discriminator_lr", lr, above=0)
        self.input_dim = input_dim
        self.hidden_sizes = tuple(hidden_sizes)
        self.lr = lr
        self.batch_size = batch_size
        self.reward_form = reward_form
        self.label_smoothing = label_smoothing
        self.rng = np.random.default_rng(seed)
        self._build(int(self.rng.integers(2**31 - 1)))

    def reset(self, torch_seed: int) -> None:
        """Forget what was learnt: a new network (initialised from ``torch_seed``) and a new optimiser."""
        self._build(torch_seed)

    def _build(self, torch_seed: int) -> None:
        layers: list[nn.Module] = []
        in_dim = self.input_dim
        with th.random.fork_rng(devices=[]):
            th.manual_seed(torch_seed)
            for size in self.hidden_sizes:
                layers += [nn.Linear(in_dim, size), nn.Tanh()]
                in_dim = size
            layers.append(nn.Linear(in_dim, 1))
            self.network = nn.Sequential(*layers)
        self.optimizer = th.optim.Adam(self.network.parameters(), lr=self.lr, foreach=True)

    @staticmethod
    def features(transitions: Transitions) -> th.Tensor:
        """:return: ``[n, input_dim]`` concatenation of ``(s, a, s')``, flattened."""
        return th.cat([t.reshape(t.shape[0], -1).float() for t in transitions], dim=-1)

    def logits(self, transitions: Transitions) -> th.Tensor:
        return self.network(self.features(transitions)).squeeze(-1)

    def probabilities(self, transitions: Transitions) -> th.Tensor:
        """:return: ``D(s, a, s')`` per transition."""
        with th.no_grad():
            return th.sigmoid(self.logits(transitions))

    def reward(self, transitions: Transitions) -> float:
        """
        The particle reward of a task from its post-adaptation transitions, in the form ``reward_form``: positive
        when they look post-adaptation, i.e. when adaptation changes behaviour noticeably.
        """
        with th.no_grad():
            return REWARD_FORMS[self.reward_form](self.logits(transitions))

    def train(self, pre: Transitions, post: Transitions, n_updates: int) -> dict[str, float]:
        """
        ``n_updates`` Adam steps of BCE on ``batch_size`` pre (label 0) and post (label 1) transitions each, the
        targets smoothed by ``label_smoothing``.

        :return: loss and accuracy (against the hard labels) of the last minibatch
        """
        pre_x, post_x = self.features(pre), self.features(post)
        labels = th.cat([th.zeros(self.batch_size), th.ones(self.batch_size)])
        targets = smoothed_labels(self.batch_size, self.batch_size, self.label_smoothing)
        loss = th.zeros(())
        accuracy = 0.0
        for _ in range(n_updates):
            pre_batch = pre_x[self.rng.integers(len(pre_x), size=self.batch_size)]
            post_batch = post_x[self.rng.integers(len(post_x), size=self.batch_size)]
            inputs = th.cat([pre_batch, post_batch])
            logits = self.network(inputs).squeeze(-1)
            loss = nn.functional.binary_cross_entropy_with_logits(logits, targets)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            accuracy = float(((logits > 0).float() == labels).float().mean())
        return {"loss": float(loss.detach()), "accuracy": accuracy}

    def accuracy(self, pre: Transitions, post: Transitions, max_samples: int | None = 4096) -> float:
        """
        :param max_samples: evaluate on at most this many transitions of each class, drawn at random
        :return: classification accuracy on ``pre`` (label 0) and ``post`` (label 1)
        """
        pre, post = self._subsample(pre, max_samples), self._subsample(post, max_samples)
        with th.no_grad():
            correct = (self.logits(pre) <= 0).float().sum() + (self.logits(post) > 0).float().sum()
        return float(correct) / (len(pre[0]) + len(post[0]))

    def _subsample(self, transitions: Transitions, max_samples: int | None) -> Transitions:
        n = len(transitions[0])
        if max_samples is None or n <= max_samples:
            return transitions
        index = th.as_tensor(self.rng.choice(n, size=max_samples, replace=False))
        return tuple(t[index] for t in transitions)  # type: ignore[return-value]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("network")
        state.pop("optimizer")
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A discriminator pickled before these options existed goes on as it trained then.
        self.__dict__.update({"reward_form": "log_probability", "label_smoothing": 0.0, **state})
        self._build(0)
