"""The Stable-Baselines3 plumbing of a meta-RL algorithm: the task env and the sampler of its training tasks, the
vectorised collection env, save/load with the sampler's state, callbacks, the logger, and the ``learn`` loop over
meta-iterations that a callback may stop and roll back."""

from __future__ import annotations

import inspect
import io
import json
import pathlib
import sys
import time
import warnings
from abc import abstractmethod
from collections.abc import Callable, Iterable
from typing import Any, ClassVar, Literal, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_meta.common.callback_locals import IterationLocals, RolloutEndLocals
from sb3_meta.common.callbacks import MetaProgressBarCallback
from sb3_meta.common.episodes import EpisodeBatch, StepCallback, collect_episodes
from sb3_meta.common.random import TorchRNG
from sb3_meta.common.threads import AdaptiveThreads, check_threads, has_adaptive_threads
from sb3_meta.common.type_aliases import Params
from sb3_meta.envs.task_space import get_task_env, make_env
from sb3_meta.envs.vec_env_choice import make_task_vec_env
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.maml.policies import MetaPolicy
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.uniform import Uniform
from sb3_meta.samplers.wrappers import find_task_sampler_wrapper, strip_inert_wrappers
from sb3_meta.utils.checks import is_integer
from sb3_meta.utils.deprecation import RenamedAttribute, rename_keys
from sb3_meta.utils.files import atomic_path

SelfMetaAlgorithm = TypeVar("SelfMetaAlgorithm", bound="MetaAlgorithm")


