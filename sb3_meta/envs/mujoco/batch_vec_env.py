"""MuJoCo collection on C threads: the sub-envs of a task vec env as the rows of one ``mujoco.batch.Batch``.

``mujoco.batch`` (MuJoCo 4) steps ``nsim`` simulations of one model on a C thread pool, each from its own state
row, with results bit-identical to a loop over one ``MjData`` per simulation at any thread count. Here each
sub-env is a row: a step writes the controls into the rows, steps the active rows ``frame_skip`` substeps in one
call, and computes rewards, terminations and observations in numpy from the bound (live, ``[nsim, ...]``) MjData
fields, with the same functions as the env's own ``step`` (:class:`~sb3_meta.envs.mujoco.base.BatchSteppedTaskEnv`),
so the values are the same, bit for bit. No process is started and nothing is pickled, so it also runs where
processes cannot (a script read from stdin, a notebook cell, no ``if __name__ == "__main__"`` guard).

Resets draw each sub-env's reset noise from a generator seeded as gymnasium seeds the env's own (the env's
``_initial_state``, which its ``reset_model`` uses too), write it into the rows and compute the reset state's
derived fields with one ``Batch.forward``: no copy of the env per sub-env.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, cast

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import batch as mujoco_batch

from sb3_meta.envs.mujoco.base import BatchSteppedTaskEnv, Fields, compile_spec
from sb3_meta.envs.task_space import check_tasks
from sb3_meta.envs.vec_task_env import TaskVecEnv, steps_in_batches, sub_env_seeds
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.system import available_cores

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
#: the site and sensor added to models whose outcome reads contact forces computed within the step
_TRIGGER = "sb3_meta_contact_forces"


def model_with_contact_forces(xml_path: str) -> mujoco.MjModel:
    """
    The model of ``xml_path`` with an accelerometer on a site of the world body: MuJoCo then computes
    ``cfrc_ext`` inside each ``mj_step`` (its ``mj_rnePostConstraint`` call for acceleration sensors), which it
    otherwise leaves at zero. A sensor changes no dynamics; the tests check that the physics is the same, bit for bit.

    :param xml_path: the MJCF file the env was built from (gymnasium's ``env.fullpath``)
    :return: the compiled model
    """
    spec = mujoco.MjSpec.from_file(xml_path)
    spec.worldbody.add_site(name=_TRIGGER)
    spec.add_sensor(
        name=_TRIGGER, type=mujoco.mjtSensor.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=_TRIGGER
    )
    return compile_spec(spec)


def _generator(seed: int) -> np.random.Generator:
    """:return: the generator gymnasium seeds an env's ``np_random`` with for ``seed``"""
    return np.random.Generator(np.random.PCG64(seed))


class MujocoBatchTaskVecEnv(TaskVecEnv):
    """
    Sub-envs of a MuJoCo task env stepped as the rows of one ``mujoco.batch.Batch`` on ``n_threads`` C threads.

    Its episodes equal those of :class:`~sb3_meta.envs.vec_task_env.SequentialTaskVecEnv` over copies of the env,
    value for value, for any ``n_threads``. With ``contact_forces_at="post_step"`` (gymnasium's definition) each
    step also copies every active simulation's ``MjData`` out of the batch to recompute its contact forces: exact,
    but about 40% slower for Ant than the default ``"in_step"``.

    :param env: a task env whose unwrapped env is a :class:`~sb3_meta.envs.mujoco.base.BatchSteppedTaskEnv` and
        whose wrappers leave steps unchanged
    :param horizon: maximum episode length
    :param n_threads: threads stepping the physics, the calling thread included (``None``: one per available core)
    """

    def __init__(self, env: gym.Env, horizon: int, n_threads: int | None = None) -> None:
        template = env.unwrapped
        if not (isinstance(template, BatchSteppedTaskEnv) and steps_in_batches(env)):
            raise ValueError(
                f"{env!r} cannot be stepped in a mujoco.batch: it needs an sb3-meta MuJoCo task env whose wrappers "
                "leave steps unchanged; use SequentialTaskVecEnv or SubprocTaskVecEnv."
            )
        if n_threads is not None:
            check_count("n_threads", n_threads, owner=type(self).__name__, why="or None for one per available core")
        self.n_threads = n_threads or available_cores()
        # A BatchSteppedTaskEnv mixed into a gymnasium MujocoEnv (model, data, frame_skip, fullpath).
        self._template: Any = cast(Any, template)
        self.observation_space = template.observation_space  # type: ignore[assignment]
        self.action_space = template.action_space  # type: ignore[assignment]
        self.task_space = template.task_space
        self.horizon = horizon
        # Resets without a seed continue one generator, as one env's resets do.
        self._np_random = np.random.default_rng()
        self._post_step = template.uses_contact_forces and template.contact_forces_at == "post_step"
        in_step = template.uses_contact_forces and not self._post_step
        self._model = model_with_contact_forces(self._template.fullpath) if in_step else self._template.model
        self._batch: mujoco_batch.Batch | None = None
        self._n = 0
        #: seconds spent in the C physics calls (and, with ``"post_step"``, the contact-force recomputation) since
        #: construction; the rest of a step (policy forward, numpy, Python) is its serial part
        self.physics_seconds = 0.0

    def _make_batch(self, n: int) -> None:
        self._batch = mujoco_batch.Batch(self._model, n, nthread=min(self.n_threads, n), persistent=self._post_step)
        if self._batch.nstate != mujoco.mj_stateSize(self._template.model, _STATE):
            raise RuntimeError("The batch model's state differs from the env's; the engine cannot copy resets into it.")
        self._ctrl = self._batch.bind("ctrl")
        names = [name for name in self._template.batch_fields if not (self._post_step and name == "cfrc_ext")]
        self._bound = {name: self._batch.bind(name) for name in names}
        self._data = mujoco.MjData(self._model) if self._post_step else None
        self._cfrc_ext = np.zeros((n, *self._template.data.cfrc_ext.shape)) if self._post_step else None
        blank = mujoco.MjData(self._template.model)  # what mj_resetData leaves: the state a reset starts from
        self._blank_row = np.empty(self._batch.nstate)
        mujoco.mj_getState(self._template.model, blank, self._blank_row, _STATE)

    def reset(self, tasks: np.ndarray, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """
        :param tasks: ``[n, *task_shape]``, one task per sub-env
        :param seed: sub-env ``i`` is reset with ``seed + i``; or one seed per sub-env
        :return: first observations ``[n, *obs_shape]``
        """
        tasks = check_tasks(tasks, self.task_space)
        n = len(tasks)
        seeds = sub_env_seeds(seed, n)
        if self._batch is None or self._batch.nsim != n:
            self._make_batch(n)
        assert self._batch is not None
        template = self._template
        # gymnasium's seeding.np_random(s) is this generator (PCG64 from SeedSequence(s)), without its checks:
        # a third of a reset's time for 800 sub-envs.
        states = [template._initial_state(self._np_random if s is None else _generator(s)) for s in seeds]
        self._batch.state[:] = self._blank_row
        self._batch.bind("qpos")[:] = np.array([qpos for qpos, _ in states])
        self._batch.bind("qvel")[:] = np.array([qvel for _, qvel in states])
        self._batch.forward()  # gymnasium's set_state: mj_forward
        if self._cfrc_ext is not None:
            self._cfrc_ext[:] = 0.0
        self._n = n
        fields = self._fields(np.arange(n), True, reset=True)
        self._position = np.array(template._batch_position(fields))
        self._task_parameters = np.array([template._parameters_of(task) for task in tasks])
        self._done = np.zeros(n, dtype=bool)
        self._steps = np.zeros(n, dtype=np.int64)
        self._last_obs = template._batch_observations(fields).astype(self.observation_space.dtype)
        return self._last_obs.copy()

    def _fields(self, active: np.ndarray, everyone: bool, reset: bool = False) -> Fields:
        gathered: dict[str, np.ndarray] = {}  # each field's active rows gathered once per step

        def field(name: str) -> np.ndarray:
            if name in gathered:
                return gathered[name]
            values: np.ndarray | None
            if name == "cfrc_ext" and reset:
                # gymnasium computes no contact forces at a reset: they are the zeros that mj_resetData left
                values = np.zeros((self._n, *self._template.data.cfrc_ext.shape))
            elif name == "cfrc_ext" and self._post_step:
                values = self._cfrc_ext
            else:
                values = self._bound[name]
            assert values is not None
            gathered[name] = values if everyone else values[active]
            return gathered[name]

        return field

    def _recompute_contact_forces(self, active: np.ndarray) -> None:
        # gymnasium's definition: mj_rnePostConstraint on the MjData the last substep left (per simulation).
        assert self._batch is not None and self._data is not None and self._cfrc_ext is not None
        for index in active:
            self._batch.get_data(int(index), self._data)
            mujoco.mj_rnePostConstraint(self._model, self._data)
            self._cfrc_ext[index] = self._data.cfrc_ext

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._batch is None:
            raise RuntimeError("Call reset(tasks) before step(actions).")
        actions = np.asarray(actions)
        if actions.shape != (self._n, *self.action_space.shape):
            raise ValueError(f"Expected actions of shape {(self._n, *self.action_space.shape)}, got {actions.shape}.")
        rewards = np.zeros(self._n)
        terminated = np.zeros(self._n, dtype=bool)
        truncated = np.zeros(self._n, dtype=bool)
        active = np.flatnonzero(~self._done)
        if len(active):
            everyone = len(active) == self._n
            # All rows: slices instead of gathers (the common case, and a vectorised step's serial part).
            rows: slice | np.ndarray = slice(None) if everyone else active
            env_actions = self._template._scale_action(actions[rows])
            self._ctrl[rows] = env_actions
            start = time.perf_counter()
            self._batch.step(ids=None if everyone else active, nstep=self._template.frame_skip)
            if self._post_step:
                self._recompute_contact_forces(active)
            self.physics_seconds += time.perf_counter() - start
            fields = self._fields(active, everyone)
            transition = self._template._transition(fields, self._task_parameters[rows], env_actions, self._position[rows])
            result = self._template._batch_outcome(transition, False)
            self._position[rows] = transition.position
            self._last_obs[rows] = result.observations
            rewards[rows] = result.rewards
            terminated[rows] = result.terminated
            self._steps[rows] += 1
            truncated[rows] = ~result.terminated & (self._steps[rows] >= self.horizon)
        self._done |= terminated | truncated
        return self._last_obs.copy(), rewards, terminated, truncated

    def close(self) -> None:
        self._batch = None
