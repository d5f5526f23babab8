"""Reward terms of the MuJoCo task families, as pure functions of the MuJoCo state (numpy only).

They follow pytorch-maml-rl (HalfCheetah and Ant, after rllab and ProMP) and ProMP's Humanoid-Direc-2D; each
env adds them up in its ``step_batch`` and reports each term under gymnasium's ``info`` key. Every function takes
a batch of sub-envs along its leading axis (``[n, ...]``) and returns one value per sub-env (``[n]``), so that one
env's ``step`` (a batch of one) and a batch of many compute each value with the same operations, bit for bit.
"""

from __future__ import annotations

import numpy as np


def velocity_tracking_reward(velocity: np.ndarray, target_velocity: np.ndarray) -> np.ndarray:
    """
    Velocity task term: ``-|v - v*|``.

    :param velocity: ``[n]`` forward (x) velocity of the torso, its x displacement over one env step divided by ``dt``
    :param target_velocity: ``[n]`` the tasks ``v*``
    :return: ``[n]`` the reward term
    """
    return -np.abs(velocity - target_velocity)


def direction_reward(velocity: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """
    Direction task term: ``d . v`` (``d * v_x`` in 1D, ``d . v_xy`` for a 2D unit heading ``d``).

    :param velocity: ``[n, k]`` the torso (or centre-of-mass) velocity, ``k`` = 1 or 2
    :param direction: ``[n, k]`` the directions ``d``
    :return: ``[n]`` the reward term
    """
    return np.sum(direction * velocity, axis=-1)


def goal_l1_reward(position: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """
    Ant-Navigation task term: ``-||xy - goal||_1`` (the env adds the constant 4.0 of the reference).

    :param position: ``[n, 2]`` torso position after the step
    :param goal: ``[n, 2]`` the tasks
    :return: ``[n]`` the reward term
    """
    return -np.sum(np.abs(position - goal), axis=-1)


def maze_goal_reward(position: np.ndarray, goal: np.ndarray, reward_type: str = "dense") -> float:
    """
    Maze task term: ``exp(-||xy - goal||_2)`` (``"dense"``, gymnasium-robotics' dense maze reward) or
    ``-||xy - goal||_2`` (``"distance"``, as 2D-Navigation-Dense).

    :param position: ``(2,)`` agent position after the step
    :param goal: ``(2,)`` the (reachable) goal
    :param reward_type: ``"dense"`` or ``"distance"``
    :return: the reward term
    """
    distance = float(np.sqrt(np.sum(np.square(position - goal))))
    return float(np.exp(-distance)) if reward_type == "dense" else -distance


def control_cost(action: np.ndarray, weight: float) -> np.ndarray:
    """
    Quadratic control cost: ``weight * ||a||^2`` of the action sent to MuJoCo (after clipping and scaling).

    :param action: ``[n, n_actuators]`` the env-range actions
    :param weight: 0.05 for HalfCheetah, 0.005 for Ant, 0.1 for Humanoid
    :return: ``[n]`` the cost (subtracted from the reward)
    """
    return weight * np.sum(action * action, axis=-1)


def clipped_contact_cost(cfrc_ext: np.ndarray, weight: float, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """
    Ant contact cost: ``weight * ||clip(cfrc_ext, low, high)||^2`` over every body's external force.

    :param cfrc_ext: ``[n, n_bodies, 6]`` MuJoCo ``data.cfrc_ext`` (filled by ``mj_rnePostConstraint``)
    :param weight: 5e-4 for Ant
    :param low: lower clip bound
    :param high: upper clip bound
    :return: ``[n]`` the cost (subtracted from the reward)
    """
    clipped = np.clip(cfrc_ext, low, high).reshape(len(cfrc_ext), -1)
    return weight * np.sum(clipped * clipped, axis=-1)


def impact_cost(cfrc_ext: np.ndarray, weight: float, max_cost: float = 10.0) -> np.ndarray:
    """
    Humanoid impact cost: ``min(weight * ||cfrc_ext||^2, max_cost)``.

    :param cfrc_ext: ``[n, n_bodies, 6]`` MuJoCo ``data.cfrc_ext``
    :param weight: 5e-7 for Humanoid
    :param max_cost: upper bound of the cost
    :return: ``[n]`` the cost (subtracted from the reward)
    """
    flat = cfrc_ext.reshape(len(cfrc_ext), -1)
    return np.minimum(weight * np.sum(flat * flat, axis=-1), max_cost)


def mass_center_xy(body_mass: np.ndarray, xipos: np.ndarray) -> np.ndarray:
    """
    Centre of mass in the ground plane (gymnasium's ``mass_center`` for a batch).

    :param body_mass: ``[n_bodies]`` MuJoCo ``model.body_mass``
    :param xipos: ``[n, n_bodies, 3]`` MuJoCo ``data.xipos`` (each body's centre of mass)
    :return: ``[n, 2]`` the x, y of the centre of mass
    """
    return (np.sum(body_mass[:, None] * xipos, axis=-2) / np.sum(body_mass))[:, :2]


def heading(angle: float) -> np.ndarray:
    """:return: the unit vector ``(cos angle, sin angle)`` of a 2D heading (angle 0 is +x, pi is -x)."""
    return np.array([np.cos(angle), np.sin(angle)])
