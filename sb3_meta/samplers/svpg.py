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
from typing import Any, ClassVar

import numpy as np
import torch as th
from torch import nn
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_meta.utils.checks import check_count, check_finite_number, is_number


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


def stein_terms(
    points: th.Tensor, gradients: th.Tensor, temperature: float, bandwidth: float | None = None
) -> tuple[th.Tensor, th.Tensor]:
    """
    The two terms of the Stein variational ascent direction (Liu et al., 2017),
    ``phi_i = (1/n) sum_j [K_ij g_j / temperature + grad_{x_j} K(x_j, x_i)]``, with
    ``grad_{x_j} K(x_j, x_i) = (2 / h) K_ij (x_i - x_j)``, the term that pushes particles apart.

    :param points: ``[n, p]`` particle parameters
    :param gradients: ``[n, p]`` gradients of each particle's objective (ascent)
    :param temperature: ``alpha``; larger values weigh the repulsion more
    :return: ``[n, p]`` driving term ``(1/n) sum_j K_ij g_j / temperature`` and ``[n, p]`` repulsive term
    """
    kernel, h = rbf_kernel(points, bandwidth)
    n = points.shape[0]
    driving = kernel @ gradients / temperature
    repulsive = (2.0 / h) * (kernel.sum(dim=1, keepdim=True) * points - kernel @ points)
    return driving / n, repulsive / n


