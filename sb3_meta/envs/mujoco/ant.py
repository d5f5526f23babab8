"""Ant-Velocity, Ant-Direction and Ant-Navigation (Finn et al., 2017; pytorch-maml-rl) on gymnasium's Ant-v5.

Every Ant task env's reward is ``task term - ctrl - contact + survive`` with (pytorch-maml-rl's values)

- ``ctrl = 0.005 ||a||^2`` of the env-range action,
- ``contact = 0.0005 ||clip(cfrc_ext, -1, 1)||^2`` over all bodies,
- ``survive = 0.05`` on every step (as the reference; gymnasium gives 0 on the terminating step);

the episode terminates when the state is not finite or the torso height leaves ``[0.2, 1.0]`` (gymnasium's
``healthy_z_range``, the reference's rule), and is truncated after ``max_episode_steps``. ``v`` is the torso's x
displacement over one env step divided by ``dt``.

Observation: Ant-v5's 105 values (qpos without x, y; qvel; clipped ``cfrc_ext`` of the 13 bodies), or with
``legacy_observation=True`` the paper's 111 (gym Ant-v2's layout), which also holds the world body's 6
``cfrc_ext`` entries, always zero, at index 27.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv

from sb3_meta.envs.mujoco.base import (
    BatchStep,
    BatchSteppedTaskEnv,
    BatchTransition,
    Fields,
    unhealthy_termination,
    walker_info,
)
from sb3_meta.envs.mujoco.rewards import (
    clipped_contact_cost,
    control_cost,
    direction_reward,
    goal_l1_reward,
    heading,
    velocity_tracking_reward,
)
from sb3_meta.utils.checks import check_bool

#: pytorch-maml-rl's ``0.5 * 1e-2``, ``0.5 * 1e-3`` and survive reward
ANT_CTRL_COST_WEIGHT = 0.005
ANT_CONTACT_COST_WEIGHT = 5e-4
ANT_SURVIVE_REWARD = 0.05
#: where the world body's cfrc_ext entries, always zero, sit in the legacy observation (after qpos[2:] and qvel), and
#: how many there are
ANT_LEGACY_INSERT_INDEX = 27
ANT_WORLD_FORCES = 6
ANT_LEGACY_SIZE = 111


class _AntTaskEnv(BatchSteppedTaskEnv, AntEnv):  # type: ignore[misc]  # step: a batch of one
    """
    Ant with a task term; subclasses define :meth:`_task_terms`, :attr:`task_info_key` and their default box. The
    constructor's arguments are :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (``legacy_observation``: the
    paper's 111-value observation instead of Ant-v5's 105; ``kwargs``: gymnasium's ``AntEnv``'s).
    """

    task_info_key = "reward_forward"
    GYMNASIUM_ENV, GYMNASIUM_ID = AntEnv, "Ant-v5"
    GYMNASIUM_DEFAULTS = {
        "ctrl_cost_weight": ANT_CTRL_COST_WEIGHT,
        "contact_cost_weight": ANT_CONTACT_COST_WEIGHT,
        "healthy_reward": ANT_SURVIVE_REWARD,
    }
    LEGACY_OBSERVATION_SIZE = ANT_LEGACY_SIZE
    LEGACY_OPTIONS = ("exclude_current_positions_from_observation", "include_cfrc_ext_in_observation")

    batch_fields = ("qpos", "qvel", "xpos", "cfrc_ext")
    uses_contact_forces = True

    @cached_property
    def _body_id(self) -> int:
        """the id of gymnasium's ``main_body`` (given by name or id), whose position the task terms read; looked up
        once, at the first use"""
        return self.data.body(self._main_body).id

    def _get_obs(self) -> np.ndarray:
        observation = super()._get_obs()
        if not self.legacy_observation:
            return observation
        index = ANT_LEGACY_INSERT_INDEX
        return np.concatenate((observation[:index], np.zeros(ANT_WORLD_FORCES), observation[index:]))

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, xy_position: np.ndarray, xy_velocity: np.ndarray) -> np.ndarray:
        """:return: ``[n]`` the task term of each env, from the torso's ``[n, 2]`` position and velocity"""
        raise NotImplementedError

    def _batch_position(self, fields: Fields) -> np.ndarray:
        return fields("xpos")[:, self._body_id, :2]

    def _batch_outcome(self, transition: BatchTransition, with_info: bool) -> BatchStep:
        fields, xy_velocity = transition.fields, transition.velocity
        n = len(xy_velocity)
        task_term = self._task_terms(transition.task_parameters, transition.position, xy_velocity)
        ctrl = control_cost(transition.env_actions, self._ctrl_cost_weight)
        low, high = self._contact_force_range
        cfrc_ext = fields("cfrc_ext")
        contact = clipped_contact_cost(cfrc_ext, self._contact_cost_weight, low, high)
        survive = self._healthy_reward
        qpos, qvel = fields("qpos"), fields("qvel")
        min_z, max_z = self._healthy_z_range
        healthy = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1) & (min_z <= qpos[:, 2]) & (qpos[:, 2] <= max_z)
        terminated = unhealthy_termination(healthy, self._terminate_when_unhealthy)
        info = None
        if with_info:
            info = {
                **walker_info(qpos, xy_velocity),
                self.task_info_key: task_term,
                "reward_ctrl": -ctrl,
                "reward_contact": -contact,
                "reward_survive": np.full(n, survive),
            }
        observations = self._observations_from(qpos, qvel, cfrc_ext)
        return BatchStep(observations, task_term - ctrl - contact + survive, terminated, info)

    def _batch_observations(self, fields: Fields) -> np.ndarray:
        return self._observations_from(fields("qpos"), fields("qvel"), fields("cfrc_ext"))

    def _observations_from(self, qpos: np.ndarray, qvel: np.ndarray, cfrc_ext: np.ndarray) -> np.ndarray:
        n = len(qpos)
        position = qpos[:, 2:] if self._exclude_current_positions_from_observation else qpos
        parts = [position, qvel]
        if self.legacy_observation:  # validated: positions excluded, forces included, so the zeros land at index 27
            parts.append(np.zeros((n, ANT_WORLD_FORCES)))
        if self._include_cfrc_ext_in_observation:
            low, high = self._contact_force_range
            parts.append(np.clip(cfrc_ext[:, 1:], low, high).reshape(n, -1))
        return np.concatenate(parts, axis=1)


