"""Meta-ADR: a learned task curriculum for gradient-based meta-RL (Mehta et al., 2020, Algorithm 1)."""

from __future__ import annotations

import copy
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.discriminator import TransitionDiscriminator, check_discriminator_options
from sb3_meta.samplers.svpg import SVPG, check_svpg_arguments, check_svpg_options
from sb3_meta.utils.checks import check_bool, check_count, check_finite_number, is_integer

if TYPE_CHECKING:
    from sb3_meta.common.episodes import EpisodeBatch


class MetaADR(TaskSampler):
    """
    Meta Active Domain Randomization: SVPG particles propose the training tasks; a discriminator that tells
    pre-adaptation from post-adaptation transitions rewards each proposal with
    ``r_i = log(mean D(s, a, s') over task i's post-adaptation transitions) - log(0.5)``, computed before the
    discriminator trains on this iteration's data. No extra rollouts: only MAML's own episodes are used.

    Discriminator: it tells pre- from post-adaptation transitions and saturates within a few tens of meta-iterations
    (accuracy 0.95-1.0 on Navigation2D); the paper's reward is bounded by ``log 2``, which a confident discriminator
    gives to every task alike. The options that bear on that: ``reward_form="mean_logit"`` (a score that does not
    saturate), ``label_smoothing``, fewer ``discriminator_updates`` per iteration and ``discriminator_reset_every``;
    the defaults are the paper's. ``benchmarks/discriminator_reward.py`` measures them.

    Proposals and tasks: per meta-iteration MAML asks for ``n`` tasks and the particles propose exactly what it
    needs. If ``n <= n_particles * rollout_length``, the ``n`` rollout steps are spread over the particles
    (``n // n_particles`` or one more each); otherwise each particle takes ``rollout_length`` steps and every
    proposal is evaluated on ``n // P`` or one more tasks (several episode batches per proposal), its reward being
    their mean. Nothing is dropped.

    Particles: the defaults are this package's configuration (see :class:`~sb3_meta.samplers.svpg.SVPG`), chosen
    on the teacher benchmark (``benchmarks/teacher.py``): one up/down choice of 0.1 per dimension, each step credited
    with the change of reward it brought, advantages normalised, Adam at 1e-2, (32, 32) networks, horizon 200.
    :meth:`adr_defaults` builds the ADR code's configuration (:attr:`ADR_DEFAULTS`: Gaussian unit-length steps of
    0.05, A2C with ``gamma=0.99``, lr 3e-4, (100, 100) networks, temperature 10, horizon 25), whose particles learn
    little in a run of a few hundred meta-iterations.

    Paper: https://arxiv.org/abs/2002.07956
    Code: SVPG and discriminator after https://github.com/montrealrobotics/active-domainrand (with its Stein-update
    and minibatch bugs fixed, see :mod:`sb3_meta.samplers.svpg` and :mod:`sb3_meta.samplers.discriminator`)

    :param n_particles: SVPG particles
    :param rollout_length: rollout steps per particle per meta-iteration (see above)
    :param horizon: task-MDP episode length of a particle
    :param max_step_length: particle step in normalised task units
    :param temperature: SVPG temperature
    :param svpg_lr: Adam learning rate of the particles
    :param svpg_gamma: discount factor of the task MDP
    :param hidden_sizes: hidden layers of the particles' actors and critics
    :param action_type: ``"discrete"`` (``+-max_step_length`` per dimension) or ``"continuous"`` (ADR's Gaussian
        unit-length steps)
    :param svpg_critic_lr: Adam learning rate of the particles' critics (``None``: ``svpg_lr``)
    :param normalize_advantage: normalise the advantages over all particles' steps
    :param svpg_baseline: ``"previous_reward"`` (advantage = change of reward along the step) or ``"critic"`` (A2C)
    :param svpg_epochs: Stein steps of the particles per meta-iteration, on the same rollout
    :param discriminator_hidden_sizes: hidden layers of the discriminator
    :param discriminator_lr: Adam learning rate of the discriminator
    :param discriminator_batch_size: transitions per class in a discriminator minibatch
    :param discriminator_updates: discriminator minibatch updates per meta-iteration
    :param reward_form: the particle reward of a task: ``"log_probability"`` (the paper's ``log(mean D) - log 0.5``)
        or ``"mean_logit"`` (the mean of the discriminator's logit over the task's post-adaptation transitions)
    :param label_smoothing: ``eps`` of the discriminator's BCE targets ``eps / 2`` (pre) and ``1 - eps / 2`` (post),
        in ``[0, 1)``
    :param discriminator_reset_every: rebuild the discriminator's network and optimiser every this many
        meta-iterations, after it has rewarded that iteration's tasks and before it trains on them (``None``: never)
    :param warmup_iterations: meta-iterations of uniform sampling (discriminator training only) before SVPG starts
    :param low: lower bound of the task box (``None``: the env's ``task_space``)
    :param high: upper bound, likewise
    """

    #: the constructor arguments that configure the particles, by their :class:`SVPG` names
    SVPG_ARGUMENTS: ClassVar[dict[str, str]] = {
        "rollout_length": "rollout_length",
        "horizon": "horizon",
        "max_step_length": "max_step_length",
        "temperature": "temperature",
        "svpg_lr": "lr",
        "svpg_gamma": "gamma",
        "hidden_sizes": "hidden_sizes",
        "action_type": "action_type",
        "svpg_critic_lr": "critic_lr",
        "normalize_advantage": "normalize_advantage",
        "svpg_baseline": "baseline",
        "svpg_epochs": "n_epochs",
    }
    #: the particles' configuration in the ADR code (:attr:`SVPG.ADR_DEFAULTS`, under this class's argument names)
    ADR_DEFAULTS: ClassVar[dict[str, Any]] = {name: SVPG.ADR_DEFAULTS[svpg] for name, svpg in SVPG_ARGUMENTS.items()}

    def __init__(
        self,
        n_particles: int = 10,
        rollout_length: int = 5,
        horizon: int = 200,
        max_step_length: float = 0.1,
        temperature: float = 10.0,
        svpg_lr: float = 1e-2,
        svpg_gamma: float = 0.0,
        hidden_sizes: Sequence[int] = (32, 32),
        action_type: str = "discrete",
        svpg_critic_lr: float | None = None,
        normalize_advantage: bool = True,
        svpg_baseline: str = "previous_reward",
        svpg_epochs: int = 1,
        discriminator_hidden_sizes: Sequence[int] = (128, 128),
        discriminator_lr: float = 3e-3,
        discriminator_batch_size: int = 320,
        discriminator_updates: int = 10,
        reward_form: str = "log_probability",
        label_smoothing: float = 0.0,
        discriminator_reset_every: int | None = None,
        warmup_iterations: int = 0,
        low: float | np.ndarray | None = None,
        high: float | np.ndarray | None = None,
    ) -> None:
        super().__init__(low, high)
        check_svpg_arguments(n_particles, rollout_length, horizon, max_step_length, temperature, svpg_lr, svpg_gamma)
        check_svpg_options(action_type, svpg_critic_lr, svpg_baseline, svpg_epochs)
        check_finite_number("discriminator_lr", discriminator_lr, above=0)
        counts = {"discriminator_batch_size": discriminator_batch_size, "discriminator_updates": discriminator_updates}
        for name, value in counts.items():
            check_count(name, value)
        for name, sizes in (("hidden_sizes", hidden_sizes), ("discriminator_hidden_sizes", discriminator_hidden_sizes)):
            if not isinstance(sizes, (list, tuple)) or not all(is_integer(size) and size >= 1 for size in sizes):
                raise ValueError(f"{name} must be a sequence of layer sizes >= 1 such as (32, 32), got {sizes!r}.")
        check_bool("normalize_advantage", normalize_advantage)
        check_discriminator_options(reward_form, label_smoothing)
        if discriminator_reset_every is not None:
            check_count("discriminator_reset_every", discriminator_reset_every, why="meta-iterations, or None never to reset")
        check_count("warmup_iterations", warmup_iterations, least=0)
        self.n_particles = n_particles
        self.rollout_length = rollout_length
        self.horizon = horizon
        self.max_step_length = max_step_length
        self.temperature = temperature
        self.svpg_lr = svpg_lr
        self.svpg_gamma = svpg_gamma
        self.hidden_sizes = tuple(hidden_sizes)
        self.action_type = action_type
        self.svpg_critic_lr = svpg_critic_lr
        self.normalize_advantage = normalize_advantage
        self.svpg_baseline = svpg_baseline
        self.svpg_epochs = svpg_epochs
        self.discriminator_hidden_sizes = tuple(discriminator_hidden_sizes)
        self.discriminator_lr = discriminator_lr
        self.discriminator_batch_size = discriminator_batch_size
        self.discriminator_updates = discriminator_updates
        self.reward_form = reward_form
        self.label_smoothing = label_smoothing
        self.discriminator_reset_every = discriminator_reset_every
        self.warmup_iterations = warmup_iterations
        self.svpg: SVPG | None = None
        self.discriminator: TransitionDiscriminator | None = None
        self.iteration = 0
        #: tasks of every completed meta-iteration (task units), for plots of the curriculum
        self.history: list[np.ndarray] = []
        #: the reward of each task of the last update (before averaging over a proposal's tasks), for diagnostics
        self.last_task_rewards: np.ndarray | None = None
        self._assignment: np.ndarray | None = None
        self._n_proposals = 0

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A MetaADR pickled before these options existed goes on as it trained then.
        defaults = {"reward_form": "log_probability", "label_smoothing": 0.0, "discriminator_reset_every": None}
        self.__dict__.update({**defaults, "last_task_rewards": None, **state})

    @classmethod
    def adr_defaults(cls, **overrides: Any) -> MetaADR:
        """:return: a MetaADR whose particles have the ADR code's configuration (:attr:`ADR_DEFAULTS`), updated with
        ``overrides`` (any constructor argument)."""
        return cls(**{**cls.ADR_DEFAULTS, **overrides})

    def _setup(self) -> None:
        self._require_flat_task_space()

    def seed(self, seed: int | None = None) -> None:
        super().seed(seed)
        assert self.rng is not None and self.task_space is not None
        self.svpg = SVPG(
            self.n_particles,
            self.task_space.shape[0],
            **{svpg: getattr(self, name) for name, svpg in self.SVPG_ARGUMENTS.items()},
            seed=int(self.rng.integers(2**31 - 1)),
        )
        self.discriminator = None

    def _check_ready(self):  # type: ignore[override]
        task_space = super()._check_ready()
        if self.svpg is None:
            self.seed(None)
        return task_space

    def steps_per_particle(self, n: int) -> list[int]:
        """:return: the rollout steps of each particle for ``n`` tasks (see the class docstring)."""
        if n >= self.n_particles * self.rollout_length:
            return [self.rollout_length] * self.n_particles
        base, extra = divmod(n, self.n_particles)
        return [base + (1 if i < extra else 0) for i in range(self.n_particles)]

    def sample_tasks(self, n: int) -> np.ndarray:
        task_space = self._check_ready()
        check_count("n", n, owner=f"{type(self).__name__}.sample_tasks")
        assert self.rng is not None and self.svpg is not None
        if self.iteration < self.warmup_iterations:
            self._assignment = None
            tasks = self.rng.uniform(task_space.low, task_space.high, size=(n, *task_space.shape))
        else:
            if n < self.n_particles:
                warnings.warn(
                    f"MetaADR proposes {n} tasks with {self.n_particles} particles: {self.n_particles - n} particles "
                    "take no step this iteration. Use meta_batch_size >= n_particles.",
                    stacklevel=2,
                )
            proposals = self.svpg.propose(self.steps_per_particle(n))
            self._n_proposals = len(proposals)
            self._assignment = np.arange(n) % self._n_proposals
            tasks = task_space.low + (task_space.high - task_space.low) * proposals[self._assignment]
        return tasks

    def task_rewards(self, post_episodes: EpisodeBatch) -> np.ndarray:
        """
        :param post_episodes: post-adaptation episodes of this iteration's tasks
        :return: ``[n_tasks]`` each task's reward from the discriminator as it is now: before :meth:`update`, the
            rewards that update gives (the discriminator trains only after rewarding); no random draw is made
        :raises RuntimeError: before the first update, which builds the discriminator
        """
        if self.discriminator is None:
            raise RuntimeError("MetaADR has no discriminator before its first update (which builds it).")
        return np.array([self.discriminator.reward(post_episodes.transitions(i)) for i in range(post_episodes.n_tasks)])

    def _reset_due(self) -> bool:
        """:return: whether this update rebuilds the discriminator (every ``discriminator_reset_every`` iterations)"""
        every = self.discriminator_reset_every
        return every is not None and self.iteration > 0 and self.iteration % every == 0

    def update(self, tasks: np.ndarray, pre_episodes: EpisodeBatch, post_episodes: EpisodeBatch) -> dict[str, Any]:
        """
        Reward the proposals with the discriminator, then train it, then take the SVPG step.

        Logs ``curriculum/discriminator_accuracy``, the discriminator's accuracy on this iteration's pre/post
        transitions *before* it trains on them (held out: it has never seen them), the per-task rewards'
        ``curriculum/reward_mean``, ``reward_spread`` (their standard deviation), ``reward_min`` and ``reward_max``
        (the rewards themselves are kept in :attr:`last_task_rewards`), and the particles' and tasks' spread.
        """
        assert self.svpg is not None and self.task_space is not None
        if self.discriminator is None:
            obs, action, _ = post_episodes.transitions(0)
            input_dim = 2 * int(np.prod(obs.shape[1:])) + int(np.prod(action.shape[1:]))
            self.discriminator = TransitionDiscriminator(
                input_dim,
                self.discriminator_hidden_sizes,
                self.discriminator_lr,
                self.discriminator_batch_size,
                seed=int(self.rng.integers(2**31 - 1)) if self.rng is not None else None,
                reward_form=self.reward_form,
                label_smoothing=self.label_smoothing,
            )
        task_rewards = self.task_rewards(post_episodes)
        pre_all, post_all = pre_episodes.transitions(), post_episodes.transitions()
        accuracy = self.discriminator.accuracy(pre_all, post_all)
        if self._reset_due():
            # Drawn from the sampler's generator, which is saved with it: a resumed run rebuilds the same network.
            assert self.rng is not None
            self.discriminator.reset(int(self.rng.integers(2**31 - 1)))
        training = self.discriminator.train(pre_all, post_all, self.discriminator_updates)
        self.last_task_rewards = task_rewards
        stats: dict[str, Any] = {
            "curriculum/discriminator_loss": training["loss"],
            "curriculum/discriminator_accuracy": accuracy,
            "curriculum/reward_mean": float(task_rewards.mean()),
            "curriculum/reward_spread": float(task_rewards.std()),
            "curriculum/reward_min": float(task_rewards.min()),
            "curriculum/reward_max": float(task_rewards.max()),
        }
        if self._assignment is not None:
            counts = np.bincount(self._assignment, minlength=self._n_proposals)
            proposal_rewards = np.bincount(self._assignment, weights=task_rewards, minlength=self._n_proposals) / counts
            svpg_stats = self.svpg.update(proposal_rewards)
            stats["curriculum/particle_spread"] = svpg_stats["parameter_spread"]
            self._assignment = None
        normalised = self.to_unit(tasks)
        for dim, value in enumerate(np.asarray(tasks).mean(axis=0)):
            stats[f"curriculum/task_mean_{dim}"] = float(value)
        stats["curriculum/task_spread"] = float(normalised.std(axis=0).mean())
        # Recorded here, not in sample_tasks: an iteration cancelled by a callback trains on nothing.
        self.history.append(np.array(tasks, dtype=float))
        self.iteration += 1
        return stats

    def sampling_state(self) -> dict[str, Any]:
        # The particles' networks change only in update(); their positions, step counters, RNG and pending rollout
        # change in sample_tasks(), and all of those are in SVPG.__getstate__.
        state = super().sampling_state()
        state["svpg"] = None if self.svpg is None else copy.deepcopy(self.svpg.__getstate__())
        state["assignment"] = (copy.deepcopy(self._assignment), self._n_proposals)
        return state

    def restore_sampling_state(self, state: dict[str, Any]) -> None:
        super().restore_sampling_state(state)
        if state["svpg"] is None:
            self.svpg = None
        elif self.svpg is not None:
            self.svpg.__dict__.update(copy.deepcopy(state["svpg"]))
        self._assignment, self._n_proposals = copy.deepcopy(state["assignment"][0]), state["assignment"][1]

    def torch_state_names(self) -> list[str]:
        names = ["svpg.actors", "svpg.critics", "svpg.actor_optimizer", "svpg.critic_optimizer"] if self.svpg else []
        if self.discriminator is not None:
            names += ["discriminator.network", "discriminator.optimizer"]
        return names
