"""What every MuJoCo task env shares: action clipping and scaling, the horizon, the task at reset, pickling, and
stepping many copies at once."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium import spaces

from sb3_meta.envs.task_space import TaskEnv
from sb3_meta.utils.checks import check_bool, check_choice, check_count, check_finite_number


class ActionScaling:
    """
    The map from policy actions to the env's action range: with ``scale`` ``s``, actions are clipped to
    ``[-s, s]`` and mapped affinely onto ``[low, high]`` (pytorch-maml-rl's ``normalization_scale``, 10 in
    all its MuJoCo configs: a policy of std 1 then acts with a tenth of the range); with ``scale=None`` they
    are only clipped to ``[low, high]``. Either way, MuJoCo and the control cost see the clipped action.

    :param env_space: the env's own action space (finite bounds)
    :param scale: ``s`` (``None``: no scaling)
    :param owner: the env taking ``action_scale``, named in the message of a bad one (``None``: none)
    """

    def __init__(self, env_space: spaces.Box, scale: float | None, owner: str | None = None) -> None:
        self.scale = None if scale is None else check_finite_number("action_scale", scale, above=0, owner=owner)
        self._low = env_space.low.astype(np.float64)
        self._high = env_space.high.astype(np.float64)
        if self.scale is None:
            self.space = env_space
        else:
            self._center = (self._high + self._low) / 2
            self._half_range = (self._high - self._low) / (2 * self.scale)
            self.space = spaces.Box(-self.scale, self.scale, shape=env_space.shape, dtype=np.float32)

    def __call__(self, action: Any) -> np.ndarray:
        """:return: the env-range action for a policy action"""
        action = np.asarray(action, dtype=np.float64)
        if self.scale is None:
            return np.clip(action, self._low, self._high)
        return self._center + np.clip(action, -self.scale, self.scale) * self._half_range


def _sequential_sum(values: np.ndarray) -> float:
    """:return: the sum of ``values`` added left to right, as a C loop adds them (numpy sums pairwise)"""
    total = 0.0
    for value in values:
        total += float(value)
    return total


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """
    Compile ``spec`` into the model MuJoCo's compiler makes of it, without the compiler attribute ``settotalmass``,
    which MuJoCo 4.2 deprecates with a warning printed at every compile (gymnasium's ``half_cheetah.xml`` sets it):
    the masses are scaled after compiling, by ``mj_setTotalmass`` and ``mj_setConst`` as the warning advises, and the
    mean mass and inertia statistics, which those two leave as compiled (the solver's tolerance scales with the mean
    inertia), are set as the compiler sets them. The model equals the compiler's, bit for bit.

    :param spec: the model specification (changed: its ``settotalmass`` is cleared)
    :return: the compiled model
    """
    total_mass = spec.compiler.settotalmass
    if total_mass <= 0:
        return spec.compile()
    spec.compiler.settotalmass = -1.0
    model = spec.compile()
    mujoco.mj_setTotalmass(model, total_mass)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    # As MuJoCo's set0 (engine_setconst.c) computes them, in its order of summation.
    if model.nbody > 1:
        model.stat.meanmass = _sequential_sum(model.body_mass[1:]) / (model.nbody - 1)
    if model.nv:
        model.stat.meaninertia = _sequential_sum(model.dof_M0) / model.nv
    return model


#: How the ``cfrc_ext`` contact forces of the reward and observation are computed (see :class:`BatchSteppedTaskEnv`)
CONTACT_FORCES_AT = ("in_step", "post_step")


class MujocoTaskEnv(TaskEnv):
    """
    Mixin of the task envs built on gymnasium's MuJoCo v5 envs (put it first in the bases), whose constructor is
    every MuJoCo family's: it builds the gymnasium env :attr:`GYMNASIUM_ENV`, then the task box, the horizon and the
    action scaling. A family sets the class attributes below, implements :meth:`_start_task` (cache what the reward
    needs from the task) and in ``step`` sends ``self._scale_action(action)`` to MuJoCo and ends with
    :meth:`_count_step`. The episode is truncated after ``max_episode_steps`` steps.

    The constructor arguments every MuJoCo family takes (a family documents only its own beyond these):

    :param task_low: lower bound of the training box (scalar or of the task's shape; ``None``: the family's
        :attr:`DEFAULT_TASK_LOW`)
    :param task_high: upper bound of the training box (``None``: :attr:`DEFAULT_TASK_HIGH`)
    :param max_episode_steps: horizon
    :param action_scale: policy actions are clipped to ``[-s, s]`` and mapped onto the env's range (the reference
        uses 10; ``None``: actions are only clipped to the env's range), see :class:`ActionScaling`
    :param legacy_observation: the paper's observation layout instead of the v5 env's, where the two differ
        (HalfCheetah's do not: there it changes nothing)
    :param contact_forces_at: ``"in_step"`` (the forces MuJoCo computes within the step) or ``"post_step"``
        (gymnasium's, recomputed after it), see :class:`BatchSteppedTaskEnv`; HalfCheetah, whose reward and
        observation hold no contact forces, checks it and ignores it
    :param kwargs: arguments of the gymnasium env (``render_mode``, ``reset_noise_scale``...), over the family's
        :attr:`GYMNASIUM_DEFAULTS`
    """

    #: the training box when none is given, and the shape of one task
    DEFAULT_TASK_LOW: ClassVar[float] = 0.0
    DEFAULT_TASK_HIGH: ClassVar[float] = 1.0
    TASK_SHAPE: ClassVar[tuple[int, ...]] = (1,)
    #: the gymnasium env the family is built on (also one of its bases), its id in messages, and the family's
    #: defaults of its arguments
    GYMNASIUM_ENV: ClassVar[type]
    GYMNASIUM_ID: ClassVar[str]
    GYMNASIUM_DEFAULTS: ClassVar[dict[str, Any]] = {}
    #: the size of the ``legacy_observation`` layout (``None``: the v5 env's), and the gymnasium observation options
    #: (all ``True`` by default) that it needs left at their defaults
    LEGACY_OBSERVATION_SIZE: ClassVar[int | None] = None
    LEGACY_OPTIONS: ClassVar[tuple[str, ...]] = ()

    max_episode_steps: int
    contact_forces_at: str
    _active_task: np.ndarray

    def __new__(cls, *args: Any, **kwargs: Any) -> MujocoTaskEnv:
        env = super().__new__(cls)
        # Pickling re-runs the constructor with these (see __getstate__); the gymnasium env's own EzPickle record
        # holds its constructor's arguments instead, and a family may add its own (AntDirectionEnv's planar).
        env._constructor_arguments = (args, kwargs)
        return env

    def __init__(
        self,
        task_low: float | np.ndarray | None = None,
        task_high: float | np.ndarray | None = None,
        max_episode_steps: int = 100,
        action_scale: float | None = None,
        legacy_observation: bool = False,
        contact_forces_at: str = "in_step",
        **kwargs: Any,
    ) -> None:
        owner = type(self).__name__
        self.legacy_observation = check_bool("legacy_observation", legacy_observation, owner)
        if self.legacy_observation and not all(kwargs.get(name, True) for name in self.LEGACY_OPTIONS):
            raise ValueError(
                f"legacy_observation=True needs {self.GYMNASIUM_ID}'s default observation options; drop them or the flag."
            )
        self.GYMNASIUM_ENV.__init__(self, **{**self.GYMNASIUM_DEFAULTS, **kwargs})
        self.contact_forces_at = check_choice("contact_forces_at", contact_forces_at, CONTACT_FORCES_AT, owner)
        if self.legacy_observation and self.LEGACY_OBSERVATION_SIZE is not None:
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.LEGACY_OBSERVATION_SIZE,), dtype=np.float64)
        default_low, default_high = self._default_task_box()
        TaskEnv.__init__(
            self,
            default_low if task_low is None else task_low,
            default_high if task_high is None else task_high,
            self.TASK_SHAPE,
        )
        self.max_episode_steps = check_count("max_episode_steps", max_episode_steps, owner=owner)
        self._scale_action = ActionScaling(self.action_space, action_scale, owner=owner)  # type: ignore[attr-defined, arg-type]
        self.action_scale = self._scale_action.scale
        self.action_space = self._scale_action.space
        self._steps = 0
        # gymnasium's dt is a property that multiplies on every read; the reward reads it every step.
        self._dt: float = self.dt  # type: ignore[attr-defined]

    def _default_task_box(self) -> tuple[float, float]:
        """:return: the training box when none is given (a family whose box depends on its arguments overrides it)"""
        return self.DEFAULT_TASK_LOW, self.DEFAULT_TASK_HIGH

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """:return: gymnasium's model and data of ``self.fullpath``, compiled by :func:`compile_spec` where the file sets
        the deprecated ``settotalmass``"""
        spec = mujoco.MjSpec.from_file(self.fullpath)  # type: ignore[attr-defined]
        if spec.compiler.settotalmass <= 0:
            return super()._initialize_simulation()  # type: ignore[misc]
        model = compile_spec(spec)
        # What gymnasium's MujocoEnv does to the model it loads: grow the offscreen buffer to the render size.
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)  # type: ignore[attr-defined]
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)  # type: ignore[attr-defined]
        return model, mujoco.MjData(model)

    def _start_task(self, task: np.ndarray) -> None:
        """Cache what the reward needs from ``task`` at the start of an episode."""
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset the robot; ``options={"task": task}`` sets the task first."""
        if options and "task" in options:
            self.set_task(options["task"])
        observation, info = super().reset(seed=seed)  # type: ignore[safe-super]
        # After seeding, so that a task drawn by get_task() comes from the seeded generator.
        self._active_task = self.get_task()
        self._start_task(self._active_task)
        self._steps = 0
        info["task"] = self._active_task.copy()
        return observation, info

    def _count_step(self, terminated: bool) -> bool:
        """:return: whether the episode is truncated by the horizon"""
        self._steps += 1
        return not terminated and self._steps >= self.max_episode_steps

    # gymnasium's MuJoCo envs pickle (and deep-copy) by re-running the constructor (EzPickle's __setstate__): with
    # the family's arguments, and the task carried across too.
    def __getstate__(self) -> dict[str, Any]:
        args, kwargs = self._constructor_arguments
        return {"_ezpickle_args": args, "_ezpickle_kwargs": kwargs, "_sb3_meta_task": self._task}

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_sb3_meta_task", None)
        super().__setstate__(state)  # type: ignore[misc]
        self._task = task


#: ``fields(name)``: the MjData field ``name`` of every copy, stacked along a leading ``[n]`` axis
Fields = Callable[[str], np.ndarray]


@dataclass(frozen=True)
class BatchStep:
    """The outcome of one step of ``n`` copies of an env (:meth:`BatchSteppedTaskEnv.step_batch`)."""

    observations: np.ndarray  #: ``[n, *obs_shape]``
    rewards: np.ndarray  #: ``[n]``
    terminated: np.ndarray  #: ``[n]`` bool
    info: dict[str, np.ndarray] | None  #: each ``info`` key of ``step`` with a leading ``[n]``, when asked for


@dataclass(frozen=True)
class BatchTransition:
    """What one step of ``n`` copies of an env did: what its outcome (:meth:`BatchSteppedTaskEnv._batch_outcome`)
    is computed from."""

    fields: Fields  #: the copies' MjData fields after the physics
    task_parameters: np.ndarray  #: ``[n, k]`` each copy's ``_task_parameters``
    env_actions: np.ndarray  #: ``[n, n_actuators]`` the env-range actions sent to MuJoCo
    position: np.ndarray  #: ``[n, ...]`` :meth:`~BatchSteppedTaskEnv._batch_position` after the step
    velocity: np.ndarray  #: ``[n, ...]`` its change over the step divided by ``dt``


def walker_info(qpos: np.ndarray, xy_velocity: np.ndarray, **after_position: np.ndarray) -> dict[str, np.ndarray]:
    """
    :param qpos: ``[n, nq]`` positions, the free joint's x and y first
    :param xy_velocity: ``[n, 2]`` the velocity of the reward
    :param after_position: entries that gymnasium lists between the position and the distance (Humanoid's tendons)
    :return: the ``info`` entries of gymnasium's Ant-v5 and Humanoid-v5 on where the robot is and how fast it
        moves, in gymnasium's order
    """
    return {
        "x_position": qpos[:, 0],
        "y_position": qpos[:, 1],
        **after_position,
        "distance_from_origin": np.sqrt(qpos[:, 0] ** 2 + qpos[:, 1] ** 2),
        "x_velocity": xy_velocity[:, 0],
        "y_velocity": xy_velocity[:, 1],
    }


def unhealthy_termination(healthy: np.ndarray, terminate_when_unhealthy: bool) -> np.ndarray:
    """:return: ``[n]`` gymnasium's termination flags: an unhealthy state ends the episode, unless switched off"""
    return ~healthy if terminate_when_unhealthy else np.zeros(len(healthy), dtype=bool)


def stacked_fields(envs: Sequence[Any]) -> Fields:
    """:return: the :data:`Fields` of a list of envs, read from each env's own ``MjData`` (each field stacked once:
    the outcome and the observations read some of the same fields)"""
    stacked: dict[str, np.ndarray] = {}

    def field(name: str) -> np.ndarray:
        if name not in stacked:
            stacked[name] = np.array([getattr(env.data, name) for env in envs])
        return stacked[name]

    return field


class BatchSteppedTaskEnv(MujocoTaskEnv):
    """
    A MuJoCo task env whose outcome of a step (reward terms, termination, observation) is computed in numpy over
    many copies at once, from their MjData fields stacked along a leading axis (:data:`Fields`). Two steppers use
    it: :meth:`step_batch` (one ``mj_step`` per copy in a plain loop, this env's own ``step`` is the batch of one)
    and :class:`~sb3_meta.envs.mujoco.batch_vec_env.MujocoBatchTaskVecEnv` (all copies as rows of one
    ``mujoco.batch.Batch``, stepped on C threads). Both compute every value with the same operations, so a copy
    stepped alone, in a batch or in the engine gives the same values, bit for bit.

    Contact forces (``contact_forces_at``): gymnasium's v5 envs call ``mj_rnePostConstraint`` after the step, which
    with the RK4 integrator of Ant and Humanoid gives the forces of the last Runge-Kutta stage. ``"post_step"``
    does the same (gymnasium's values exactly). ``"in_step"`` (the default) takes the forces MuJoCo computes
    inside the step, at the start of its last substep, as a force or accelerometer sensor reports them: the
    engine then gets them from the C step itself, whereas gymnasium's definition costs a copy of every
    simulation's ``MjData`` per step (about 40% more than Ant's physics). Everything else is the same either way.

    A subclass implements :meth:`_initial_state` (gymnasium's reset noise), :meth:`_batch_position` (what the
    velocity is measured on), :meth:`_batch_outcome` (from a :class:`BatchTransition`) and :meth:`_batch_observations`,
    maybe :meth:`_parameters_of` (what the reward needs from a task, when not the task itself), and lists the MjData
    fields its outcome reads in :attr:`batch_fields`.
    """

    #: :func:`~sb3_meta.envs.vec_env_choice.make_task_vec_env` collects from it with the ``mujoco.batch`` engine
    steps_in_mujoco_batch = True
    #: the MjData fields :meth:`_batch_outcome` and :meth:`_batch_observations` read
    batch_fields: tuple[str, ...] = ("qpos", "qvel")
    #: whether the outcome reads ``cfrc_ext``
    uses_contact_forces = False
    #: ``[k]`` :meth:`_parameters_of` the active task
    _task_parameters: np.ndarray

    def _parameters_of(self, task: np.ndarray) -> np.ndarray:
        """:return: ``[k]`` what the task terms need from ``task`` (e.g. a heading's unit vector); by default the
        task itself"""
        return np.array(task, dtype=np.float64)

    def _start_task(self, task: np.ndarray) -> None:
        self._task_parameters = self._parameters_of(task)

    def _initial_state(self, np_random: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """:return: the ``qpos`` and ``qvel`` of a reset, drawn from ``np_random`` as gymnasium's ``reset_model`` draws them"""
        noise = self._reset_noise_scale  # type: ignore[attr-defined]
        qpos = self.init_qpos + np_random.uniform(low=-noise, high=noise, size=self.model.nq)  # type: ignore[attr-defined]
        qvel = self.init_qvel + noise * np_random.standard_normal(self.model.nv)  # type: ignore[attr-defined]
        return qpos, qvel

    def reset_model(self) -> np.ndarray:
        # One definition of the reset noise for this env and the mujoco.batch engine's resets.
        qpos, qvel = self._initial_state(self.np_random)  # type: ignore[attr-defined]
        self.set_state(qpos, qvel)  # type: ignore[attr-defined]
        return self._get_obs()  # type: ignore[attr-defined]

    def _step_mujoco_simulation(self, ctrl: np.ndarray, n_frames: int) -> None:
        if not self.uses_contact_forces or self.contact_forces_at == "post_step":
            super()._step_mujoco_simulation(ctrl, n_frames)  # type: ignore[misc]
            return
        model, data = self.model, self.data  # type: ignore[attr-defined]
        data.ctrl[:] = ctrl
        if n_frames > 1:
            mujoco.mj_step(model, data, nstep=n_frames - 1)
        # What mj_step's own mj_forward computes at the start of the last substep (a sensor's view of the forces).
        mujoco.mj_forward(model, data)
        mujoco.mj_rnePostConstraint(model, data)
        in_step = data.cfrc_ext.copy()
        mujoco.mj_step(model, data)
        data.cfrc_ext[:] = in_step

    @classmethod
    def step_batch(cls, envs: Sequence[Any], actions: np.ndarray, with_info: bool = False) -> BatchStep:
        """
        Step each env with its action.

        :param envs: copies of one env (the same class and constructor arguments), each reset
        :param actions: ``[n, *action_shape]`` policy actions, one row per env
        :param with_info: also return the per-step terms that ``step`` puts in ``info``
        :return: the observations, rewards and termination flags
        """
        template = envs[0]
        actions = np.asarray(actions)
        if actions.shape != (len(envs), *template.action_space.shape):
            raise ValueError(
                f"{cls.__name__}.step_batch expects actions of shape {(len(envs), *template.action_space.shape)} "
                f"for {len(envs)} envs, got {actions.shape}."
            )
        env_actions = template._scale_action(actions)
        before = template._batch_position(stacked_fields(envs))
        for env, ctrl in zip(envs, env_actions):
            env._step_mujoco_simulation(ctrl, env.frame_skip)
        task_parameters = np.array([env._task_parameters for env in envs])
        transition = template._transition(stacked_fields(envs), task_parameters, env_actions, before)
        return template._batch_outcome(transition, with_info)

    def _batch_position(self, fields: Fields) -> np.ndarray:
        """:return: ``[n, ...]`` the position whose change over a step over ``dt`` is the velocity of the reward"""
        raise NotImplementedError

    def _transition(
        self, fields: Fields, task_parameters: np.ndarray, env_actions: np.ndarray, before: np.ndarray
    ) -> BatchTransition:
        """
        :param fields: the copies' MjData fields after the physics
        :param task_parameters: ``[n, k]`` each copy's ``_task_parameters``
        :param env_actions: ``[n, n_actuators]`` the env-range actions sent to MuJoCo
        :param before: ``[n, ...]`` :meth:`_batch_position` before the step
        :return: the step's transition, for :meth:`_batch_outcome`
        """
        after = self._batch_position(fields)
        return BatchTransition(fields, task_parameters, env_actions, after, (after - before) / self._dt)

    def _batch_outcome(self, transition: BatchTransition, with_info: bool) -> BatchStep:
        """
        :param transition: what the step did
        :param with_info: also return the ``info`` terms
        :return: the step's outcome
        """
        raise NotImplementedError

    def _batch_observations(self, fields: Fields) -> np.ndarray:
        """:return: ``[n, *obs_shape]`` the observations (``_get_obs`` of each copy, computed at once)"""
        raise NotImplementedError

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        if action.shape != self.action_space.shape:  # type: ignore[attr-defined]
            raise ValueError(f"Action of shape {action.shape}; this env expects {self.action_space.shape}.")  # type: ignore[attr-defined]
        result = type(self).step_batch([self], action[None], with_info=True)
        assert result.info is not None
        terminated = bool(result.terminated[0])
        info = {key: value[0] for key, value in result.info.items()}
        info["task"] = self._active_task.copy()
        if self.render_mode == "human":  # type: ignore[attr-defined]
            self.render()  # type: ignore[attr-defined]
        return result.observations[0], float(result.rewards[0]), terminated, self._count_step(terminated), info