class AntVelocityEnv(_AntTaskEnv):
    """
    Ant-Velocity: walk forward at the target speed ``v*`` (the task, shape (1,), default box ``[0, 3]``).
    Task term ``-|v - v*| + 1.0`` (``info["reward_forward"]``); shared terms in :mod:`sb3_meta.envs.mujoco.ant`,
    constructor arguments :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s.
    """

    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = 0.0, 3.0

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, xy_position: np.ndarray, xy_velocity: np.ndarray) -> np.ndarray:
        return velocity_tracking_reward(xy_velocity[:, 0], task_parameters[:, 0]) + 1.0


class AntDirectionEnv(_AntTaskEnv):
    """
    Ant-Direction: walk in a direction.

    - Default: the task is a signed direction weight ``d`` (shape (1,)), task term ``d * v_x``
      (``info["reward_forward"]``), so ``d = +1`` is forward and ``d = -1`` backward as in the reference, which
      samples ``d`` from {-1, +1} (``sb3_meta.samplers.Choice([[-1.0], [1.0]])``). A box sampler over the default
      ``[-1, 1]`` also gives intermediate tasks: ``|d|`` scales the reward for speed.
    - ``planar=True``: the task is a heading angle ``theta`` (shape (1,), radians, default box ``[0, 2 pi]``) and the
      task term ``(cos theta, sin theta) . v_xy``, as Humanoid-Direction-2D; ``theta = 0`` is forward and
      ``theta = pi`` backward, the 1D case (``Choice([[0.0], [np.pi]])``).

    Constructor arguments: :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (the default box: ``[-1, 1]``, or
    ``[0, 2 pi]`` with ``planar``), and:

    :param planar: (keyword only) the task is a heading in the plane instead of a signed weight along x
    """

    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = -1.0, 1.0

    def __init__(self, *args: Any, planar: bool = False, **kwargs: Any) -> None:
        self.planar = check_bool("planar", planar, type(self).__name__)
        super().__init__(*args, **kwargs)

    def _default_task_box(self) -> tuple[float, float]:
        return (0.0, 2 * np.pi) if self.planar else super()._default_task_box()

    def _parameters_of(self, task: np.ndarray) -> np.ndarray:
        return heading(float(task[0])) if self.planar else super()._parameters_of(task)

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, xy_position: np.ndarray, xy_velocity: np.ndarray) -> np.ndarray:
        return direction_reward(xy_velocity[:, : task_parameters.shape[1]], task_parameters)


class AntNavigationEnv(_AntTaskEnv):
    """
    Ant-Navigation (the reference's AntPos): walk to a goal position (the task, shape (2,), default box
    ``[-3, 3]^2``). Task term ``-||xy - goal||_1 + 4.0`` of the torso position after the step
    (``info["reward_goal"]``, the reference's key); shared terms in :mod:`sb3_meta.envs.mujoco.ant`, constructor
    arguments :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s. The paper evaluates on ``task_grid(-7, 7, 0.5)``.
    """

    task_info_key = "reward_goal"
    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = -3.0, 3.0
    TASK_SHAPE = (2,)

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, xy_position: np.ndarray, xy_velocity: np.ndarray) -> np.ndarray:
        return goal_l1_reward(xy_position, task_parameters) + 4.0