class MetaAlgorithm(BaseAlgorithm):
    """
    The base of meta-RL algorithms that train a :class:`MetaPolicy` on tasks drawn by a :class:`TaskSampler`;
    subclasses implement :meth:`_run_meta_iteration` and :attr:`max_timesteps_per_iteration`.

    :param policy: the policy (an alias from ``policy_aliases`` or a :class:`MetaPolicy` subclass)
    :param env: a task env (id string, instance, or a :class:`~sb3_meta.samplers.wrappers.TaskSamplerWrapper`
        around one, which hands over its sampler)
    :param sampler: the training-task sampler; ``None`` means ``Uniform()`` over the env's ``task_space``
        (or the sampler of ``env`` when ``env`` is a task-sampler wrapper)
    :param learning_rate: SB3's learning rate (the inner-loop rate of MAML)
    :param n_workers: cores that step the sub-envs (``None``: what is fastest for the env)
    :param vec_env_cls: the :class:`TaskVecEnv` class to collect with (``None``: chosen from ``n_workers`` and the env)
    :param vec_env_kwargs: extra arguments of ``vec_env_cls``
    :param threads: torch threads while ``learn`` runs: ``"auto"`` (the default) sets them before each
        meta-iteration to the cores other processes left free, up to torch's count when ``learn`` starts
        (:class:`~sb3_meta.common.threads.AdaptiveThreads`: on a busy machine this avoids threads that wait for each
        other); an integer fixes them (bitwise-reproducible runs need a fixed count); ``None`` leaves torch's setting
        alone. ``learn`` restores torch's count when it returns.
    :param policy_kwargs: extra arguments of the policy
    :param tensorboard_log: tensorboard log folder (None: no tensorboard)
    :param verbose: 0 none, 1 training information, 2 debug
    :param seed: seed of the policy initialisation, the sampler, action noise and env resets
    :param device: torch device
    """

    policy: MetaPolicy
    #: old name -> new name of the renamed attributes of a subclass, which a model saved before the rename has in its
    #: data under the old name
    _renamed_attributes: ClassVar[dict[str, str]] = {}

    def __init__(
        self,
        policy: str | type[MetaPolicy],
        env: GymEnv | str | None,
        sampler: TaskSampler | None,
        learning_rate: float,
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
        self._check_policy(policy)
        check_threads(threads)
        if sampler is not None and not isinstance(sampler, TaskSampler):
            raise ValueError(f"sampler must be a sb3_meta TaskSampler such as Uniform() or MetaADR(), got {sampler!r}.")
        if tensorboard_log is not None and sb3_logger.SummaryWriter is None:
            raise ValueError(
                f"tensorboard_log={tensorboard_log!r} needs tensorboard, which is not installed: "
                'pip install "sb3-meta[tensorboard]" (or pass tensorboard_log=None).'
            )
        name = type(self).__name__
        if env is None and _init_setup_model:
            raise ValueError(f"{name} needs a task env to build the model: pass an env id such as 'sb3_meta/Navigation2D-v0'.")
        task_env = self._check_task_env(env) if env is not None else None
        carried = find_task_sampler_wrapper(task_env)
        if carried is not None and sampler is not None and sampler is not carried.sampler:
            raise ValueError(
                "env is already a task-sampler wrapper with its own sampler; pass either the wrapper or `sampler=`, not both."
            )
        if sampler is not None and task_env is not None:
            sampler.check_unused(get_task_env(task_env).task_space)
        spec = task_env.spec if task_env is not None else None
        #: id and kwargs of the registered env, from which ``load`` rebuilds the env when none is given
        self.env_id: str | None = spec.id if spec is not None else None
        self.env_kwargs: dict[str, Any] = dict(spec.kwargs) if spec is not None else {}
        if spec is not None and spec.max_episode_steps is not None:
            self.env_kwargs["max_episode_steps"] = spec.max_episode_steps  # gym.make's TimeLimit, not in spec.kwargs
        super().__init__(
            policy=policy,
            env=task_env,  # type: ignore[arg-type]
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=False,
            seed=seed,
            supported_action_spaces=(spaces.Box,),
        )
        #: the training-task sampler (the one place it lives: a task-sampler wrapper only hands it over)
        self.sampler: TaskSampler = carried.sampler if carried is not None else (sampler or Uniform())
        self.n_workers = n_workers
        self.vec_env_cls = vec_env_cls
        self.vec_env_kwargs = dict(vec_env_kwargs or {})
        self.threads = threads
        self._n_updates = 0
        #: wall-clock seconds of the last meta-iteration's phases (``sampling``, ``adaptation``, ``post_advantages``,
        #: ``curriculum``, ``trpo_step``; logged as ``time/<phase>_s``)
        self.last_timings: dict[str, float] = {}
        self._iteration_start: tuple[dict[str, Any], Any, int] | None = None

    # ----------------------------------------------------------------------------------------------- set-up

    def _check_policy(self, policy: Any) -> None:
        if isinstance(policy, str):
            if policy not in self.policy_aliases:
                raise ValueError(
                    f"Unknown policy {policy!r}: {type(self).__name__} supports {sorted(self.policy_aliases)} "
                    "or a MetaPolicy subclass."
                )
        elif not (isinstance(policy, type) and issubclass(policy, MetaPolicy)):
            raise ValueError(
                f"{type(self).__name__} needs 'MlpPolicy' or a sb3_meta MetaPolicy subclass, got {policy!r}; "
                "is this a model saved by another algorithm?"
            )

    @staticmethod
    def _check_task_env(env: GymEnv | str) -> gym.Env:
        """:return: ``env`` as one validated gymnasium task env (made from its id, taken out of a 1-env DummyVecEnv)."""
        env = make_env(env)
        if isinstance(env, VecEnv):
            if not isinstance(env, DummyVecEnv) or env.num_envs != 1:
                raise ValueError("sb3-meta vectorises task envs itself: pass one gymnasium env, not a VecEnv.")
            env = env.envs[0]
        get_task_env(env)
        if not isinstance(env.action_space, spaces.Box):
            raise ValueError(f"sb3-meta needs a continuous (Box) action space, got {env.action_space!r}.")
        return env

    def _setup_model(self) -> None:
        for old, new in self._renamed_attributes.items():
            # SB3's load puts a saved model's data in __dict__: the file of a model saved before a rename is the
            # user's data, so it loads as it is, without a warning.
            if old in self.__dict__:
                self.__dict__[new] = self.__dict__.pop(old)
        if not hasattr(self, "sampler"):
            raise ValueError("This file holds no task sampler state: it was not saved by sb3_meta's MAML.")
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self._make_policy().to(self.device)
        self.rng = TorchRNG(self.seed)
        self._bind_env()  # binds the sampler to the env's task space, which a sampler needs before its seed
        if self.sampler.rng is None:
            self.sampler.seed(self.seed)

    def _make_policy(self) -> Any:
        """:return: a new meta-policy of the model's class and arguments (the parameters are the seeded initial ones)"""
        return self.policy_class(self.observation_space, self.action_space, **self.policy_kwargs)  # type: ignore[call-arg]

    def _bind_env(self) -> None:
        """Bind the sampler to the env's task space and build the vectorised collection env."""
        self._vec_env: TaskVecEnv | None = None
        if self.env is None:
            return
        task_env = strip_inert_wrappers(self.env.envs[0])  # type: ignore[attr-defined]
        self.sampler.bind(get_task_env(task_env).task_space)
        self._vec_env = self.make_collection_env(task_env)

    def make_collection_env(self, env: gym.Env) -> TaskVecEnv:
        """:return: the vectorised env that collects ``env``'s episodes, built with this model's sampling options."""
        return make_task_vec_env(
            env, n_workers=self.n_workers, vec_env_cls=self.vec_env_cls, vec_env_kwargs=self.vec_env_kwargs
        )

    def set_env(self, env: GymEnv | str, force_reset: bool = True) -> None:
        """Use a new task env (same spaces); the model's sampler keeps its state (a sampler the env carries is not used)."""
        super().set_env(self._check_task_env(env), force_reset=force_reset)
        self._bind_env()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rng", "_vec_env", "_iteration_start"]

    @property
    def n_iterations(self) -> int:
        """Completed meta-iterations over the model's whole training (saved with it, like ``num_timesteps``)."""
        return self._n_updates

    #: deprecated alias of :attr:`n_iterations`
    num_iterations = RenamedAttribute[int]("n_iterations", settable=False)

    @property
    @abstractmethod
    def max_timesteps_per_iteration(self) -> int:
        """Timesteps one meta-iteration collects at most."""

    @abstractmethod
    def adapt_to_tasks(
        self,
        tasks: np.ndarray,
        n_episodes: int,
        n_steps: int,
        vec_env: TaskVecEnv | None = None,
        rng: TorchRNG | None = None,
        on_step: Any = None,
    ) -> tuple[list[Any], Any] | None:
        """
        Collect each task's episodes with the meta-parameters and adapt to every task, in one batched pass where the
        algorithm can (what evaluation and callbacks call).

        :param tasks: ``[n_tasks, *task_shape]``
        :param n_episodes: episodes per task collected with the meta-parameters (the first step's data)
        :param n_steps: adaptation steps (MAML: inner gradient steps; Reptile: the inner algorithm's updates)
        :param vec_env: env to collect with (default: the model's)
        :param rng: random generator (default: the model's)
        :param on_step: collection callback (see :func:`~sb3_meta.common.episodes.collect_episodes`)
        :return: the adaptation's steps, the first of which has the meta-parameters' episodes as ``batch``, and the
            adapted parameters (for :meth:`policy_fn`); ``None`` if ``on_step`` stopped the collection
        """

    @property
    def collection_env(self) -> TaskVecEnv:
        """
        The vectorised env that collects the model's episodes.

        :raises ValueError: if the model has no env (loaded without ``env=`` from a model whose env cannot be rebuilt)
        """
        if self._vec_env is None:
            raise ValueError("This model has no env: pass `env=` to MAML.load() or call model.set_env(env).")
        return self._vec_env

    def policy_fn(self, params: Params | None = None) -> Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]]:
        """
        :param params: task-batched parameters (``None``: the meta-policy's own, shared by every task)
        :return: the function from observations to ``(mean, log_std)`` that :func:`collect_episodes` samples with
        """
        if params is None:
            return lambda obs: self.policy(obs)
        return lambda obs: self.policy.distribution_params(params, obs, batched=True)

    def collect_phase(
        self,
        tasks: np.ndarray,
        params: Any,
        n_episodes: int,
        on_step: StepCallback | None,
        phase: str,
        inner_step: int | None,
        vec_env: TaskVecEnv | None = None,
        rng: TorchRNG | None = None,
    ) -> EpisodeBatch | None:
        """
        Collect ``n_episodes`` episodes per task with the policies of ``params`` (see :meth:`policy_fn`).

        :param phase: ``"pre_adaptation"`` or ``"post_adaptation"``, added with ``inner_step`` to every step's locals
            that ``on_step`` gets (see :class:`~sb3_meta.common.callback_locals.StepLocals`)
        :param vec_env: env to collect with (default: the model's)
        :param rng: random generator of the actions and the collection's seed (default: the model's)
        :return: the episodes, ``None`` if ``on_step`` stopped the collection
        """
        rng = rng or self.rng
        return collect_episodes(
            vec_env or self.collection_env,
            self.policy_fn(params),
            tasks,
            n_episodes,
            rng.generator,
            self.device,
            seed=rng.integers(),
            on_step=None if on_step is None else _with_phase(on_step, phase, inner_step),
        )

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
        with atomic_path(target) as temporary:
            super().save(temporary, exclude=exclude, include=include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfMetaAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMetaAlgorithm:
        """
        Load a model saved by :meth:`save`; with ``env`` it can go on training exactly where it stopped.

        :raises ValueError: if the file is missing, corrupted, or not a MAML model
        """
        if not isinstance(path, (str, pathlib.Path, io.IOBase)):
            raise ValueError(f"{cls.__name__}.load() needs a file path or an open binary file, got {path!r}.")
        if (
            isinstance(path, (str, pathlib.Path))
            and not pathlib.Path(path).exists()
            and not pathlib.Path(f"{path}.zip").exists()
        ):
            raise ValueError(f"No saved model at {str(path)!r}.")
        if env is not None:
            env = cls._check_task_env(env)
        kwargs = rename_keys(kwargs, cls._renamed_attributes, f"{cls.__name__}.load()")
        cls._check_overrides({**kwargs, "device": device})
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except json.JSONDecodeError as error:  # a zip archive whose data member is not SB3's JSON
            raise ValueError(f"Could not load a MAML model from {str(path)!r}: the file is corrupted ({error}).") from None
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

    @classmethod
    def _check_overrides(cls, overrides: dict[str, Any]) -> None:
        """Check the attributes ``load(path, **overrides)`` sets: SB3 would set any name, unchecked."""
        known = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env", "_init_setup_model"}
        if set(overrides) - known:
            raise ValueError(
                f"{cls.__name__}.load() got unknown keyword arguments {sorted(set(overrides) - known)}: it overrides "
                f"only the constructor's arguments ({', '.join(sorted(known))})."
            )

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

    # ------------------------------------------------------------------------------------------- training

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        """
        SB3's, with a default logger that makes no folder when it writes no file (no ``tensorboard_log``): SB3's
        ``configure`` makes an empty ``<tempdir>/SB3-<date>`` folder for every ``learn`` that logs to stdout or nowhere.
        """
        if self._custom_logger or self.tensorboard_log is not None:
            return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        # The logger of SB3's configure_logger for these settings, less the folder; still replaced at the next learn.
        self._logger = sb3_logger.Logger(None, [sb3_logger.HumanOutputFormat(sys.stdout)] if self.verbose >= 1 else [])
        self._custom_logger = True
        try:
            return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        finally:
            self._custom_logger = False

    def learn(
        self: SelfMetaAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMetaAlgorithm:
        """
        Meta-train until ``total_timesteps`` environment steps (pre- and post-adaptation) have been collected.

        Episodes that end early make meta-iterations shorter than :attr:`max_timesteps_per_iteration`, so to train
        exactly ``n`` meta-iterations use ``learn(n * model.max_timesteps_per_iteration,
        callback=StopTrainingOnMaxIterations(n))``. A callback may stop at any step: the interrupted iteration is
        rolled back, so training resumed later goes on exactly as if never stopped.

        :param total_timesteps: environment steps to train for (one meta-iteration collects
            :attr:`max_timesteps_per_iteration` at most)
        :param callback: SB3 callback(s), called at every vectorised env step
        :param log_interval: meta-iterations between logger dumps
        :param tb_log_name: tensorboard run name
        :param reset_num_timesteps: reset the timestep counter (False continues a previous ``learn``)
        :param progress_bar: show a progress bar (tqdm + rich)
        :return: the trained model
        """
        _ = self.collection_env  # fail before set-up, with the message that says what to do, if there is no env
        if not is_integer(total_timesteps) or not (log_interval is None or (is_integer(log_interval) and log_interval >= 1)):
            raise ValueError(f"learn needs integers total_timesteps, log_interval >= 1: {total_timesteps!r} {log_interval!r}")
        check_threads(self.threads)
        threads_before = th.get_num_threads()
        if self.threads == "auto" and threads_before > 1 and not has_adaptive_threads(callback):
            given = [] if callback is None else callback if isinstance(callback, list) else [callback]
            callback = [c if isinstance(c, BaseCallback) else ConvertCallback(c) for c in given]
            callback.append(AdaptiveThreads(max_threads=threads_before))
        elif is_integer(self.threads) and self.threads != threads_before:
            th.set_num_threads(self.threads)
        try:
            return self._learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
        finally:
            if th.get_num_threads() != threads_before:
                th.set_num_threads(threads_before)

    def _learn(
        self: SelfMetaAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback,
        log_interval: int,
        tb_log_name: str,
        reset_num_timesteps: bool,
        progress_bar: bool,
    ) -> SelfMetaAlgorithm:
        iteration = 0
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start({"total_timesteps": total_timesteps}, globals())  # documented keys only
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
            self.collection_env.close()
        callback.on_training_end()
        return self

    def _meta_iteration(self, callback: BaseCallback) -> bool:
        """
        One meta-iteration (:meth:`_run_meta_iteration`), rolled back if a callback stops it.

        :return: ``False`` if a callback stopped training; the cancelled iteration then leaves no trace in the random
            generators or the sampler, so that training resumed later goes on exactly as if never stopped
        """
        rng_state, sampler_state = self.rng.state_dict(), self.sampler.sampling_state()
        # What a save from inside this iteration stores (see save): the state it started from.
        self._iteration_start = (rng_state, sampler_state, self.num_timesteps)
        start_timesteps = self.num_timesteps
        try:
            completed = self._run_meta_iteration(callback, rng_state, sampler_state)
        finally:
            self._iteration_start = None
        if not completed:
            self.num_timesteps = start_timesteps  # nor in the step counter: a resumed run counts the steps again
        return completed

    @abstractmethod
    def _run_meta_iteration(self, callback: BaseCallback, rng_state: dict[str, Any], sampler_state: Any) -> bool:
        """
        :param rng_state: the random generators' state at the iteration's start
        :param sampler_state: the sampler's sampling state at the iteration's start
        :return: ``False`` if a callback stopped the iteration (after restoring both states), ``True`` once done
        """

    def _start_iteration(
        self, callback: BaseCallback, n_episodes: int
    ) -> tuple[np.ndarray, IterationLocals, Callable[[dict[str, Any]], bool]]:
        """
        Begin a meta-iteration: the callbacks' rollout start, then the sampler's tasks.

        :param n_episodes: episodes per task of the iteration's batched collections
        :return: the tasks, the iteration's callback locals, and the collections' step callback (it counts
            ``num_timesteps`` and calls the callbacks with the documented step locals)
        """
        callback.on_rollout_start()
        tasks = self.sampler.sample_tasks(self.meta_batch_size)  # type: ignore[attr-defined]
        iteration = IterationLocals(
            tasks=tasks, env_tasks=np.repeat(tasks, n_episodes, axis=0), meta_iteration=self._n_updates
        )

        def on_step(step_locals: dict[str, Any]) -> bool:
            self.num_timesteps += step_locals["n_transitions"]
            callback.update_locals({**step_locals, **iteration})
            return callback.on_step()

        return tasks, iteration, on_step

    def _cancel_iteration(self, rng_state: dict[str, Any], sampler_state: Any) -> bool:
        """Undo a stopped iteration's random numbers and sampler proposals; :return: ``False`` (training stops)"""
        self.rng.load_state_dict(rng_state)
        self.sampler.restore_sampling_state(sampler_state)
        return False

    def _end_rollout(self, callback: BaseCallback, iteration: IterationLocals, **rollout: Any) -> None:
        """Hand the callbacks the iteration's episodes and adaptation (:class:`RolloutEndLocals`), then its rollout end."""
        callback.update_locals({**iteration, **RolloutEndLocals(**rollout)})
        callback.on_rollout_end()

    def _record_iteration(self, pre: EpisodeBatch, post: EpisodeBatch, stats: dict[str, float]) -> None:
        """Record the iteration's returns (and success rates, where the env reports ``info["success"]``), training and
        curriculum statistics and phase times in SB3's logger."""
        self.logger.record("rollout/pre_adaptation_return", pre.episode_returns().mean().item())
        self.logger.record("rollout/post_adaptation_return", post.episode_returns().mean().item())
        for phase, batch in (("pre", pre), ("post", post)):
            success_rate = batch.success_rate()
            if success_rate is not None:
                self.logger.record(f"rollout/{phase}_adaptation_success", success_rate)
        for key, value in stats.items():
            self.logger.record(key, value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("time/torch_threads", th.get_num_threads())
        for phase, seconds in self.last_timings.items():
            self.logger.record(f"time/{phase}_s", seconds)

    def _dump_logs(self, iteration: int) -> None:
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        self.logger.record("time/iterations", iteration, exclude="tensorboard")
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)


def _with_phase(on_step: StepCallback, phase: str, inner_step: int | None) -> StepCallback:
    """:return: ``on_step`` with the collection's phase and inner step added to every step's locals"""
    return lambda step_locals: on_step({**step_locals, "phase": phase, "inner_step": inner_step})
