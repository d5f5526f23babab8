"""Reptile (Nichol et al., 2018) with a Stable-Baselines3 on-policy algorithm as the inner learner."""

from __future__ import annotations

import copy
import inspect
from collections.abc import Callable
from typing import Any, ClassVar, Literal, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_meta.common.episodes import EpisodeBatch, StepCallback
from sb3_meta.common.random import TorchRNG
from sb3_meta.common.type_aliases import Params
from sb3_meta.envs.task_space import check_task
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.maml.meta_algorithm import MetaAlgorithm
from sb3_meta.reptile.inner_algorithms import resolve_inner_algorithm
from sb3_meta.reptile.inner_learner import InnerLearnerSpec, adapt_inner
from sb3_meta.reptile.meta_update import reptile_direction
from sb3_meta.reptile.parallel import InnerLearnerPool
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.utils.checks import check_count, check_finite_number
from sb3_meta.utils.timing import PhaseTimes

SelfReptile = TypeVar("SelfReptile", bound="Reptile")
#: inner-algorithm arguments Reptile sets itself
_SET_BY_REPTILE = ("policy", "env", "seed", "device", "verbose", "tensorboard_log", "policy_kwargs", "_init_setup_model")


def actor_gaussian(policy: ActorCriticPolicy, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """
    The mean and log-std of an SB3 actor-critic policy's diagonal Gaussian, for observations with any leading shape.

    :param policy: the policy (its action distribution must be SB3's ``DiagGaussianDistribution``)
    :param obs: ``[..., *obs_shape]``
    :return: mean ``[..., act_dim]`` and log-std ``[act_dim]``
    """
    obs_shape = policy.observation_space.shape
    assert obs_shape is not None
    leading = obs.shape[: obs.dim() - len(obs_shape)]
    features = policy.extract_features(obs.reshape(-1, *obs_shape), policy.pi_features_extractor)
    mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
    return mean.reshape(*leading, mean.shape[-1]), policy.log_std


class _ActorGaussian(th.nn.Module):
    """An SB3 policy's actor as a module whose forward is :func:`actor_gaussian`, for ``torch.func.functional_call``."""

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return actor_gaussian(self.policy, obs)


class ReptileStep:
    """
    One Reptile adaptation of a batch of tasks: the episodes the meta-policy collected on them (what evaluation and
    the samplers call the pre-adaptation batch).

    :param batch: the episodes
    """

    def __init__(self, batch: EpisodeBatch) -> None:
        self.batch = batch


class Reptile(MetaAlgorithm):
    """
    Reptile (first-order meta-learning), with a Stable-Baselines3 on-policy algorithm as the inner learner.

    Each meta-iteration draws ``meta_batch_size`` tasks from the sampler; for each task the meta-parameters are
    loaded into the inner algorithm (its optimizer state reset), which runs ``n_inner_updates`` of its own updates on
    that task through its own ``learn``; then ``theta <- theta + epsilon * mean_i (theta_i - theta)``, or, with
    ``meta_optimizer_class``, that optimizer's step on the meta-gradient ``theta - mean_i theta_i``. The sampler gets
    ``n_episodes`` episodes per task collected with ``theta`` and as many with each adapted ``theta_i``, in the
    batched layout MAML's samplers read, so Meta-ADR, ALP-GMM, BoundaryADR and PrioritizedTasks work unchanged.

    Paper: https://arxiv.org/abs/1803.02999 (Reptile); the inner learners are SB3's own (PPO, A2C) or sb3-contrib's
    TRPO, trained through their ``learn``. Off-policy algorithms are refused: a per-task replay buffer would be
    refilled from scratch for every task and update.

    With ``n_workers > 1`` the meta-batch's tasks are adapted side by side in that many worker processes, each with
    its own inner learner on the CPU, built once; they start at the first adaptation of a ``learn`` call (or of an
    ``adapt_to_tasks`` outside one) and end when it returns. Each task keeps its seed and every inner learner runs
    on one torch thread, in the workers and in this process alike, so a seeded run gives the same parameters, bit
    for bit, for any ``n_workers`` (on a CPU model).

    :param policy: ``"MlpPolicy"`` (the inner algorithm's actor-critic MLP) or an SB3 ``ActorCriticPolicy`` subclass
    :param env: a task env (id string, instance, or a task-sampler wrapper around one)
    :param inner_algorithm: the inner learner: a class (``PPO``, ``A2C``, ``sb3_contrib.TRPO``) or its name
        (``"ppo"``, ``"a2c"``, ``"trpo"``)
    :param inner_kwargs: the inner algorithm's own arguments (``n_steps``, ``batch_size``, ``n_epochs``,
        ``learning_rate``, ...), checked against its signature
    :param n_inner_updates: the inner algorithm's updates per task (each one rollout of ``n_steps x n_inner_envs`` steps
        and its training)
    :param meta_step_size: Reptile's epsilon, a number or an SB3 schedule of the remaining progress (e.g.
        ``lambda p: 0.5 * p`` anneals it linearly to 0 over a ``learn`` call); the default, 0.1, is held fixed,
        since a ``learn`` budget need not be the whole training (a run resumed across calls would restart the
        annealing)
    :param meta_batch_size: tasks per meta-iteration
    :param n_episodes: episodes per task collected with the meta-parameters and with the adapted ones, for the
        sampler, the logger and callbacks
    :param n_inner_envs: copies of the task env each inner learner steps (SB3 batches their policy forwards)
    :param sampler: the training-task sampler (``None``: uniform over the env's task space)
    :param meta_optimizer_class: a torch optimizer for the meta-gradient (``None``: the plain update)
    :param meta_optimizer_kwargs: its arguments besides the learning rate (which is ``meta_step_size``)
    :param n_workers: worker processes that adapt the tasks of a meta-iteration (or an evaluation) side by side
        (``None`` or 1: one task after the other in this process; see above); also the cores that step the batched
        collection env's sub-envs, as for :class:`~sb3_meta.MAML` (``None``: what is fastest for the env)
    :param threads: torch threads of this process's collections and meta-update while ``learn`` runs (see
        :class:`~sb3_meta.MAML`); the inner learners run on one thread each
    :param policy_kwargs: the policy's arguments (``net_arch``, ``activation_fn``, ...), as for the inner algorithm
    :param tensorboard_log: tensorboard log folder (None: no tensorboard)
    :param verbose: 0 none, 1 training information
    :param seed: seed of the policy initialisation, the sampler, the inner learners and the collections
    :param device: torch device
    :param _init_setup_model: whether to build the network at creation
    """

    policy_aliases: ClassVar[dict[str, type[ActorCriticPolicy]]] = {"MlpPolicy": ActorCriticPolicy}
    policy: ActorCriticPolicy  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str | None,
        inner_algorithm: type[OnPolicyAlgorithm] | str = "ppo",
        inner_kwargs: dict[str, Any] | None = None,
        n_inner_updates: int = 1,
        meta_step_size: float | Schedule = 0.1,
        meta_batch_size: int = 20,
        n_episodes: int = 10,
        n_inner_envs: int = 1,
        sampler: TaskSampler | None = None,
        meta_optimizer_class: type[th.optim.Optimizer] | None = None,
        meta_optimizer_kwargs: dict[str, Any] | None = None,
        n_workers: int | None = None,
        threads: int | Literal["auto"] | None = "auto",
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self.inner_algorithm = resolve_inner_algorithm(inner_algorithm)
        self.inner_kwargs = _checked_inner_kwargs(self.inner_algorithm, inner_kwargs)
        self.n_inner_updates = check_count("n_inner_updates", n_inner_updates, owner="Reptile")
        self.meta_batch_size = check_count("meta_batch_size", meta_batch_size, owner="Reptile")
        self.n_episodes = check_count("n_episodes", n_episodes, owner="Reptile")
        # Not n_envs: SB3's base class sets that to the collection env's count.
        self.n_inner_envs = check_count("n_inner_envs", n_inner_envs, owner="Reptile")
        if not callable(meta_step_size):
            check_finite_number("meta_step_size", meta_step_size, owner="Reptile")
            if meta_step_size < 0:
                raise ValueError(f"Reptile: meta_step_size must be >= 0 (0 leaves theta unchanged), got {meta_step_size!r}.")
        if meta_optimizer_class is not None and not (
            isinstance(meta_optimizer_class, type) and issubclass(meta_optimizer_class, th.optim.Optimizer)
        ):
            raise ValueError(
                f"Reptile: meta_optimizer_class must be a torch.optim.Optimizer class, got {meta_optimizer_class!r}."
            )
        self.meta_optimizer_class = meta_optimizer_class
        self.meta_optimizer_kwargs = dict(meta_optimizer_kwargs or {})
        #: the worker processes of n_workers > 1, from the first adaptation until learn returns
        self._inner_pool: InnerLearnerPool | None = None
        #: whether learn is running: an adaptation outside it (an evaluation) closes the workers when it ends
        self._learning = False
        super().__init__(
            policy=policy,
            env=env,
            sampler=sampler,
            learning_rate=meta_step_size,  # type: ignore[arg-type]
            n_workers=n_workers,
            threads=threads,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )
        if _init_setup_model:
            self._setup_model()

    # ----------------------------------------------------------------------------------------------- set-up

    def _check_policy(self, policy: Any) -> None:
        if isinstance(policy, str):
            if policy not in self.policy_aliases:
                raise ValueError(f"Unknown policy {policy!r}: Reptile supports 'MlpPolicy' or an ActorCriticPolicy subclass.")
        elif not (isinstance(policy, type) and issubclass(policy, ActorCriticPolicy)):
            raise ValueError(f"Reptile needs 'MlpPolicy' or an SB3 ActorCriticPolicy subclass, got {policy!r}.")

    def _make_policy(self) -> ActorCriticPolicy:
        # The inner algorithm builds the policy (its architecture, lr schedule and optimizer): the meta-policy is a
        # copy of its first one, and that learner is reused for every task (parameters and optimizer reset each time).
        # The worker processes of n_workers build theirs from the same description, kept for them.
        self._inner_spec = InnerLearnerSpec(
            algorithm=self.inner_algorithm,
            policy_class=self.policy_class,  # type: ignore[arg-type]
            policy_kwargs=self.policy_kwargs,
            inner_kwargs=self.inner_kwargs,
            n_envs=self.n_inner_envs,
            # The model's task env from its id, or copies of the instance it was given.
            env_spec=gym.spec(self.env_id) if self.env_id is not None else None,
            env_kwargs=self.env_kwargs,
            env=self.env.envs[0] if self.env_id is None else None,  # type: ignore[union-attr]
        )
        self._inner = self._inner_spec.build(self.seed, self.device)
        return copy.deepcopy(self._inner.policy)

    def _setup_model(self) -> None:
        if not isinstance(self.observation_space, spaces.Box):
            raise ValueError("Reptile needs a Box observation space.")
        super()._setup_model()
        self.meta_optimizer: th.optim.Optimizer | None = None
        if self.meta_optimizer_class is not None:
            self.meta_optimizer = self.meta_optimizer_class(
                self.policy.parameters(), lr=self.lr_schedule(1.0), **self.meta_optimizer_kwargs
            )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_inner", "_inner_spec", "_inner_pool", "_learning"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state, variables = super()._get_torch_save_params()
        return (state + ["meta_optimizer"] if self.meta_optimizer is not None else state), variables

    @property
    def max_timesteps_per_iteration(self) -> int:
        horizon = self.collection_env.horizon
        rollout = self.inner_kwargs.get(
            "n_steps", inspect.signature(self.inner_algorithm.__init__).parameters["n_steps"].default
        )
        return self.meta_batch_size * (2 * self.n_episodes * horizon + self.n_inner_updates * int(rollout) * self.n_inner_envs)

    # ------------------------------------------------------------------------------------------ adaptation

    def policy_fn(self, params: list[Params] | None = None) -> Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]]:
        """
        :param params: each task's adapted parameters (from :meth:`adapt_to_tasks`; ``None``: the meta-policy's for
            every task)
        :return: observations ``[n_tasks, n_episodes, *obs_shape]`` -> ``(mean, log_std)`` of each task's policy
        """
        if params is None:
            return lambda obs: actor_gaussian(self.policy, obs)
        actor = _ActorGaussian(self.policy)
        named = [{f"policy.{name}": value for name, value in task_params.items()} for task_params in params]

        def per_task(obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
            pairs = [th.func.functional_call(actor, task_params, (obs[i],)) for i, task_params in enumerate(named)]
            means = th.stack([mean for mean, _ in pairs])
            log_stds = th.stack([log_std for _, log_std in pairs])
            return means, log_stds.reshape(len(named), *([1] * (means.dim() - 2)), log_stds.shape[-1])

        return per_task

    def _adapt_tasks(self, tasks: np.ndarray, n_updates: int, seeds: list[int]) -> list[Params]:
        """
        :return: each task's parameters after ``n_updates`` of the inner algorithm's updates from theta, each task
            with its seed: in the worker processes with ``n_workers > 1``, else one task after the other in this
            process (the same bits either way, see :func:`~sb3_meta.reptile.inner_learner.adapt_inner`)
        """
        theta = self.policy.state_dict()
        if self.n_workers is None or self.n_workers == 1:
            return [adapt_inner(self._inner, theta, task, n_updates, seed) for task, seed in zip(tasks, seeds)]
        if self._inner_pool is None:
            self._inner_pool = InnerLearnerPool(self._inner_spec, self.n_workers)
        try:
            adapted = self._inner_pool.adapt(theta, tasks, seeds, n_updates)
        finally:
            if not self._learning:  # an evaluation outside learn: no process outlives the call
                self._close_inner_pool()
        return [{name: value.to(self.device) for name, value in params.items()} for params in adapted]

    def _close_inner_pool(self) -> None:
        if self._inner_pool is not None:
            self._inner_pool.close()
            self._inner_pool = None

    def adapt_to_tasks(
        self,
        tasks: np.ndarray,
        n_episodes: int,
        n_steps: int,
        vec_env: TaskVecEnv | None = None,
        rng: TorchRNG | None = None,
        on_step: StepCallback | None = None,
    ) -> tuple[list[ReptileStep], list[Params]] | None:
        """
        Collect ``n_episodes`` episodes per task with the meta-policy, then run ``n_steps`` of the inner algorithm's
        updates on each task (:meth:`MetaAlgorithm.adapt_to_tasks`).

        :return: the step holding the meta-policy's episodes, and each task's adapted parameters
        """
        rng = rng or self.rng
        pre = self.collect_phase(tasks, None, n_episodes, on_step, "pre_adaptation", 0, vec_env, rng)
        if pre is None:
            return None
        if n_steps == 0:
            meta = {name: value.detach().clone() for name, value in self.policy.named_parameters()}
            return [ReptileStep(pre)], [meta for _ in tasks]
        return [ReptileStep(pre)], self._adapt_tasks(tasks, n_steps, [rng.integers() for _ in tasks])

    def adapt(self, task: Any, n_steps: int | None = None) -> ActorCriticPolicy:
        """
        Adapt the meta-policy to one task with ``n_steps`` (default ``n_inner_updates``) of the inner algorithm's
        updates.

        :return: a new policy with the adapted parameters, usable with ``predict`` and SB3's ``evaluate_policy``
        """
        n_steps = self.n_inner_updates if n_steps is None else check_count("n_steps", n_steps, least=0, owner="adapt")
        task_array = check_task(task, self.collection_env.task_space)
        adapted = copy.deepcopy(self.policy)
        if n_steps > 0:
            # In this process whatever n_workers says: one task gains nothing from a worker.
            params = adapt_inner(self._inner, self.policy.state_dict(), task_array, n_steps, self.rng.integers())
            adapted.load_state_dict(params, strict=False)
        adapted.set_training_mode(False)
        return adapted

    # ------------------------------------------------------------------------------------------- training

    def learn(
        self: SelfReptile,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfReptile:
        """
        Meta-train as :meth:`MetaAlgorithm.learn <sb3_meta.maml.meta_algorithm.MetaAlgorithm.learn>` does (the same
        arguments); with ``n_workers > 1`` the inner learners' worker processes start at the first adaptation and
        end when it returns or raises (Ctrl-C included).

        :return: the trained model
        """
        self._learning = True
        try:
            return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
        finally:
            self._learning = False
            self._close_inner_pool()

    def _run_meta_iteration(self, callback: BaseCallback, rng_state: dict[str, Any], sampler_state: Any) -> bool:
        tasks, iteration, on_step = self._start_iteration(callback, self.n_episodes)
        times = PhaseTimes()
        with times("sampling"):
            pre = self.collect_phase(tasks, None, self.n_episodes, on_step, "pre_adaptation", 0)
        if pre is None:
            return self._cancel_iteration(rng_state, sampler_state)
        with times("adaptation"):
            adapted = self._adapt_tasks(tasks, self.n_inner_updates, [self.rng.integers() for _ in tasks])
            self.num_timesteps += len(tasks) * self._inner_steps_per_task()
        with times("sampling"):
            post = self.collect_phase(tasks, adapted, self.n_episodes, on_step, "post_adaptation", None)
        if post is None:
            return self._cancel_iteration(rng_state, sampler_state)
        self._end_rollout(
            callback,
            iteration,
            inner_steps=[ReptileStep(pre)],
            adapted_params=adapted,
            pre_episodes=pre,
            post_episodes=post,
            post_advantages=None,
        )
        with times("curriculum"):
            curriculum_stats = self.sampler.update(tasks, pre, post)
        with times("meta_update"):
            step_size = self._meta_update(adapted)
        self._n_updates += 1
        self.last_timings = dict(times.seconds)
        self._record_iteration(pre, post, {"train/meta_step_size": step_size, **curriculum_stats})
        return True

    def _inner_steps_per_task(self) -> int:
        assert self._inner is not None
        return self.n_inner_updates * self._inner.n_steps * self._inner.n_envs

    def _meta_update(self, adapted: list[Params]) -> float:
        """Move the meta-parameters towards the adapted ones; :return: the step size used"""
        step_size = float(self.lr_schedule(self._current_progress_remaining))
        names = [name for name, _ in self.policy.named_parameters()]
        theta = dict(self.policy.named_parameters())
        directions = reptile_direction({name: p.detach() for name, p in theta.items()}, adapted)
        with th.no_grad():
            if self.meta_optimizer is None:
                for name in names:
                    theta[name].add_(step_size * directions[name])
                return step_size
            for group in self.meta_optimizer.param_groups:
                group["lr"] = step_size
            for name in names:
                theta[name].grad = -directions[name]
        self.meta_optimizer.step()
        return step_size


def _checked_inner_kwargs(algorithm: type[BaseAlgorithm], kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """:return: ``kwargs`` if ``algorithm`` takes every one of them; :raises ValueError: naming one it does not take"""
    kwargs = dict(kwargs or {})
    if not isinstance(kwargs, dict):
        raise ValueError(f"Reptile: inner_kwargs must be a dict of {algorithm.__name__}'s arguments, got {kwargs!r}.")
    reserved = sorted(set(kwargs) & set(_SET_BY_REPTILE))
    if reserved:
        raise ValueError(
            f"Reptile: inner_kwargs may not set {reserved[0]!r}: Reptile sets it (give policy_kwargs, seed, device to it)."
        )
    accepted = set(inspect.signature(algorithm.__init__).parameters) - {"self", *_SET_BY_REPTILE}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(
            f"Reptile: {algorithm.__name__} does not take {unknown[0]!r} (its inner_kwargs: {', '.join(sorted(accepted))})."
        )
    return kwargs
