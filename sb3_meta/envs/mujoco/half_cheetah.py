"""HalfCheetah-Velocity and HalfCheetah-Direction (Finn et al., 2017) on gymnasium's HalfCheetah-v5.

Reward (pytorch-maml-rl): the task term minus ``0.05 ||a||^2``, with ``v`` the x displacement of the root over
one env step divided by ``dt``; the episode never terminates, it is truncated after ``max_episode_steps``.
The observation is HalfCheetah-v5's 17 values, which is also the paper-era (v2) layout, so
``legacy_observation`` changes nothing here, nor does ``contact_forces_at`` (no contact forces in the reward or the
observation); both are accepted (and checked) so that every MuJoCo family takes the same arguments.
"""

from __future__ import annotations

import numpy as np
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from sb3_meta.envs.mujoco.base import BatchStep, BatchSteppedTaskEnv, BatchTransition, Fields
from sb3_meta.envs.mujoco.rewards import control_cost, direction_reward, velocity_tracking_reward

#: pytorch-maml-rl's ``0.5 * 1e-1``
HALF_CHEETAH_CTRL_COST_WEIGHT = 0.05


class _HalfCheetahTaskEnv(BatchSteppedTaskEnv, HalfCheetahEnv):  # type: ignore[misc]  # step: a batch of one
    """
    HalfCheetah with a task term; subclasses define :meth:`_task_terms` and their default box. The constructor's
    arguments are :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (``kwargs``: gymnasium's ``HalfCheetahEnv``'s;
    ``legacy_observation`` and ``contact_forces_at`` change nothing here).
    """

    GYMNASIUM_ENV, GYMNASIUM_ID = HalfCheetahEnv, "HalfCheetah-v5"
    GYMNASIUM_DEFAULTS = {"ctrl_cost_weight": HALF_CHEETAH_CTRL_COST_WEIGHT}

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, x_velocity: np.ndarray) -> np.ndarray:
        """:return: ``[n]`` the task term of each env from its task parameters and ``[n]`` forward velocity"""
        raise NotImplementedError

    def _batch_position(self, fields: Fields) -> np.ndarray:
        return fields("qpos")[:, 0]

    def _batch_outcome(self, transition: BatchTransition, with_info: bool) -> BatchStep:
        x_position, x_velocity = transition.position, transition.velocity
        forward = self._task_terms(transition.task_parameters, x_velocity)
        ctrl = control_cost(transition.env_actions, self._ctrl_cost_weight)
        info = None
        if with_info:
            info = {"x_position": x_position, "x_velocity": x_velocity, "reward_forward": forward, "reward_ctrl": -ctrl}
        observations = self._batch_observations(transition.fields)
        return BatchStep(observations, forward - ctrl, np.zeros(len(x_position), dtype=bool), info)

    def _batch_observations(self, fields: Fields) -> np.ndarray:
        qpos = fields("qpos")
        position = qpos[:, 1:] if self._exclude_current_positions_from_observation else qpos
        return np.concatenate((position, fields("qvel")), axis=1)


class HalfCheetahVelocityEnv(_HalfCheetahTaskEnv):
    """
    HalfCheetah-Velocity: run at the target forward speed ``v*`` (the task, shape (1,)).
    Reward ``-|v - v*| - 0.05 ||a||^2``.

    Constructor arguments: :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (default box ``[0, 2]``).
    """

    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = 0.0, 2.0

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, x_velocity: np.ndarray) -> np.ndarray:
        return velocity_tracking_reward(x_velocity, task_parameters[:, 0])


class HalfCheetahDirectionEnv(_HalfCheetahTaskEnv):
    """
    HalfCheetah-Direction: run forward or backward. The task is a signed direction weight ``d`` (shape (1,)):
    reward ``d * v - 0.05 ||a||^2``, so ``d = +1`` is forward and ``d = -1`` backward as in the reference, which
    samples ``d`` from {-1, +1} (``sb3_meta.samplers.Choice([[-1.0], [1.0]])``). A box sampler over the default
    ``[-1, 1]`` also gives intermediate tasks: ``|d|`` scales the reward for speed, ``d = 0`` rewards no motion.

    Constructor arguments: :class:`~sb3_meta.envs.mujoco.base.MujocoTaskEnv`'s (default box ``[-1, 1]``).
    """

    DEFAULT_TASK_LOW, DEFAULT_TASK_HIGH = -1.0, 1.0

    @classmethod
    def _task_terms(cls, task_parameters: np.ndarray, x_velocity: np.ndarray) -> np.ndarray:
        return direction_reward(x_velocity[:, None], task_parameters)
