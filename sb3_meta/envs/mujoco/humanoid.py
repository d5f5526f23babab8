"""Humanoid-Direction-2D (ProMP's Humanoid-Direc-2D, used by the paper) on gymnasium's Humanoid-v5.

The task is a heading angle ``theta`` (shape (1,), radians; training box ``[0, 2 pi]`` by default): the
humanoid should walk along ``d = (cos theta, sin theta)``; ``theta = 0`` is forward (+x) and ``theta = pi``
backward, the 1D case. Reward (ProMP, which gymnasium's Humanoid-v5 defaults reproduce):

``1.25 * d . v_xy - 0.1 ||a||^2 - min(5e-7 ||cfrc_ext||^2, 10) + 5.0``

with ``v_xy`` the centre of mass's displacement over one env step divided by ``dt``, and the survive bonus 5.0
on every step (as ProMP). The episode terminates when the torso height leaves ``(1.0, 2.0)`` and is truncated
after ``max_episode_steps`` (ProMP used 200; the presets keep the 100 of the other families).

Observation: Humanoid-v5's 348 values, or with ``legacy_observation=True`` the paper's 376 (gym v2's layout),
which also holds the world body's always-zero entries of ``cinert`` (10), ``cvel`` (6), ``cfrc_ext`` (6) and the
free joint's ``qfrc_actuator`` (6).
"""

from __future__ import annotations

import numpy as np
from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv

from sb3_meta.envs.mujoco.base import (
    BatchStep,
    BatchSteppedTaskEnv,
    BatchTransition,
    Fields,
    stacked_fields,
    unhealthy_termination,
    walker_info,
)
from sb3_meta.envs.mujoco.rewards import control_cost, direction_reward, heading, impact_cost, mass_center_xy

HUMANOID_LEGACY_SIZE = 376


class HumanoidDirectionEnv(BatchSteppedTaskEnv, HumanoidEnv):  # type: ignore[misc]  # step: a batch of one
    """
    Humanoid-Direction-2D: walk along the heading ``(cos theta, sin theta)``; the task is ``theta`` (shape (1,)).
    Reward terms and termination in :mod:`sb3_meta.envs.mujoco.humanoid`; ``info["reward_forward"]`` is the
    heading term.

    Constructor arguments: :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (default box ``[0, 2 pi]``;
    ``legacy_observation``: the paper's 376-value observation instead of Humanoid-v5's 348; ``kwargs``: gymnasium's
    ``HumanoidEnv``'s).
    """

    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = 0.0, 2 * np.pi
    GYMNASIUM_ENV, GYMNASIUM_ID = HumanoidEnv, "Humanoid-v5"
    LEGACY_OBSERVATION_SIZE = HUMANOID_LEGACY_SIZE
    LEGACY_OPTIONS = (
        "exclude_current_positions_from_observation",
        "include_cinert_in_observation",
        "include_cvel_in_observation",
        "include_qfrc_actuator_in_observation",
        "include_cfrc_ext_in_observation",
    )

    batch_fields = ("qpos", "qvel", "xipos", "cinert", "cvel", "qfrc_actuator", "cfrc_ext", "ten_length", "ten_velocity")
    uses_contact_forces = True

    def _get_obs(self) -> np.ndarray:
        if not self.legacy_observation:
            return super()._get_obs()
        return self._batch_observations(stacked_fields([self]))[0]

    def _parameters_of(self, task: np.ndarray) -> np.ndarray:
        return heading(float(task[0]))

    def _initial_state(self, np_random: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        noise = self._reset_noise_scale  # Humanoid-v5 draws both from a uniform
        qpos = self.init_qpos + np_random.uniform(low=-noise, high=noise, size=self.model.nq)
        qvel = self.init_qvel + np_random.uniform(low=-noise, high=noise, size=self.model.nv)
        return qpos, qvel

    def _batch_position(self, fields: Fields) -> np.ndarray:
        return mass_center_xy(self.model.body_mass, fields("xipos"))

    def _batch_outcome(self, transition: BatchTransition, with_info: bool) -> BatchStep:
        fields, xy_velocity = transition.fields, transition.velocity
        n = len(xy_velocity)
        forward = self._forward_reward_weight * direction_reward(xy_velocity, transition.task_parameters)
        ctrl = control_cost(transition.env_actions, self._ctrl_cost_weight)
        contact = impact_cost(fields("cfrc_ext"), self._contact_cost_weight, self._contact_cost_range[1])
        survive = self._healthy_reward
        qpos = fields("qpos")
        min_z, max_z = self._healthy_z_range
        healthy = (min_z < qpos[:, 2]) & (qpos[:, 2] < max_z)
        terminated = unhealthy_termination(healthy, self._terminate_when_unhealthy)
        info = None
        if with_info:
            tendons = {"tendon_length": fields("ten_length"), "tendon_velocity": fields("ten_velocity")}
            info = {
                **walker_info(qpos, xy_velocity, **tendons),
                "reward_survive": np.full(n, survive),
                "reward_forward": forward,
                "reward_ctrl": -ctrl,
                "reward_contact": -contact,
            }
        return BatchStep(self._batch_observations(fields), forward - ctrl - contact + survive, terminated, info)

    def _batch_observations(self, fields: Fields) -> np.ndarray:
        qpos = fields("qpos")
        n = len(qpos)
        legacy = self.legacy_observation
        parts = [qpos[:, 2:] if self._exclude_current_positions_from_observation else qpos, fields("qvel")]
        # (flag, field, rows of the world body or free joint that v5 drops and the legacy layout keeps as zeros)
        for include, name, skip in (
            (self._include_cinert_in_observation, "cinert", 1),
            (self._include_cvel_in_observation, "cvel", 1),
            (self._include_qfrc_actuator_in_observation, "qfrc_actuator", 6),
            (self._include_cfrc_ext_in_observation, "cfrc_ext", 1),
        ):
            if include:
                values = fields(name)
                if legacy:
                    parts.append(np.zeros((n, values[:, :skip].size // n)))
                parts.append(values[:, skip:].reshape(n, -1))
        return np.concatenate(parts, axis=1)
