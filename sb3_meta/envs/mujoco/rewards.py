"""Reward terms of the MuJoCo task families, as pure functions of the MuJoCo state (numpy only).

They follow pytorch-maml-rl (HalfCheetah and Ant, after rllab and ProMP) and ProMP's Humanoid-Direc-2D; each
env adds them up in its ``step`` and reports each term under gymnasium's ``info`` key.
"""

from __future__ import annotations

import numpy as np


def velocity_tracking_reward(velocity: float, target_velocity: float) -> float:
    """
    Velocity task term: ``-|v - v*|``.

    :param velocity: forward (x) velocity of the torso, its x displacement over one env step divided by ``dt``
    :param target_velocity: the task ``v*``
    :return: the reward term
    """
    return -abs(velocity - target_velocity)


def direction_reward(velocity: float | np.ndarray, direction: float | np.ndarray) -> float:
    """
    Direction task term: ``d . v`` (``d * v_x`` in 1D, ``d . v_xy`` for a 2D unit heading ``d``).

    :param velocity: the torso (or centre-of-mass) velocity, scalar or ``(2,)``
    :param direction: the direction ``d``, of the same shape
    :return: the reward term
    """
    return float(np.dot(direction, velocity))


def goal_l1_reward(position: np.ndarray, goal: np.ndarray) -> float:
    """
    Ant-Navigation task term: ``-||xy - goal||_1`` (the env adds the constant 4.0 of the reference).

    :param position: ``(2,)`` torso position after the step
    :param goal: ``(2,)`` the task
    :return: the reward term
    """
    return -float(np.abs(position - goal).sum())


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


def control_cost(action: np.ndarray, weight: float) -> float:
    """
    Quadratic control cost: ``weight * ||a||^2`` of the action sent to MuJoCo (after clipping and scaling).

    :param action: the env-range action
    :param weight: 0.05 for HalfCheetah, 0.005 for Ant, 0.1 for Humanoid
    :return: the cost (subtracted from the reward)
    """
    return weight * float(np.dot(action, action))


def clipped_contact_cost(cfrc_ext: np.ndarray, weight: float, low: float = -1.0, high: float = 1.0) -> float:
    """
    Ant contact cost: ``weight * ||clip(cfrc_ext, low, high)||^2`` over every body's external force.

    :param cfrc_ext: ``[n_bodies, 6]`` MuJoCo ``data.cfrc_ext`` (filled by ``mj_rnePostConstraint``)
    :param weight: 5e-4 for Ant
    :param low: lower clip bound
    :param high: upper clip bound
    :return: the cost (subtracted from the reward)
    """
    clipped = np.clip(cfrc_ext, low, high)
    return weight * float(np.sum(clipped * clipped))


def impact_cost(cfrc_ext: np.ndarray, weight: float, max_cost: float = 10.0) -> float:
    """
    Humanoid impact cost: ``min(weight * ||cfrc_ext||^2, max_cost)``.

    :param cfrc_ext: ``[n_bodies, 6]`` MuJoCo ``data.cfrc_ext``
    :param weight: 5e-7 for Humanoid
    :param max_cost: upper bound of the cost
    :return: the cost (subtracted from the reward)
    """
    return min(weight * float(np.sum(cfrc_ext * cfrc_ext)), max_cost)


def heading(angle: float) -> np.ndarray:
    """:return: the unit vector ``(cos angle, sin angle)`` of a 2D heading (angle 0 is +x, pi is -x)."""
    return np.array([np.cos(angle), np.sin(angle)])
