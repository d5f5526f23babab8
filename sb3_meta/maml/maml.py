"""MAML for reinforcement learning: REINFORCE inner loop, TRPO outer loop."""

from __future__ import annotations

import copy
from typing import Any, ClassVar, Literal, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_meta.common.episodes import EpisodeBatch, StepCallback
from sb3_meta.common.random import TorchRNG
from sb3_meta.common.type_aliases import Params
from sb3_meta.envs.task_space import check_task
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.maml.hyperparameters import check_hyperparameters, check_setup
from sb3_meta.maml.inner_loop import (
    InnerStep,
    compute_advantages,
    inner_update,
    repeat_over_tasks,
    take_inner_step,
)
from sb3_meta.maml.meta_algorithm import MetaAlgorithm
from sb3_meta.maml.outer_step import OuterStep, trpo_outer_step
from sb3_meta.maml.policies import MetaPolicy, check_policy_kwargs
from sb3_meta.presets import PRESETS, find_preset, resolve_maml_kwargs
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.utils.checks import is_integer
from sb3_meta.utils.deprecation import RenamedAttribute, renamed_kwargs
from sb3_meta.utils.timing import PhaseTimes

SelfMAML = TypeVar("SelfMAML", bound="MAML")


class MAML(MetaAlgorithm):
    """
    Model-Agnostic Meta-Learning (MAML) for reinforcement learning, with a vanilla policy gradient (REINFORCE)
    inner loop on a linear feature baseline and a TRPO outer loop differentiated through the inner step.

    Paper: https://arxiv.org/abs/1703.03400 (MAML), https://arxiv.org/abs/1502.05477 (TRPO),
    https://arxiv.org/abs/1910.07699 (curriculum in gradient-based meta-RL, the package's subject)
    Code: the reference is https://github.com/tristandeleu/pytorch-maml-rl (hyperparameters, losses and
    baseline); the SB3 structure follows sb3-contrib's TRPO.

    The outer step's Hessian-vector product uses that, at the current parameters, the Hessian of the mean KL
    between old and new *adapted* policies is exactly ``J^T F' J`` with ``F'`` the Fisher matrix at the adapted
    parameters and ``J`` the Jacobian of the inner update (``I - fast_lr * Hessian of the inner loss``), so no
    third-order derivative is needed.

    :param policy: the policy ("MlpPolicy" or a :class:`MetaPolicy` subclass)
    :param env: a task env (id string, instance, or a :class:`TaskSamplerWrapper` around one)
    :param sampler: the training-task sampler; ``None`` means ``Uniform()`` over the env's ``task_space``
        (or the sampler of ``env`` when ``env`` is a :class:`TaskSamplerWrapper`)
    :param meta_batch_size: tasks per meta-iteration
    :param fast_batch_size: episodes per task for each inner step and for the post-adaptation batch
    :param fast_lr: inner-loop learning rate
    :param n_inner_steps: inner gradient steps; 0 trains one policy on the task distribution as a single task with
        the same TRPO step (joint training: the "pretrained" baseline of Finn et al. 2017), whose iterations collect
        only the post-adaptation batch, with the meta-policy
    :param first_order: ignore second derivatives through the inner step (FOMAML)
    :param gamma: discount factor
    :param gae_lambda: GAE lambda of the advantages (1.0: discounted returns minus the baseline)
    :param normalize_advantage: standardise advantages per task and batch
    :param target_kl: TRPO trust-region bound on the mean KL between old and new adapted policies
    :param cg_max_steps: conjugate gradient iterations
    :param cg_damping: damping added to the Hessian-vector product
    :param line_search_shrinking_factor: step-fraction shrink factor of the line search
    :param line_search_max_iter: maximum step fractions tried by the line search
    :param n_workers: worker processes that step the sub-envs of envs without a batched implementation
        (``None``: what is fastest for the env, see :func:`~sb3_meta.envs.vec_env_choice.make_task_vec_env`)
    :param vec_env_cls: the :class:`TaskVecEnv` class to collect with, as SB3's ``vec_env_cls`` (``None``: chosen
        from ``n_workers`` and the env)
    :param vec_env_kwargs: extra arguments of ``vec_env_cls``
    :param threads: torch threads while ``learn`` runs: ``"auto"`` (default) follows the cores other processes
        leave free, up to torch's count at the start of ``learn``
        (:class:`~sb3_meta.common.threads.AdaptiveThreads`); an integer fixes them (needed for bitwise-reproducible
        runs); ``None`` leaves torch's setting alone
    :param policy_kwargs: extra arguments of the policy (``net_arch``, ``activation_fn``, ``log_std_init``)
    :param tensorboard_log: tensorboard log folder (None: no tensorboard)
    :param verbose: 0 none, 1 training information, 2 debug
    :param seed: seed of the policy initialisation, the sampler, action noise and env resets
    :param device: torch device ("auto", "cpu", "cuda"...)
    :param _init_setup_model: whether to build the network at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MetaPolicy}
    policy: MetaPolicy
    _renamed_attributes: ClassVar[dict[str, str]] = {"num_inner_steps": "n_inner_steps"}
    #: deprecated alias of :attr:`n_inner_steps`
    num_inner_steps = RenamedAttribute[int]("n_inner_steps")

    @renamed_kwargs(num_inner_steps="n_inner_steps")
    def __init__(
        self,
        policy: str | type[MetaPolicy],
        env: GymEnv | str | None,
        sampler: TaskSampler | None = None,
        meta_batch_size: int = 20,
        fast_batch_size: int = 20,
        fast_lr: float = 0.1,
        n_inner_steps: int = 1,
        first_order: bool = False,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        normalize_advantage: bool = True,
        target_kl: float = 0.01,
        cg_max_steps: int = 10,
        cg_damping: float = 1e-5,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 15,
        n_workers: int | None = None,
        vec_env_cls: type[TaskVecEnv] | None = None,
        vec_env_kwargs: dict[str, Any] | None = None,
        threads: int | Literal["auto"] | None = "auto",
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_hyperparameters(
            dict(
                meta_batch_size=meta_batch_size,
                fast_batch_size=fast_batch_size,
                fast_lr=fast_lr,
                n_inner_steps=n_inner_steps,
                first_order=first_order,
                gamma=gamma,
                gae_lambda=gae_lambda,
                normalize_advantage=normalize_advantage,
                target_kl=target_kl,
                cg_max_steps=cg_max_steps,
                cg_damping=cg_damping,
                line_search_shrinking_factor=line_search_shrinking_factor,
                line_search_max_iter=line_search_max_iter,
            )
        )
        check_policy_kwargs(policy_kwargs, strict=policy in ("MlpPolicy", MetaPolicy))
        check_setup(seed, device, vec_env_cls)
        super().__init__(
            policy=policy,
            env=env,
            sampler=sampler,
            learning_rate=fast_lr,
            n_workers=n_workers,
            vec_env_cls=vec_env_cls,
            vec_env_kwargs=vec_env_kwargs,
            threads=threads,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )
        self.meta_batch_size = meta_batch_size
        self.fast_batch_size = fast_batch_size
        self.fast_lr = fast_lr
        self.n_inner_steps = n_inner_steps
        self.first_order = first_order
        self.gamma = gamma
        self.gae_lambda = gae_lambda
        self.normalize_advantage = normalize_advantage
        self.target_kl = target_kl
        self.cg_max_steps = cg_max_steps
        self.cg_damping = cg_damping
        self.line_search_shrinking_factor = line_search_shrinking_factor
        self.line_search_max_iter = line_search_max_iter
        if _init_setup_model:
            self._setup_model()

    # ----------------------------------------------------------------------------------------------- set-up

    @classmethod
    def from_preset(
        cls: type[SelfMAML],
        env_id: str,
        env_kwargs: dict[str, Any] | None = None,
        sampler: TaskSampler | None = None,
        **kwargs: Any,
    ) -> SelfMAML:
        """
        The model ``sb3-meta train`` and the sweeps build for a task family: its preset (:mod:`sb3_meta.presets`,
        the reference's hyperparameters, env settings and sampler), with any of them overridden::

            model = MAML.from_preset("sb3_meta/HumanoidDirection-v0", sampler=MetaADR(), seed=0)

        :param env_id: a registered sb3-meta env id with a preset (or a preset name such as ``"ant-velocity"``)
        :param env_kwargs: ``gym.make`` arguments merged over the preset's (e.g. ``task_low``/``task_high``)
        :param sampler: the training-task sampler (``None``: the preset's, uniform where it has none)
        :param kwargs: :class:`MAML` arguments merged over the preset's (a ``policy_kwargs`` given replaces the
            preset's whole)
        :raises ValueError: for an env id without a preset (naming the ones that have one)
        """
        preset = find_preset(env_id)
        if preset is None:
            known = ", ".join(sorted(p.env_id for p in PRESETS.values()))
            raise ValueError(f"No preset for {env_id!r}: presets exist for {known}; for other envs build MAML(...) directly.")
        env = gym.make(preset.env_id, **{**copy.deepcopy(preset.env_kwargs), **(env_kwargs or {})})
        return cls(
            kwargs.pop("policy", "MlpPolicy"),
            env,
            sampler=sampler if sampler is not None else preset.make_sampler(),
            **{**preset.maml_kwargs(), **resolve_maml_kwargs(kwargs)},
        )

    @classmethod
    def _check_overrides(cls, overrides: dict[str, Any]) -> None:
        super()._check_overrides(overrides)
        check_hyperparameters(overrides)
        check_setup(overrides.get("seed"), overrides.get("device", "auto"), overrides.get("vec_env_cls"))
        if "sampler" in overrides and not isinstance(overrides["sampler"], TaskSampler):
            raise ValueError(f"sampler must be a sb3_meta TaskSampler such as MetaADR(), got {overrides['sampler']!r}.")
        if "policy_kwargs" in overrides:
            check_policy_kwargs(overrides["policy_kwargs"], strict=False)

    # ------------------------------------------------------------------------------------------ inner loop

    def compute_advantages(self, batch: EpisodeBatch) -> th.Tensor:
        """
        Advantages of a batch: linear baseline refit per task, GAE, per-task standardisation.

        :return: ``[n_tasks, n_episodes, horizon]``
        """
        return compute_advantages(batch, self.gamma, self.gae_lambda, self.normalize_advantage)

    def inner_update(self, params: Params, batch: EpisodeBatch, advantages: th.Tensor, create_graph: bool) -> Params:
        """
        One inner step per task with this model's ``fast_lr`` (see :func:`~sb3_meta.maml.inner_loop.inner_update`).

        :param params: task-batched parameters (requiring grad)
        :param create_graph: keep the graph of the gradient, for second-order meta-gradients
        :return: the adapted task-batched parameters
        """
        return inner_update(self.policy, params, batch, advantages, self.fast_lr, create_graph)

    @renamed_kwargs(num_steps="n_steps")
    def adapt_to_tasks(
        self,
        tasks: np.ndarray,
        n_episodes: int,
        n_steps: int,
        vec_env: TaskVecEnv | None = None,
        rng: TorchRNG | None = None,
        on_step: StepCallback | None = None,
    ) -> tuple[list[InnerStep], Params] | None:
        """
        Collect episodes and take ``n_steps`` inner steps for each task, in one batched pass over tasks.

        :param tasks: ``[n_tasks, *task_shape]``
        :param n_episodes: episodes per task and inner step
        :param n_steps: inner steps
        :param vec_env: env to collect with (default: the model's)
        :param rng: random generator (default: the model's)
        :param on_step: collection callback (see :func:`collect_episodes`); its step locals also hold
            ``phase="pre_adaptation"`` and ``inner_step``
        :return: each step's episodes and advantages, and the adapted task-batched parameters (detached);
            ``None`` if ``on_step`` stopped the collection
        """
        return self._collect_and_adapt(
            tasks, n_episodes=n_episodes, n_steps=n_steps, vec_env=vec_env or self.collection_env, rng=rng, on_step=on_step
        )

    def _collect_and_adapt(
        self,
        tasks: np.ndarray,
        *,
        n_episodes: int,
        n_steps: int,
        vec_env: TaskVecEnv,
        rng: TorchRNG | None = None,
        on_step: StepCallback | None = None,
        keep_curvature: bool = False,
        times: PhaseTimes | None = None,
    ) -> tuple[list[InnerStep], Params] | None:
        """
        :meth:`adapt_to_tasks`, timing the inner updates as ``adaptation`` in ``times``.

        :param keep_curvature: keep the inner steps' passes for the outer step (:func:`take_inner_step`)
        """
        rng = rng or self.rng
        times = times or PhaseTimes()
        params = repeat_over_tasks(self.policy.meta_parameters(), len(tasks))
        inner_steps: list[InnerStep] = []
        for step in range(n_steps):
            batch = self.collect_phase(
                tasks, params if step > 0 else None, n_episodes, on_step, "pre_adaptation", step, vec_env, rng
            )
            if batch is None:
                return None
            with times("adaptation"):
                step_record, params = take_inner_step(
                    self.policy, params, batch, self.compute_advantages(batch), self.fast_lr, keep_curvature
                )
            inner_steps.append(step_record)
        return inner_steps, params

    @renamed_kwargs(num_steps="n_steps")
    def adapt(self, task: Any, n_episodes: int | None = None, n_steps: int | None = None) -> MetaPolicy:
        """
        Adapt the meta-policy to one task with the inner loop.

        :param task: the task (any finite task of the env's task shape, also outside the training box)
        :param n_episodes: episodes per inner step (default ``fast_batch_size``)
        :param n_steps: inner steps (default ``n_inner_steps``; 0 returns a copy of the meta-policy)
        :return: a new policy with the adapted parameters, usable with ``predict`` and SB3's ``evaluate_policy``
            on an env whose task is set to ``task``
        """
        vec_env = self.collection_env
        task_array = check_task(task, vec_env.task_space)
        n_episodes = self.fast_batch_size if n_episodes is None else n_episodes
        n_steps = self.n_inner_steps if n_steps is None else n_steps
        if not (is_integer(n_episodes) and n_episodes >= 1 and is_integer(n_steps) and n_steps >= 0):
            raise ValueError(f"adapt needs integers n_episodes >= 1 and n_steps >= 0, got {n_episodes!r} and {n_steps!r}.")
        adapted_policy = copy.deepcopy(self.policy)
        if n_steps > 0:
            result = self.adapt_to_tasks(task_array[None], n_episodes, n_steps)
            assert result is not None
            _, params = result
            adapted_policy.load_state_dict({k: v[0] for k, v in params.items()})
        adapted_policy.set_training_mode(False)
        return adapted_policy

    # ------------------------------------------------------------------------------------------- training

    @property
    def max_timesteps_per_iteration(self) -> int:
        """Timesteps one meta-iteration collects at most (fewer when episodes end early): with
        :class:`~sb3_meta.common.callbacks.StopTrainingOnMaxIterations`, ``learn(n * max_timesteps_per_iteration,
        callback=StopTrainingOnMaxIterations(n))`` trains exactly ``n`` meta-iterations."""
        horizon = self.collection_env.horizon
        return self.meta_batch_size * self.fast_batch_size * horizon * (self.n_inner_steps + 1)

    def learn(
        self: SelfMAML,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MAML",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAML:
        """See :meth:`MetaAlgorithm.learn <sb3_meta.maml.meta_algorithm.MetaAlgorithm.learn>`; one meta-iteration
        collects ``meta_batch_size * fast_batch_size * horizon * (n_inner_steps + 1)`` timesteps at most."""
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)

    def outer_step(
        self, inner_steps: list[InnerStep], adapted: Params, post: EpisodeBatch, post_advantages: th.Tensor
    ) -> OuterStep:
        """
        The outer TRPO step with this model's settings (:func:`~sb3_meta.maml.outer_step.trpo_outer_step`); the
        policy is left as it is.

        :param inner_steps: the iteration's inner steps (:meth:`adapt_to_tasks`)
        :param adapted: the adapted task-batched parameters that collected ``post``
        :param post: the post-adaptation episodes
        :param post_advantages: their advantages (:meth:`compute_advantages`)
        :return: the new meta-parameters, the logger's statistics and the phases' timings
        """
        return trpo_outer_step(
            self.policy,
            inner_steps,
            adapted,
            post,
            post_advantages,
            fast_lr=self.fast_lr,
            first_order=self.first_order,
            damping=self.cg_damping,
            target_kl=self.target_kl,
            cg_max_steps=self.cg_max_steps,
            line_search_shrinking_factor=self.line_search_shrinking_factor,
            line_search_max_iter=self.line_search_max_iter,
        )

    def _run_meta_iteration(self, callback: BaseCallback, rng_state: dict[str, Any], sampler_state: Any) -> bool:
        tasks, iteration, on_step = self._start_iteration(callback, self.fast_batch_size)
        times = PhaseTimes()
        with times("collection"):
            adaptation = self._collect_and_adapt(
                tasks,
                n_episodes=self.fast_batch_size,
                n_steps=self.n_inner_steps,
                vec_env=self.collection_env,
                on_step=on_step,
                keep_curvature=not self.first_order,
                times=times,
            )
            if adaptation is None:
                return self._cancel_iteration(rng_state, sampler_state)
            inner_steps, adapted = adaptation
            post = self.collect_phase(tasks, adapted, self.fast_batch_size, on_step, "post_adaptation", None)
        if post is None:
            return self._cancel_iteration(rng_state, sampler_state)
        with times("post_advantages"):
            post_advantages = self.compute_advantages(post)
        # With no inner step (joint training) the policy before adaptation is the one that collected the post batch.
        pre = inner_steps[0].batch if inner_steps else post
        self._end_rollout(
            callback,
            iteration,
            inner_steps=inner_steps,
            adapted_params=adapted,
            pre_episodes=pre,
            post_episodes=post,
            post_advantages=post_advantages,
        )
        with times("curriculum"):
            curriculum_stats = self.sampler.update(tasks, pre, post)
        step = self.outer_step(inner_steps, adapted, post, post_advantages)
        with th.no_grad():
            for name, param in self.policy.meta_parameters().items():
                param.copy_(step.parameters[name])
        self._n_updates += 1
        seconds = times.seconds
        self.last_timings = {
            "sampling": seconds["collection"] - seconds.get("adaptation", 0.0),
            "adaptation": seconds.get("adaptation", 0.0),
            "post_advantages": seconds["post_advantages"],
            "curriculum": seconds["curriculum"],
            "trpo_step": sum(step.timings.values()),
        }
        self._record_iteration(pre, post, {**step.stats, **curriculum_stats})
        return True
