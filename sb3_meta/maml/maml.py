"""MAML for reinforcement learning: REINFORCE inner loop, TRPO outer loop."""

from __future__ import annotations

import copy
import io
import os
import pathlib
import sys
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_meta.common.baselines import linear_baseline_values
from sb3_meta.common.callbacks import MetaProgressBarCallback
from sb3_meta.common.episodes import EpisodeBatch, StepCallback, collect_episodes
from sb3_meta.common.mlp_curvature import mlp_fisher_product, mlp_inner_loss_hessian_product
from sb3_meta.common.policy_gradient import (
    episode_mean,
    gaussian_kl,
    gaussian_log_prob,
    reinforce_loss,
    reinforce_weights,
    surrogate_loss,
)
from sb3_meta.common.random import TorchRNG
from sb3_meta.common.returns import generalized_advantages, normalize_advantages
from sb3_meta.common.trpo import (
    backtracking_line_search,
    conjugate_gradient,
    flatten_params,
    gaussian_fisher_product,
    hessian_vector_product,
    unflatten_params,
)
from sb3_meta.common.type_aliases import Params
from sb3_meta.envs.task_space import check_task, get_task_env
from sb3_meta.envs.vec_task_env import TaskVecEnv, make_task_vec_env
from sb3_meta.maml.policies import MetaPolicy
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.uniform import Uniform
from sb3_meta.samplers.wrappers import TaskSamplerWrapper, find_task_sampler_wrapper

SelfMAML = TypeVar("SelfMAML", bound="MAML")


@dataclass(frozen=True)
class InnerStep:
    """
    One inner step of every task.

    :param batch: the episodes it adapts on
    :param advantages: their advantages ``[n_tasks, n_episodes, horizon]``
    :param params: the task-batched parameters the step starts from (detached)
    """

    batch: EpisodeBatch
    advantages: th.Tensor
    params: Params


def _with_locals(on_step: StepCallback, **extra: Any) -> StepCallback:
    """:return: ``on_step`` with ``extra`` added to every step's locals (the collection phase)."""
    return lambda step_locals: on_step({**step_locals, **extra})


def _repeat_over_tasks(params: Params, n_tasks: int) -> Params:
    """:return: leaf copies of ``params`` with a leading task axis, requiring grad."""
    return {k: v.detach().unsqueeze(0).repeat(n_tasks, *([1] * v.dim())).requires_grad_(True) for k, v in params.items()}