def stein_direction(points: th.Tensor, gradients: th.Tensor, temperature: float, bandwidth: float | None = None) -> th.Tensor:
    """
    Stein variational ascent direction: the sum of the two :func:`stein_terms`.

    :return: ``[n, p]`` directions to add to the parameters (times a step size)
    """
    driving, repulsive = stein_terms(points, gradients, temperature, bandwidth)
    return driving + repulsive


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

    def sample(self, state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:return: an action for one state, its noise drawn from ``rng``."""
        with th.no_grad():
            mean = self.mean(th.as_tensor(state, dtype=th.float32)).numpy()
            std = self.log_std.exp().numpy()
        return mean + std * rng.standard_normal(mean.shape[-1])


class DiscreteParticleActor(nn.Module):
    """One up/down choice per task dimension: independent ``Bernoulli(sigmoid(MLP(x)))``, 1 meaning up."""

    def __init__(self, task_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.logits = _mlp(task_dim, task_dim, hidden_sizes)

    def distribution(self, states: th.Tensor) -> th.distributions.Bernoulli:
        return th.distributions.Bernoulli(logits=self.logits(states))

    def sample(self, state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:return: ``0.0`` (down) or ``1.0`` (up) per dimension, drawn with ``rng``."""
        with th.no_grad():
            up = th.sigmoid(self.logits(th.as_tensor(state, dtype=th.float32))).numpy()
        return (rng.uniform(size=up.shape) < up).astype(np.float64)


class SVPG:
    """
    ``n_particles`` actor-critic particles in the task MDP, updated with the Stein variational policy gradient.

    The defaults are this package's configuration, chosen on the teacher benchmark (``benchmarks/teacher.py``,
    README "What the Meta-ADR curriculum learns"): one up/down choice of ``0.1`` per dimension, a myopic return
    (``gamma=0``) compared with the reward of the state the step started from (``baseline="previous_reward"``:
    each step is credited with the change of reward it brought, with no critic to lag behind), advantages
    normalised over all particles' steps (the reward's scale then does not matter), Adam at 1e-2, small (32, 32)
    networks, episodes of 200 steps, temperature 10. :meth:`adr_defaults` builds the configuration of the ADR code
    (:attr:`ADR_DEFAULTS`: Gaussian unit-length directions of 0.05, ``gamma=0.99`` with a bootstrapped critic,
    lr 3e-4, (100, 100) networks, temperature 10, horizon 25), under which the particles learn little in a few
    hundred updates.

    :param n_particles: number of particles (at least 2, for the kernel to mean anything)
    :param task_dim: dimension of the task box
    :param rollout_length: steps each particle takes per :meth:`propose` by default
    :param horizon: steps after which a particle's episode ends and its state is reset to ``U[0, 1]^d``
    :param max_step_length: length of a step in normalised task units (per dimension for discrete actions)
    :param temperature: SVPG temperature ``alpha`` (the weight of the repulsion relative to the policy gradient)
    :param lr: Adam learning rate of the actors
    :param gamma: discount factor of the task MDP
    :param hidden_sizes: hidden layers of actors and critics (tanh)
    :param action_type: ``"discrete"``: each dimension steps ``+-max_step_length`` (a Bernoulli choice each);
        ``"continuous"``: a Gaussian action (log-std a free parameter starting at 0), normalised to unit length for
        ``d > 1`` and clipped to ``[-1, 1]`` for ``d = 1``, times ``max_step_length`` (the ADR code)
    :param critic_lr: Adam learning rate of the critics (``None``: ``lr``)
    :param normalize_advantage: divide the advantages of all particles' steps by their standard deviation and
        centre them, before the policy gradient
    :param baseline: what the return of a step is compared with: ``"critic"``, the particle's critic ``V(x_t)``
        (A2C, the ADR code); ``"previous_reward"``, the reward of the state the step started from (the particle's
        previous proposal), so that the advantage is the measured change of reward along the step; a step from a
        state with no reward yet (the first state, or one after a reset) then gets advantage 0
    :param n_epochs: Stein steps of the actors on each rollout (the advantages computed once, before the first)
    :param seed: seed of initialisation, action noise and resets
    """

    #: the configuration of the ADR code (https://github.com/montrealrobotics/active-domainrand)
    ADR_DEFAULTS: ClassVar[dict[str, Any]] = {
        "rollout_length": 5,
        "horizon": 25,
        "max_step_length": 0.05,
        "temperature": 10.0,
        "lr": 3e-4,
        "gamma": 0.99,
        "hidden_sizes": (100, 100),
        "action_type": "continuous",
        "critic_lr": None,
        "normalize_advantage": False,
        "baseline": "critic",
        "n_epochs": 1,
    }

    def __init__(
        self,
        n_particles: int,
        task_dim: int,
        rollout_length: int = 5,
        horizon: int = 200,
        max_step_length: float = 0.1,
        temperature: float = 10.0,
        lr: float = 1e-2,
        gamma: float = 0.0,
        hidden_sizes: Sequence[int] = (32, 32),
        action_type: str = "discrete",
        critic_lr: float | None = None,
        normalize_advantage: bool = True,
        baseline: str = "previous_reward",
        n_epochs: int = 1,
        seed: int | None = None,
    ) -> None:
        check_svpg_arguments(n_particles, rollout_length, horizon, max_step_length, temperature, lr, gamma)
        check_svpg_options(action_type, critic_lr, baseline, n_epochs)
        check_count("task_dim", task_dim, owner="SVPG")
        self.n_particles = n_particles
        self.task_dim = task_dim
        self.rollout_length = rollout_length
        self.horizon = horizon
        self.max_step_length = max_step_length
        self.temperature = temperature
        self.lr = lr
        self.gamma = gamma
        self.hidden_sizes = tuple(hidden_sizes)
        self.action_type = action_type
        self.critic_lr = lr if critic_lr is None else critic_lr
        self.normalize_advantage = normalize_advantage
        self.baseline = baseline
        self.n_epochs = n_epochs
        self.rng = np.random.default_rng(seed)
        self._build(int(self.rng.integers(2**31 - 1)))
        self.states = self.rng.uniform(size=(n_particles, task_dim))
        self.episode_steps = np.zeros(n_particles, dtype=np.int64)
        self._rollout: list[dict[str, np.ndarray]] | None = None
        #: reward of each particle's current state (its last proposal), NaN when unknown (a fresh or reset state)
        self.state_rewards = np.full(n_particles, np.nan)

    @classmethod
    def adr_defaults(cls, n_particles: int, task_dim: int, **overrides: Any) -> SVPG:
        """:return: an SVPG with the ADR code's configuration (:attr:`ADR_DEFAULTS`), updated with ``overrides``."""
        return cls(n_particles, task_dim, **{**cls.ADR_DEFAULTS, **overrides})

    def _build(self, torch_seed: int) -> None:
        actor_class = DiscreteParticleActor if self.action_type == "discrete" else ParticleActor
        with th.random.fork_rng(devices=[]):
            th.manual_seed(torch_seed)
            self.actors = nn.ModuleList(actor_class(self.task_dim, self.hidden_sizes) for _ in range(self.n_particles))
            self.critics = nn.ModuleList(_mlp(self.task_dim, 1, self.hidden_sizes) for _ in range(self.n_particles))
        self.actor_optimizer = th.optim.Adam(self.actors.parameters(), lr=self.lr, foreach=True)
        self.critic_optimizer = th.optim.Adam(self.critics.parameters(), lr=self.critic_lr, foreach=True)

    @property
    def rollout(self) -> list[dict[str, np.ndarray]] | None:
        """The steps of the last :meth:`propose`, one dict per particle (``states``, ``actions``, ``dones``,
        ``next_state``), until :meth:`update` learns from them; ``None`` before a ``propose`` and after an update."""
        return self._rollout

    def actor(self, index: int) -> ParticleActor | DiscreteParticleActor:
        """:return: particle ``index``'s actor."""
        return self.actors[index]  # type: ignore[return-value]

    def _step_direction(self, actions: np.ndarray) -> np.ndarray:
        """
        Discrete: ``+-1`` per dimension. Continuous: unit-length steps for ``d > 1`` (as ADR); for ``d = 1`` the
        action is clipped to ``[-1, 1]``.
        """
        if self.action_type == "discrete":
            return 2.0 * actions - 1.0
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
                action = actor.sample(state, self.rng)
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
        :return: statistics: ``parameter_spread`` (mean distance between the actors' parameter vectors),
            ``critic_loss`` (mean over particles), ``driving_to_repulsion`` (norm of the Stein direction's
            policy-gradient term over that of its repulsive term)
        """
        if self._rollout is None:
            raise RuntimeError("SVPG.update needs a propose() first.")
        rewards = np.asarray(rewards, dtype=np.float32).reshape(-1)
        expected = sum(len(r["dones"]) for r in self._rollout)
        if rewards.shape[0] != expected:
            raise ValueError(f"SVPG.update expects {expected} rewards (one per proposal), got {rewards.shape[0]}.")
        advantages, critic_losses = self._critic_step(rewards)
        if self.normalize_advantage:
            steps = th.cat(advantages)
            if steps.numel() > 1:
                # Centred on all particles' steps, so a particle is pushed toward its better-than-average moves.
                advantages = [(a - steps.mean()) / (steps.std() + 1e-8) for a in advantages]
        spread = float(pairwise_squared_distances(self._actor_points()).sqrt().mean())
        ratios = [self._stein_step(advantages) for _ in range(self.n_epochs)]
        self._rollout = None
        return {
            "parameter_spread": spread,
            "critic_loss": float(np.mean(critic_losses)) if critic_losses else 0.0,
            "driving_to_repulsion": float(np.mean(ratios)),
        }

    def _actor_points(self) -> th.Tensor:
        """:return: ``[n_particles, p]`` the actors' parameter vectors."""
        return th.stack([parameters_to_vector(actor.parameters()).detach() for actor in self.actors])

    def _stein_step(self, advantages: list[th.Tensor]) -> float:
        """
        One Adam step of all actors along the Stein direction of the policy gradients of the last rollout.

        :return: norm of the direction's driving term over that of its repulsive term
        """
        assert self._rollout is not None
        gradients = []
        for index, rollout in enumerate(self._rollout):
            actor = self.actor(index)
            if len(rollout["dones"]) == 0:
                gradients.append(th.zeros_like(parameters_to_vector(actor.parameters())))
                continue
            log_probs = actor.distribution(th.as_tensor(rollout["states"])).log_prob(th.as_tensor(rollout["actions"])).sum(-1)
            objective = (log_probs * advantages[index]).sum()
            gradients.append(parameters_to_vector(th.autograd.grad(objective, list(actor.parameters()))))
        driving, repulsive = stein_terms(self._actor_points(), th.stack(gradients), self.temperature)
        self.actor_optimizer.zero_grad()
        for particle, particle_direction in zip(self.actors, driving + repulsive):
            # Adam minimises: the gradient it takes is minus the ascent direction.
            grads = [th.empty_like(p) for p in particle.parameters()]
            vector_to_parameters(-particle_direction, grads)  # type: ignore[arg-type]
            for param, grad in zip(particle.parameters(), grads):
                param.grad = grad
        self.actor_optimizer.step()
        return float(driving.norm() / max(float(repulsive.norm()), 1e-12))

    def _critic_step(self, rewards: np.ndarray) -> tuple[list[th.Tensor], list[float]]:
        """
        One Adam step of every critic on ``0.5 (R_t - V(x_t))^2``; records the reward of each particle's state.

        :return: the advantages of each particle's steps, ``R_t - V(x_t)`` (before the critic step) or ``R_t`` less
            the previous reward (see ``baseline``), detached; and the critic losses
        """
        assert self._rollout is not None
        advantages, critic_losses, offset = [], [], 0
        self.critic_optimizer.zero_grad()
        for index, rollout in enumerate(self._rollout):
            n_steps = len(rollout["dones"])
            particle_rewards = th.as_tensor(rewards[offset : offset + n_steps])
            offset += n_steps
            if n_steps == 0:
                advantages.append(th.zeros(0))
                continue
            values = self.critics[index](th.as_tensor(rollout["states"])).squeeze(-1)
            with th.no_grad():
                bootstrap = self.critics[index](th.as_tensor(rollout["next_state"])).squeeze(-1)
            returns = discounted_returns_with_bootstrap(
                particle_rewards, th.as_tensor(rollout["dones"]), bootstrap, self.gamma
            )
            critic_loss = 0.5 * (returns - values).pow(2).mean()
            critic_loss.backward()
            critic_losses.append(float(critic_loss.detach()))
            if self.baseline == "critic":
                advantages.append((returns - values).detach())
            else:
                # Step t starts from proposal t - 1 unless that one ended the episode (the state was then reset).
                previous = th.cat([th.tensor([self.state_rewards[index]], dtype=th.float32), particle_rewards[:-1]])
                previous[1:][th.as_tensor(rollout["dones"][:-1])] = float("nan")
                advantages.append(th.nan_to_num(returns.detach() - previous, nan=0.0))
            self.state_rewards[index] = np.nan if rollout["dones"][-1] else float(particle_rewards[-1])
        self.critic_optimizer.step()
        return advantages, critic_losses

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


def check_svpg_options(action_type: str, critic_lr: float | None, baseline: str, n_epochs: int) -> None:
    """Raise ``ValueError`` naming a bad ``action_type``, ``critic_lr``, ``baseline`` or ``n_epochs``."""
    check_count("n_epochs", n_epochs)
    if baseline not in ("critic", "previous_reward"):
        raise ValueError(f"baseline must be 'critic' or 'previous_reward', got {baseline!r}.")
    if action_type not in ("discrete", "continuous"):
        raise ValueError(f"action_type must be 'discrete' or 'continuous', got {action_type!r}.")
    if critic_lr is not None:
        check_finite_number("critic_lr", critic_lr, above=0, why="or None for the actors' lr")


def check_svpg_arguments(
    n_particles: int, rollout_length: int, horizon: int, max_step_length: float, temperature: float, lr: float, gamma: float
) -> None:
    """Raise ``ValueError`` naming the first bad SVPG argument."""
    check_count("n_particles", n_particles, least=2, why="the Stein kernel needs pairs")
    for name, count in (("rollout_length", rollout_length), ("horizon", horizon)):
        check_count(name, count)
    positive: tuple[tuple[str, float], ...] = (
        ("max_step_length", max_step_length),
        ("temperature", temperature),
        ("svpg_lr / lr", lr),
    )
    for name, value in positive:
        check_finite_number(name, value, above=0)
    if not (is_number(gamma) and 0.0 <= gamma <= 1.0):
        raise ValueError(f"svpg_gamma / gamma must be a number in [0, 1], got {gamma!r}.")
