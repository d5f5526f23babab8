"""Stein Variational Policy Gradient (SVPG) particles that propose tasks, as in Active Domain Randomization.

Each particle is an actor-critic agent in the *task MDP*: its state is a normalised task ``x`` in ``[0, 1]^d``,
its action a direction, its next state ``clip(x + max_step_length * a, 0, 1)`` (the proposed task) and its
reward the curriculum's score of that task. The particles' actors are updated together by the Stein variational
gradient, which pulls each one up its own policy gradient and pushes them apart in parameter space.

Paper: https://arxiv.org/abs/1704.02399 (SVPG), https://arxiv.org/abs/1904.04762 (ADR)
Code: the task MDP follows https://github.com/montrealrobotics/active-domainrand, with its two Stein-update bugs
fixed (an elementwise, not a dot, product of kernel and gradients; the repulsive term with the right sign).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn
from torch.nn.utils import parameters_to_vector, vector_to_parameters


def pairwise_squared_distances(points: th.Tensor) -> th.Tensor:
    """:return: ``[n, n]`` matrix of ``||x_i - x_j||^2`` for ``points [n, p]``."""
    return th.cdist(points, points).pow(2)


def median_bandwidth(squared_distances: th.Tensor) -> float:
    """
    Median heuristic of SVGD (Liu and Wang, 2016): ``h = median_{i<j} ||x_i - x_j||^2 / log(n + 1)``.

    :return: ``h``, or 1.0 when all points coincide (the kernel is then constant and ``h`` irrelevant)
    """
    n = squared_distances.shape[0]
    upper = squared_distances[th.triu_indices(n, n, offset=1).unbind()]
    if upper.numel() == 0:
        return 1.0
    bandwidth = float(upper.median()) / math.log(n + 1)
    return bandwidth if bandwidth > 1e-12 else 1.0


def rbf_kernel(points: th.Tensor, bandwidth: float | None = None) -> tuple[th.Tensor, float]:
    """
    :param points: ``[n, p]``
    :param bandwidth: ``h``; the median heuristic when ``None``
    :return: ``K [n, n]`` with ``K_ij = exp(-||x_i - x_j||^2 / h)``, and ``h``
    """
    squared = pairwise_squared_distances(points)
    h = median_bandwidth(squared) if bandwidth is None else bandwidth
    return th.exp(-squared / h), h


def stein_direction(points: th.Tensor, gradients: th.Tensor, temperature: float, bandwidth: float | None = None) -> th.Tensor:
    """
    Stein variational ascent direction (Liu et al., 2017):
    ``phi_i = (1/n) sum_j [K_ij g_j / temperature + grad_{x_j} K(x_j, x_i)]``, with
    ``grad_{x_j} K(x_j, x_i) = (2 / h) K_ij (x_i - x_j)``, the term that pushes particles apart.

    :param points: ``[n, p]`` particle parameters
    :param gradients: ``[n, p]`` gradients of each particle's objective (ascent)
    :param temperature: ``alpha``; larger values weigh the repulsion more
    :return: ``[n, p]`` directions to add to the parameters (times a step size)
    """
    kernel, h = rbf_kernel(points, bandwidth)
    n = points.shape[0]
    driving = kernel @ gradients / temperature
    repulsive = (2.0 / h) * (kernel.sum(dim=1, keepdim=True) * points - kernel @ points)
    return (driving + repulsive) / n


def _mlp(in_dim: int, out_dim: int, hidden_sizes: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for size in hidden_sizes:
        layers += [nn.Linear(in_dim, size), nn.Tanh()]
        in_dim = size
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class ParticleActor(nn.Module):
    """Gaussian policy over directions in the task box: ``N(MLP(x), exp(log_std)^2)``."""

    def __init__(self, task_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.mean = _mlp(task_dim, task_dim, hidden_sizes)
        self.log_std = nn.Parameter(th.zeros(task_dim))

    def distribution(self, states: th.Tensor) -> th.distributions.Normal:
        return th.distributions.Normal(self.mean(states), self.log_std.exp())


class SVPG:
    """
    ``n_particles`` actor-critic particles in the task MDP, updated with the Stein variational policy gradient.

    :param n_particles: number of particles (at least 2, for the kernel to mean anything)
    :param task_dim: dimension of the task box
    :param rollout_length: steps each particle takes per :meth:`propose` by default
    :param horizon: steps after which a particle's episode ends and its state is reset to ``U[0, 1]^d``
    :param max_step_length: length of a step in normalised task units
    :param temperature: SVPG temperature ``alpha`` (the weight of the repulsion relative to the policy gradient)
    :param lr: Adam learning rate of actors and critics
    :param gamma: discount factor of the task MDP
    :param hidden_sizes: hidden layers of actors and critics (tanh)
    :param seed: seed of initialisation, action noise and resets
    """

    def __init__(
        self,
        n_particles: int,
        task_dim: int,
        rollout_length: int = 5,
        horizon: int = 25,
        max_step_length: float = 0.05,
        temperature: float = 10.0,
        lr: float = 3e-4,
        gamma: float = 0.99,
        hidden_sizes: Sequence[int] = (100, 100),
        seed: int | None = None,
    ) -> None:
        check_svpg_arguments(n_particles, rollout_length, horizon, max_step_length, temperature, lr, gamma)
        if task_dim < 1:
            raise ValueError(f"task_dim must be at least 1, got {task_dim}.")
        self.n_particles = n_particles
        self.task_dim = task_dim
        self.rollout_length = rollout_length
        self.horizon = horizon
        self.max_step_length = max_step_length
        self.temperature = temperature
        self.lr = lr
        self.gamma = gamma
        self.hidden_sizes = tuple(hidden_sizes)
        self.rng = np.random.default_rng(seed)
        self._build(int(self.rng.integers(2**31 - 1)))
        self.states = self.rng.uniform(size=(n_particles, task_dim))
        self.episode_steps = np.zeros(n_particles, dtype=np.int64)
        self._rollout: list[dict[str, np.ndarray]] | None = None

    def _build(self, torch_seed: int) -> None:
        with th.random.fork_rng(devices=[]):
            th.manual_seed(torch_seed)
            self.actors = nn.ModuleList(ParticleActor(self.task_dim, self.hidden_sizes) for _ in range(self.n_particles))
            self.critics = nn.ModuleList(_mlp(self.task_dim, 1, self.hidden_sizes) for _ in range(self.n_particles))
        self.actor_optimizer = th.optim.Adam(self.actors.parameters(), lr=self.lr, foreach=True)
        self.critic_optimizer = th.optim.Adam(self.critics.parameters(), lr=self.lr, foreach=True)

    def actor(self, index: int) -> ParticleActor:
        """:return: particle ``index``'s actor."""
        return self.actors[index]  # type: ignore[return-value]

    def _step_direction(self, actions: np.ndarray) -> np.ndarray:
        """Unit-length steps for ``d > 1`` (as ADR); for ``d = 1`` the action is clipped to ``[-1, 1]``."""
        if self.task_dim == 1:
            return np.clip(actions, -1.0, 1.0)
        norms = np.linalg.norm(actions, axis=-1, keepdims=True)
        return actions / np.maximum(norms, 1e-8)

    def propose(self, steps_per_particle: Sequence[int] | None = None) -> np.ndarray:
        """
        Roll every particle forward and return the states it visits: the proposed tasks.

        :param steps_per_particle: steps of each particle (default ``rollout_length`` each)
        :return: ``[sum(steps), d]`` normalised tasks in ``[0, 1]^d``, particle by particle
        """
        steps = [self.rollout_length] * self.n_particles if steps_per_particle is None else list(steps_per_particle)
        if len(steps) != self.n_particles or min(steps) < 0:
            raise ValueError(f"steps_per_particle needs {self.n_particles} non-negative counts, got {steps}.")
        rollout, proposals = [], []
        for index, n_steps in enumerate(steps):
            actor = self.actor(index)
            states, actions, dones = [], [], []
            for _ in range(n_steps):
                state = self.states[index].copy()
                with th.no_grad():
                    mean = actor.mean(th.as_tensor(state, dtype=th.float32)).numpy()
                    std = actor.log_std.exp().numpy()
                action = mean + std * self.rng.standard_normal(self.task_dim)
                new_state = np.clip(state + self.max_step_length * self._step_direction(action), 0.0, 1.0)
                self.episode_steps[index] += 1
                stuck = np.allclose(new_state, state)
                done = self.episode_steps[index] >= self.horizon or stuck
                states.append(state)
                actions.append(action)
                dones.append(done)
                proposals.append(new_state)
                self.states[index] = self.rng.uniform(size=self.task_dim) if done else new_state
                if done:
                    self.episode_steps[index] = 0
            rollout.append(
                {
                    "states": np.array(states, dtype=np.float32).reshape(n_steps, self.task_dim),
                    "actions": np.array(actions, dtype=np.float32).reshape(n_steps, self.task_dim),
                    "dones": np.array(dones, dtype=bool),
                    "next_state": self.states[index].astype(np.float32),
                }
            )
        self._rollout = rollout
        return np.array(proposals).reshape(-1, self.task_dim)

    def update(self, rewards: np.ndarray) -> dict[str, float]:
        """
        A2C critic step per particle, then the Stein variational step of all actors.

        :param rewards: one reward per proposal of the last :meth:`propose`, in its order
        :return: statistics (actor parameter spread, mean critic loss)
        """
        if self._rollout is None:
            raise RuntimeError("SVPG.update needs a propose() first.")
        rewards = np.asarray(rewards, dtype=np.float32).reshape(-1)
        expected = sum(len(r["dones"]) for r in self._rollout)
        if rewards.shape[0] != expected:
            raise ValueError(f"SVPG.update expects {expected} rewards (one per proposal), got {rewards.shape[0]}.")
        gradients, critic_losses, offset = [], [], 0
        self.critic_optimizer.zero_grad()
        for index, rollout in enumerate(self._rollout):
            n_steps = len(rollout["dones"])
            particle_rewards = th.as_tensor(rewards[offset : offset + n_steps])
            offset += n_steps
            actor = self.actor(index)
            if n_steps == 0:
                gradients.append(th.zeros_like(parameters_to_vector(actor.parameters())))
                continue
            states = th.as_tensor(rollout["states"])
            values = self.critics[index](states).squeeze(-1)
            with th.no_grad():
                bootstrap = self.critics[index](th.as_tensor(rollout["next_state"])).squeeze(-1)
            returns = discounted_returns_with_bootstrap(
                particle_rewards, th.as_tensor(rollout["dones"]), bootstrap, self.gamma
            )
            advantages = returns - values
            critic_loss = 0.5 * advantages.pow(2).mean()
            critic_loss.backward()
            critic_losses.append(float(critic_loss.detach()))
            log_probs = actor.distribution(states).log_prob(th.as_tensor(rollout["actions"])).sum(-1)
            objective = (log_probs * advantages.detach()).sum()
            actor_grads = th.autograd.grad(objective, list(actor.parameters()))
            gradients.append(parameters_to_vector(actor_grads))
        self.critic_optimizer.step()

        points = th.stack([parameters_to_vector(actor.parameters()).detach() for actor in self.actors])
        direction = stein_direction(points, th.stack(gradients), self.temperature)
        self.actor_optimizer.zero_grad()
        for particle, particle_direction in zip(self.actors, direction):
            # Adam minimises: the gradient it takes is minus the ascent direction.
            grads = [th.empty_like(p) for p in particle.parameters()]
            vector_to_parameters(-particle_direction, grads)  # type: ignore[arg-type]
            for param, grad in zip(particle.parameters(), grads):
                param.grad = grad
        self.actor_optimizer.step()
        self._rollout = None
        return {
            "parameter_spread": float(pairwise_squared_distances(points).sqrt().mean()),
            "critic_loss": float(np.mean(critic_losses)) if critic_losses else 0.0,
        }

    def __getstate__(self) -> dict[str, Any]:
        # Networks and optimisers travel as state dicts (MAML's _get_torch_save_params); rebuilt on unpickling.
        state = self.__dict__.copy()
        for name in ("actors", "critics", "actor_optimizer", "critic_optimizer"):
            state.pop(name)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._build(0)