class MAML(BaseAlgorithm):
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
    :param num_inner_steps: inner gradient steps; 0 trains one policy on the task distribution as a single task with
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
        (``None``: what is fastest for the env, see :func:`~sb3_meta.envs.vec_task_env.make_task_vec_env`)
    :param vec_env_cls: the :class:`TaskVecEnv` class to collect with, as SB3's ``vec_env_cls`` (``None``: chosen
        from ``n_workers`` and the env)
    :param vec_env_kwargs: extra arguments of ``vec_env_cls``
    :param policy_kwargs: extra arguments of the policy (``net_arch``, ``activation_fn``, ``log_std_init``)
    :param tensorboard_log: tensorboard log folder (None: no tensorboard)
    :param verbose: 0 none, 1 training information, 2 debug
    :param seed: seed of the policy initialisation, the sampler, action noise and env resets
    :param device: torch device ("auto", "cpu", "cuda"...)
    :param _init_setup_model: whether to build the network at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MetaPolicy}
    policy: MetaPolicy

    def __init__(
        self,
        policy: str | type[MetaPolicy],
        env: GymEnv | str | None,
        sampler: TaskSampler | None = None,
        meta_batch_size: int = 20,
        fast_batch_size: int = 20,
        fast_lr: float = 0.1,
        num_inner_steps: int = 1,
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
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self._check_hyperparameters(
            meta_batch_size=meta_batch_size,
            fast_batch_size=fast_batch_size,
            fast_lr=fast_lr,
            num_inner_steps=num_inner_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            target_kl=target_kl,
            cg_max_steps=cg_max_steps,
            cg_damping=cg_damping,
            line_search_shrinking_factor=line_search_shrinking_factor,
            line_search_max_iter=line_search_max_iter,
        )
        self._check_policy(policy)
        if sampler is not None and not isinstance(sampler, TaskSampler):
            raise ValueError(f"sampler must be a sb3_meta TaskSampler such as Uniform() or MetaADR(), got {sampler!r}.")
        if tensorboard_log is not None and sb3_logger.SummaryWriter is None:
            raise ValueError(
                f"tensorboard_log={tensorboard_log!r} needs tensorboard, which is not installed: "
                'pip install "sb3-meta[tensorboard]" (or pass tensorboard_log=None).'
            )
        wrapper = self._wrap_task_env(env, sampler) if env is not None else None
        spec = wrapper.spec if wrapper is not None else None
        #: id and kwargs of the registered env, from which ``load`` rebuilds the env when none is given
        self.env_id: str | None = spec.id if spec is not None else None
        self.env_kwargs: dict[str, Any] = dict(spec.kwargs) if spec is not None else {}
        if spec is not None and spec.max_episode_steps is not None:
            self.env_kwargs["max_episode_steps"] = spec.max_episode_steps  # gym.make's TimeLimit, not in spec.kwargs
        if env is None and _init_setup_model:
            raise ValueError("MAML needs a task env to build the model: pass an env id such as 'sb3_meta/Navigation2D-v0'.")
        super().__init__(
            policy=policy,
            env=wrapper,  # type: ignore[arg-type]
            learning_rate=fast_lr,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=False,
            seed=seed,
            supported_action_spaces=(spaces.Box,),
        )
        task_wrapper = find_task_sampler_wrapper(wrapper)
        self.sampler: TaskSampler = task_wrapper.sampler if task_wrapper is not None else (sampler or Uniform())
        self.meta_batch_size = meta_batch_size
        self.fast_batch_size = fast_batch_size
        self.fast_lr = fast_lr
        self.num_inner_steps = num_inner_steps
        self.first_order = first_order
        self.gamma = gamma
        self.gae_lambda = gae_lambda
        self.normalize_advantage = normalize_advantage
        self.target_kl = target_kl
        self.cg_max_steps = cg_max_steps
        self.cg_damping = cg_damping
        self.line_search_shrinking_factor = line_search_shrinking_factor
        self.line_search_max_iter = line_search_max_iter
        self.n_workers = n_workers
        self.vec_env_cls = vec_env_cls
        self.vec_env_kwargs = dict(vec_env_kwargs or {})
        self._n_updates = 0
        #: wall-clock seconds of the last meta-iteration's phases (sampling, adaptation, curriculum, trpo_step)
        self.last_timings: dict[str, float] = {}
        self._adaptation_time = 0.0
        self._iteration_start: tuple[dict[str, Any], Any, int] | None = None
        if _init_setup_model:
            self._setup_model()

    # ----------------------------------------------------------------------------------------------- set-up

    @staticmethod
    def _check_hyperparameters(**values: Any) -> None:
        for name in ("meta_batch_size", "fast_batch_size", "num_inner_steps", "cg_max_steps", "line_search_max_iter"):
            value, least = values[name], 0 if name == "num_inner_steps" else 1
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
        for name in ("fast_lr", "target_kl"):
            if not (isinstance(values[name], (int, float)) and np.isfinite(values[name]) and values[name] > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {values[name]!r}.")
        for name in ("gamma", "gae_lambda"):
            if not (0.0 <= values[name] <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], got {values[name]!r}.")
        if not values["cg_damping"] >= 0:
            raise ValueError(f"cg_damping must be >= 0, got {values['cg_damping']!r}.")
        if not 0.0 < values["line_search_shrinking_factor"] < 1.0:
            raise ValueError(
                f"line_search_shrinking_factor must lie in (0, 1), got {values['line_search_shrinking_factor']!r}."
            )

    def _check_policy(self, policy: Any) -> None:
        if isinstance(policy, str):
            if policy not in self.policy_aliases:
                raise ValueError(
                    f"Unknown policy {policy!r}: MAML supports {sorted(self.policy_aliases)} or a MetaPolicy subclass."
                )
        elif not (isinstance(policy, type) and issubclass(policy, MetaPolicy)):
            raise ValueError(
                f"MAML needs 'MlpPolicy' or a sb3_meta MetaPolicy subclass, got {policy!r}; "
                "is this a model saved by another algorithm?"
            )

    @staticmethod
    def _wrap_task_env(env: GymEnv | str, sampler: TaskSampler | None) -> gym.Env:
        """:return: ``env`` as a gymnasium env with a :class:`TaskSamplerWrapper` in its chain, validated."""
        if isinstance(env, str):
            try:
                env = gym.make(env)
            except gym.error.Error as error:
                raise ValueError(f"Cannot make env {env!r}: {error}. Did you `import sb3_meta` first?") from None
        if isinstance(env, VecEnv):
            if not isinstance(env, DummyVecEnv) or env.num_envs != 1:
                raise ValueError("MAML vectorises task envs itself: pass one gymnasium env, not a VecEnv.")
            env = env.envs[0]
        get_task_env(env)
        if not isinstance(env.action_space, spaces.Box):
            raise ValueError(f"MAML needs a continuous (Box) action space, got {env.action_space!r}.")
        wrapper = find_task_sampler_wrapper(env)
        if wrapper is None:
            return TaskSamplerWrapper(env, sampler or Uniform())
        if sampler is not None and sampler is not wrapper.sampler:
            raise ValueError(
                "env is already a task-sampler wrapper with its own sampler; pass either the wrapper or `sampler=`, not both."
            )
        return env

    def _setup_model(self) -> None:
        if not hasattr(self, "sampler"):
            raise ValueError("This file holds no task sampler state: it was not saved by sb3_meta's MAML.")
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(self.observation_space, self.action_space, **self.policy_kwargs)  # type: ignore[assignment]
        self.policy = self.policy.to(self.device)
        self.rng = TorchRNG(self.seed)
        if self.sampler.rng is None:
            self.sampler.seed(self.seed)
        self._bind_env()

    def _bind_env(self) -> None:
        """Connect the sampler and the vectorised collection env to ``self.env``."""
        self._task_wrapper: TaskSamplerWrapper | None = None
        self._vec_env: TaskVecEnv | None = None
        if self.env is None:
            return
        wrapper = find_task_sampler_wrapper(self.env.envs[0])  # type: ignore[attr-defined]
        if wrapper is None:
            raise ValueError("The env has no task-sampler wrapper; create the model with MAML(...) or MAML.load(...).")
        wrapper.set_sampler(self.sampler)
        self._task_wrapper = wrapper
        self._vec_env = self.make_collection_env(wrapper.env)

    def make_collection_env(self, env: gym.Env) -> TaskVecEnv:
        """:return: the vectorised env that collects ``env``'s episodes, built with this model's sampling options."""
        return make_task_vec_env(
            env, n_workers=self.n_workers, vec_env_cls=self.vec_env_cls, vec_env_kwargs=self.vec_env_kwargs
        )

    def set_env(self, env: GymEnv | str, force_reset: bool = True) -> None:
        """Use a new task env (same spaces); the model's sampler keeps its state."""
        wrapper = self._wrap_task_env(env, None)
        super().set_env(wrapper, force_reset=force_reset)
        self._bind_env()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rng", "_task_wrapper", "_vec_env", "_iteration_start"]

    @property
    def num_iterations(self) -> int:
        """Completed meta-iterations over the model's whole training (saved with it, like ``num_timesteps``)."""
        return self._n_updates

    @property
    def max_timesteps_per_iteration(self) -> int:
        """Timesteps one meta-iteration collects at most (fewer when episodes end early): with
        :class:`~sb3_meta.common.callbacks.StopTrainingOnMaxIterations`, ``learn(n * max_timesteps_per_iteration,
        callback=StopTrainingOnMaxIterations(n))`` trains exactly ``n`` meta-iterations."""
        horizon = self._require_vec_env().horizon
        return self.meta_batch_size * self.fast_batch_size * horizon * (self.num_inner_steps + 1)

    @property
    def sampler_history(self) -> list[np.ndarray]:
        """The tasks the sampler proposed at each meta-iteration (samplers that record them, e.g. MetaADR)."""
        return list(getattr(self.sampler, "history", []))

    @property
    def sampler_torch_state(self) -> TaskSampler:
        """The sampler, under another name: SB3 drops from the pickled data the top-level attribute of every name
        in ``_get_torch_save_params``, so the sampler's networks are listed under this alias while the sampler
        itself (configuration, RNG, history) is pickled as ``sampler``."""
        return self.sampler

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        sampler_states = [f"sampler_torch_state.{name}" for name in self.sampler.torch_state_names()]
        return ["policy", "rng", *sampler_states], []

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """
        Save the model, sampler state included; a file path is written atomically (never half-written).

        Called from inside a meta-iteration (a callback's ``on_step``, as SB3's ``CheckpointCallback`` saves every
        ``save_freq`` vectorised steps), it stores the state at that iteration's start: the parameters, which change
        only at its end, and the random generators, sampler state and ``num_timesteps`` as they were then, so that
        ``load`` and ``learn`` redo the iteration and end exactly as an uninterrupted run.
        """
        start = getattr(self, "_iteration_start", None)
        if start is not None:
            now = (self.rng.state_dict(), self.sampler.sampling_state(), self.num_timesteps)
            self.rng.load_state_dict(start[0])
            self.sampler.restore_sampling_state(start[1])
            self.num_timesteps = start[2]
            try:
                self._iteration_start = None
                self.save(path, exclude=exclude, include=include)
            finally:
                self.rng.load_state_dict(now[0])
                self.sampler.restore_sampling_state(now[1])
                self.num_timesteps = now[2]
                self._iteration_start = start
            return
        if isinstance(path, io.BufferedIOBase):
            super().save(path, exclude=exclude, include=include)
            return
        target = pathlib.Path(path)
        if target.suffix == "":
            target = target.with_suffix(".zip")
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp.zip")
        try:
            super().save(temporary, exclude=exclude, include=include)
            os.replace(temporary, target)
        finally:
            temporary.unlink(missing_ok=True)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfMAML],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMAML:
        """
        Load a model saved by :meth:`save`; with ``env`` it can go on training exactly where it stopped.

        :raises ValueError: if the file is missing, corrupted, or not a MAML model
        """
        if (
            isinstance(path, (str, pathlib.Path))
            and not pathlib.Path(path).exists()
            and not pathlib.Path(f"{path}.zip").exists()
        ):
            raise ValueError(f"No saved model at {str(path)!r}.")
        if env is not None:
            env = cls._wrap_task_env(env, None)
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except ValueError as error:
            if str(error).startswith("Error: "):  # SB3's words for a file that is not a zip archive
                raise ValueError(f"{str(path)!r} is not a saved model (not a zip file written by MAML.save).") from None
            raise
        except Exception as error:
            raise ValueError(
                f"Could not load a MAML model from {str(path)!r}: the file is corrupted or foreign ({error!r})."
            ) from None
        if env is None:
            model._rebuild_saved_env()
        return model

    def _rebuild_saved_env(self) -> None:
        """Make the env again from its saved id and kwargs (``load`` without ``env=``), warning when it cannot."""
        env_id = getattr(self, "env_id", None)
        if env_id is None:
            warnings.warn(
                "The model was saved with an env that was not made from a registered id, so it has no env now: "
                "pass `env=` to MAML.load() or call model.set_env(env) to adapt or train.",
                stacklevel=3,
            )
            return
        if env_id not in gym.registry:
            warnings.warn(
                f"The model's env {env_id!r} is not registered (import the package that registers it first); the model "
                "has no env: pass `env=` to MAML.load() or call model.set_env(env) to adapt or train.",
                stacklevel=3,
            )
            return
        self.set_env(gym.make(env_id, **self.env_kwargs))

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        # SB3's ProgressBarCallback advances by `training_env.num_envs` (1 here) per call; ours by timesteps.
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, MetaProgressBarCallback()])
        callback.init_callback(self)
        return callback

    # -------------------------------------------------------------------------------------- inner loop maths

    def compute_advantages(self, batch: EpisodeBatch) -> th.Tensor:
        """
        Advantages of a batch: linear baseline refit per task, GAE, per-task standardisation.

        :return: ``[n_tasks, n_episodes, horizon]``
        """
        values = linear_baseline_values(batch.observations, batch.rewards, batch.masks, self.gamma)
        advantages = generalized_advantages(batch.rewards, values, batch.masks, self.gamma, self.gae_lambda)
        if self.normalize_advantage:
            advantages = normalize_advantages(advantages, batch.masks, n_batch_dims=1)
        return advantages

    def inner_losses(self, params: Params, batch: EpisodeBatch, advantages: th.Tensor) -> th.Tensor:
        """:return: ``[n_tasks]`` REINFORCE losses of task-batched ``params`` on their tasks' episodes."""
        mean, log_std = self.policy.distribution_params(params, batch.observations, batched=True)
        return reinforce_loss(gaussian_log_prob(mean, log_std, batch.actions), advantages, batch.masks)

    def inner_update(self, params: Params, batch: EpisodeBatch, advantages: th.Tensor, create_graph: bool) -> Params:
        """
        One inner step per task, ``theta'_i = theta_i - fast_lr * grad L_i(theta_i)`` (Eq. 1 of Finn et al., 2017).

        :param params: task-batched parameters (requiring grad)
        :param create_graph: keep the graph of the gradient, for second-order meta-gradients
        :return: the adapted task-batched parameters
        """
        losses = self.inner_losses(params, batch, advantages)
        grads = th.autograd.grad(losses.sum(), list(params.values()), create_graph=create_graph)
        return {name: p - self.fast_lr * g for (name, p), g in zip(params.items(), grads)}

    def _adapt_on(self, params: Params, inner_data: list[InnerStep], create_graph: bool) -> Params:
        """Chain the inner steps of ``inner_data`` from task-batched ``params`` (the line search's candidates)."""
        for step in inner_data:
            params = self.inner_update(params, step.batch, step.advantages, create_graph=create_graph)
        return params

    def _policy_fn(self, params: Params | None):
        if params is None:
            return lambda obs: self.policy(obs)
        return lambda obs: self.policy.distribution_params(params, obs, batched=True)

    def adapt_to_tasks(
        self,
        tasks: np.ndarray,
        n_episodes: int,
        num_steps: int,
        vec_env: TaskVecEnv | None = None,
        rng: TorchRNG | None = None,
        on_step: StepCallback | None = None,
    ) -> tuple[list[InnerStep], Params] | None:
        """
        Collect episodes and take ``num_steps`` inner steps for each task, in one batched pass over tasks.

        :param tasks: ``[n_tasks, *task_shape]``
        :param n_episodes: episodes per task and inner step
        :param num_steps: inner steps
        :param vec_env: env to collect with (default: the model's)
        :param rng: random generator (default: the model's)
        :param on_step: collection callback (see :func:`collect_episodes`); its step locals also hold
            ``phase="pre_adaptation"`` and ``inner_step``
        :return: each step's episodes and advantages, and the adapted task-batched parameters (detached);
            ``None`` if ``on_step`` stopped the collection
        """
        vec_env = vec_env or self._require_vec_env()
        rng = rng or self.rng
        params = _repeat_over_tasks(self.policy.meta_parameters(), len(tasks))
        inner_data: list[InnerStep] = []
        for step in range(num_steps):
            batch = collect_episodes(
                vec_env,
                self._policy_fn(params if step > 0 else None),
                tasks,
                n_episodes,
                rng.generator,
                self.device,
                seed=rng.integers(),
                on_step=None if on_step is None else _with_locals(on_step, phase="pre_adaptation", inner_step=step),
            )
            if batch is None:
                return None
            start = time.perf_counter()
            advantages = self.compute_advantages(batch)
            inner_data.append(InnerStep(batch, advantages, {k: v.detach() for k, v in params.items()}))
            adapted = self.inner_update(params, batch, advantages, create_graph=False)
            params = {k: v.detach().requires_grad_(True) for k, v in adapted.items()}
            self._adaptation_time += time.perf_counter() - start
        return inner_data, {k: v.detach() for k, v in params.items()}

    def _require_vec_env(self) -> TaskVecEnv:
        if self._vec_env is None:
            raise ValueError("This model has no env: pass `env=` to MAML.load() or call model.set_env(env).")
        return self._vec_env

    def adapt(self, task: Any, n_episodes: int | None = None, num_steps: int | None = None) -> MetaPolicy:
        """
        Adapt the meta-policy to one task with the inner loop.

        :param task: the task (any finite task of the env's task shape, also outside the training box)
        :param n_episodes: episodes per inner step (default ``fast_batch_size``)
        :param num_steps: inner steps (default ``num_inner_steps``; 0 returns a copy of the meta-policy)
        :return: a new policy with the adapted parameters, usable with ``predict`` and SB3's ``evaluate_policy``
            on an env whose task is set to ``task``
        """
        vec_env = self._require_vec_env()
        task_array = check_task(task, vec_env.task_space)
        n_episodes = self.fast_batch_size if n_episodes is None else n_episodes
        num_steps = self.num_inner_steps if num_steps is None else num_steps
        if n_episodes < 1 or num_steps < 0:
            raise ValueError(f"adapt needs n_episodes >= 1 and num_steps >= 0, got {n_episodes} and {num_steps}.")
        adapted_policy = copy.deepcopy(self.policy)
        if num_steps > 0:
            result = self.adapt_to_tasks(task_array[None], n_episodes, num_steps)
            assert result is not None
            _, params = result
            adapted_policy.load_state_dict({k: v[0] for k, v in params.items()})
        adapted_policy.set_training_mode(False)
        return adapted_policy

    # ------------------------------------------------------------------------------------------- training

    def learn(
        self: SelfMAML,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MAML",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAML:
        """
        Meta-train until ``total_timesteps`` environment steps (pre- and post-adaptation) have been collected.

        Episodes that end early make meta-iterations shorter than :attr:`max_timesteps_per_iteration`, so to train
        exactly ``n`` meta-iterations use ``learn(n * model.max_timesteps_per_iteration,
        callback=StopTrainingOnMaxIterations(n))``. A callback may stop at any step: the interrupted iteration is
        rolled back, so training resumed later goes on exactly as if never stopped.

        :param total_timesteps: environment steps to train for (one meta-iteration collects
            ``meta_batch_size * fast_batch_size * horizon * (num_inner_steps + 1)`` at most)
        :param callback: SB3 callback(s), called at every vectorised env step
        :param log_interval: meta-iterations between logger dumps
        :param tb_log_name: tensorboard run name
        :param reset_num_timesteps: reset the timestep counter (False continues a previous ``learn``)
        :param progress_bar: show a progress bar (tqdm + rich)
        :return: the trained model
        """
        self._require_vec_env()
        iteration = 0
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        try:
            while self.num_timesteps < total_timesteps:
                if not self._meta_iteration(callback):
                    break
                iteration += 1
                self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
                if log_interval is not None and iteration % log_interval == 0:
                    self._dump_logs(iteration)
        finally:
            # Worker processes of a parallel collection env must not outlive learn (they restart on demand).
            self._require_vec_env().close()
        callback.on_training_end()
        return self

    def _meta_iteration(self, callback: BaseCallback) -> bool:
        """
        Sample tasks, adapt, collect post-adaptation episodes, update the curriculum, take the TRPO step.

        :return: ``False`` if a callback stopped training; the cancelled iteration then leaves no trace in the random
            generators or the sampler, so that training resumed later goes on exactly as if never stopped
        """
        assert self._task_wrapper is not None
        rng_state, sampler_state = self.rng.state_dict(), self.sampler.sampling_state()
        # What a save from inside this iteration stores (see save): the state it started from.
        self._iteration_start = (rng_state, sampler_state, self.num_timesteps)
        try:
            return self._run_meta_iteration(callback, rng_state, sampler_state)
        finally:
            self._iteration_start = None

    def _run_meta_iteration(self, callback: BaseCallback, rng_state: dict[str, Any], sampler_state: Any) -> bool:
        assert self._task_wrapper is not None
        callback.on_rollout_start()
        tasks = self._task_wrapper.sample_tasks(self.meta_batch_size)
        meta_locals: dict[str, Any] = {
            "tasks": tasks,
            "env_tasks": np.repeat(tasks, self.fast_batch_size, axis=0),
            "meta_iteration": self._n_updates,
        }

        def on_step(step_locals: dict[str, Any]) -> bool:
            self.num_timesteps += step_locals["n_transitions"]
            callback.update_locals({**step_locals, **meta_locals})
            return callback.on_step()

        def cancel() -> bool:
            self.rng.load_state_dict(rng_state)
            self.sampler.restore_sampling_state(sampler_state)
            return False

        self._adaptation_time = 0.0
        start = time.perf_counter()
        result = self.adapt_to_tasks(tasks, self.fast_batch_size, self.num_inner_steps, on_step=on_step)
        if result is None:
            return cancel()
        inner_data, adapted = result
        post = collect_episodes(
            self._require_vec_env(),
            self._policy_fn(adapted),
            tasks,
            self.fast_batch_size,
            self.rng.generator,
            self.device,
            seed=self.rng.integers(),
            on_step=_with_locals(on_step, phase="post_adaptation", inner_step=None),
        )
        if post is None:
            return cancel()
        post_advantages = self.compute_advantages(post)
        callback.update_locals(locals())
        callback.on_rollout_end()
        sampling_and_adaptation = time.perf_counter() - start
        start = time.perf_counter()
        # With no inner step (joint training) the policy before adaptation is the one that collected the post batch.
        pre = inner_data[0].batch if inner_data else post
        curriculum_stats = self._task_wrapper.update(tasks, pre, post)
        curriculum_time = time.perf_counter() - start
        start = time.perf_counter()
        train_stats = self._trpo_step(inner_data, adapted, post, post_advantages)
        self.last_timings = {
            "sampling": sampling_and_adaptation - self._adaptation_time,
            "adaptation": self._adaptation_time,
            "curriculum": curriculum_time,
            "trpo_step": time.perf_counter() - start,
        }
        self._n_updates += 1
        self.logger.record("rollout/pre_adaptation_return", pre.episode_returns().mean().item())
        self.logger.record("rollout/post_adaptation_return", post.episode_returns().mean().item())
        for key, value in {**train_stats, **curriculum_stats}.items():
            self.logger.record(key, value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("time/torch_threads", th.get_num_threads())
        for phase, seconds in self.last_timings.items():
            self.logger.record(f"time/{phase}_s", seconds)
        return True

    def _trpo_step(
        self, inner_data: list[InnerStep], adapted: Params, post: EpisodeBatch, post_advantages: th.Tensor
    ) -> dict[str, float]:
        """The outer TRPO step on the post-adaptation surrogate; updates the meta-parameters in place."""
        theta = self.policy.meta_parameters()
        leaves = {k: v.detach().requires_grad_(True) for k, v in adapted.items()}
        mean, log_std = self.policy.distribution_params(leaves, post.observations, batched=True)
        # The same kernels with or without autograd: the old policy is this forward pass, detached.
        old_mean, old_log_std = mean.detach(), log_std.detach()
        with th.no_grad():
            old_log_probs = gaussian_log_prob(old_mean, old_log_std, post.actions)
        loss = surrogate_loss(
            gaussian_log_prob(mean, log_std, post.actions), old_log_probs, post_advantages, post.masks
        ).mean()
        # Meta-gradient by the chain rule through the inner steps: J^T times the gradient at the adapted parameters.
        adapted_grads = dict(zip(leaves, th.autograd.grad(loss, list(leaves.values()))))
        jacobians = self._inner_jacobian_products(inner_data)
        meta_grads = jacobians[1](adapted_grads)
        gradient = flatten_params([meta_grads[name].sum(dim=0) for name in theta])
        hessian_vector_product = self._make_hessian_vector_product(inner_data, adapted, post, jacobians)

        # Started at zero as in the reference (sb3-contrib's solver starts from noise): the step depends on the data only.
        direction = conjugate_gradient(hessian_vector_product, -gradient, max_iter=self.cg_max_steps)
        # CG's iterate satisfies d^T H d = d^T b (Galerkin condition), saving one Hessian-vector product.
        curvature = float(th.dot(direction, -gradient))
        old_loss = float(loss.detach())
        if not (np.isfinite(curvature) and curvature > 0):
            return {
                "train/surrogate_loss": old_loss,
                "train/kl": 0.0,
                "train/surrogate_improvement": 0.0,
                "train/line_search_steps": 0,
                "train/is_line_search_success": 0.0,
            }
        full_step = np.sqrt(2 * self.target_kl / curvature) * direction
        theta_flat = flatten_params([p.detach() for p in theta.values()])

        def evaluate(fraction: float) -> tuple[float, float]:
            candidate = unflatten_params(theta_flat + fraction * full_step, theta)
            new_adapted = self._adapt_on(_repeat_over_tasks(candidate, post.n_tasks), inner_data, create_graph=False)
            with th.no_grad():
                new_mean, new_log_std = self.policy.distribution_params(new_adapted, post.observations, batched=True)
                new_log_probs = gaussian_log_prob(new_mean, new_log_std, post.actions)
                new_loss = surrogate_loss(new_log_probs, old_log_probs, post_advantages, post.masks).mean()
                kl = episode_mean(gaussian_kl(new_mean, new_log_std, old_mean, old_log_std), post.masks).mean()
            return float(new_loss), float(kl)

        result = backtracking_line_search(
            evaluate, old_loss, self.target_kl, self.line_search_shrinking_factor, self.line_search_max_iter
        )
        if result.accepted:
            with th.no_grad():
                for param, value in zip(
                    theta.values(), unflatten_params(theta_flat + result.step_fraction * full_step, theta).values()
                ):
                    param.copy_(value)
        return {
            "train/surrogate_loss": old_loss,
            "train/kl": result.kl,
            "train/surrogate_improvement": old_loss - result.loss,
            "train/line_search_steps": result.n_steps,
            "train/is_line_search_success": float(result.accepted),
            "train/step_size": float(result.step_fraction * full_step.norm()),
        }

    def _inner_hessian_product(self, step: InnerStep) -> Callable[[Params], Params]:
        """``v -> S v``, the Hessian of each task's inner loss at the step's starting parameters."""
        batch = step.batch
        plan = self.policy.curvature_plan()
        if plan is not None:
            return mlp_inner_loss_hessian_product(
                plan,
                "log_std",
                step.params,
                batch.observations.flatten(1, 2).flatten(2).to(step.params["log_std"].dtype),
                batch.actions.flatten(1, 2),
                reinforce_weights(step.advantages, batch.masks).flatten(1),
            )
        return hessian_vector_product(lambda p: self.inner_losses(p, batch, step.advantages), step.params)

    def _fisher_product(self, adapted: Params, post: EpisodeBatch) -> Callable[[Params], Params]:
        """``u -> F u``, the Fisher matrix of the mean KL of the adapted policies on the post-adaptation episodes."""
        weights = post.masks / (post.lengths.clamp(min=1.0).unsqueeze(-1) * post.n_episodes * post.n_tasks)
        plan = self.policy.curvature_plan()
        if plan is not None:
            observations = post.observations.flatten(1, 2).flatten(2).to(adapted["log_std"].dtype)
            return mlp_fisher_product(plan, "log_std", adapted, observations, weights.flatten(1))
        return gaussian_fisher_product(
            lambda p: self.policy.distribution_params(p, post.observations, batched=True), adapted, weights
        )

    def _inner_jacobian_products(
        self, inner_data: list[InnerStep]
    ) -> tuple[Callable[[Params], Params], Callable[[Params], Params]]:
        """
        :return: ``v -> J v`` and ``w -> J^T w`` for the Jacobian of the inner updates,
            ``J = J_K ... J_1`` with the symmetric ``J_k = I - fast_lr * S_k`` (identity when ``first_order``)
        """
        if self.first_order:
            return (lambda v: v), (lambda w: w)
        hessians = [self._inner_hessian_product(step) for step in inner_data]

        def apply(vector: Params, order: list[Callable[[Params], Params]]) -> Params:
            for hessian in order:
                curvature = hessian(vector)
                vector = {k: v - self.fast_lr * curvature[k] for k, v in vector.items()}
            return vector

        return (lambda v: apply(v, hessians)), (lambda w: apply(w, hessians[::-1]))

    def _make_hessian_vector_product(
        self,
        inner_data: list[InnerStep],
        adapted: Params,
        post: EpisodeBatch,
        jacobians: tuple[Callable[[Params], Params], Callable[[Params], Params]] | None = None,
    ) -> Callable[[th.Tensor], th.Tensor]:
        """
        ``v -> H v + cg_damping v`` with ``H = mean_i J_i^T F_i J_i``, the exact Hessian of the mean KL between old
        and new adapted policies at the current parameters: ``F_i`` is the Fisher matrix of task ``i``'s adapted
        policy on its post-adaptation episodes and ``J_i`` the Jacobian of its inner updates.

        :param jacobians: the products of :meth:`_inner_jacobian_products`, if already built
        """
        fisher = self._fisher_product(adapted, post)
        jacobian, jacobian_transpose = jacobians or self._inner_jacobian_products(inner_data)
        shapes = {k: v[0] for k, v in adapted.items()}

        def product(vector: th.Tensor) -> th.Tensor:
            tangent = {k: t.expand_as(adapted[k]).contiguous() for k, t in unflatten_params(vector, shapes).items()}
            out = jacobian_transpose(fisher(jacobian(tangent)))
            return flatten_params([out[name].sum(dim=0) for name in shapes]) + self.cg_damping * vector

        return product

    def _dump_logs(self, iteration: int) -> None:
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        self.logger.record("time/iterations", iteration, exclude="tensorboard")
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)