def discounted_returns_with_bootstrap(rewards: th.Tensor, dones: th.Tensor, bootstrap: th.Tensor, gamma: float) -> th.Tensor:
    """
    ``R_t = r_t + gamma (1 - done_t) R_{t+1}`` with ``R_T = bootstrap`` (the critic's value after the rollout).

    :param rewards: ``[T]``
    :param dones: ``[T]`` whether the episode ended at step ``t``
    :param bootstrap: value of the state after the last step
    """
    returns = th.zeros_like(rewards)
    running = bootstrap
    for t in reversed(range(rewards.shape[0])):
        running = rewards[t] + gamma * (1.0 - dones[t].float()) * running
        returns[t] = running
    return returns


def check_svpg_arguments(
    n_particles: int, rollout_length: int, horizon: int, max_step_length: float, temperature: float, lr: float, gamma: float
) -> None:
    """Raise ``ValueError`` naming the first bad SVPG argument."""
    if isinstance(n_particles, bool) or not isinstance(n_particles, (int, np.integer)) or n_particles < 2:
        raise ValueError(f"n_particles must be an integer >= 2 (the Stein kernel needs pairs), got {n_particles!r}.")
    for name, count in (("rollout_length", rollout_length), ("horizon", horizon)):
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {count!r}.")
    positive: tuple[tuple[str, float], ...] = (
        ("max_step_length", max_step_length),
        ("temperature", temperature),
        ("svpg_lr / lr", lr),
    )
    for name, value in positive:
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}.")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma!r}.")
