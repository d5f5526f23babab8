"""Gymnasium registration of sb3-meta's task envs, by entry-point string so that no MuJoCo import happens here."""

from __future__ import annotations

import gymnasium as gym

#: horizon of every registered task env (the reference configs' 100); ``gym.make(id, max_episode_steps=n)`` changes it
DEFAULT_HORIZON = 100

#: env id -> entry point; all need the ``[mujoco]`` extra
MUJOCO_TASK_ENVS: dict[str, str] = {
    "sb3_meta/HalfCheetahVelocity-v0": "sb3_meta.envs.mujoco.half_cheetah:HalfCheetahVelocityEnv",
    "sb3_meta/HalfCheetahDirection-v0": "sb3_meta.envs.mujoco.half_cheetah:HalfCheetahDirectionEnv",
    "sb3_meta/AntVelocity-v0": "sb3_meta.envs.mujoco.ant:AntVelocityEnv",
    "sb3_meta/AntDirection-v0": "sb3_meta.envs.mujoco.ant:AntDirectionEnv",
    "sb3_meta/AntDirection2D-v0": "sb3_meta.envs.mujoco.ant:AntDirectionEnv",
    "sb3_meta/AntNavigation-v0": "sb3_meta.envs.mujoco.ant:AntNavigationEnv",
    "sb3_meta/HumanoidDirection-v0": "sb3_meta.envs.mujoco.humanoid:HumanoidDirectionEnv",
    "sb3_meta/PointMaze-v0": "sb3_meta.envs.mujoco.maze:PointMazeTaskEnv",
    "sb3_meta/AntMaze-v0": "sb3_meta.envs.mujoco.maze:AntMazeTaskEnv",
}

#: constructor arguments of the ids that are variants of another id's env
MUJOCO_TASK_ENV_KWARGS: dict[str, dict[str, object]] = {"sb3_meta/AntDirection2D-v0": {"planar": True}}


def register_envs() -> None:
    """Register the MuJoCo and maze task envs with gymnasium (idempotent); ``sb3_meta`` registers Navigation2D itself."""
    for env_id, entry_point in MUJOCO_TASK_ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=DEFAULT_HORIZON,
                kwargs=dict(MUJOCO_TASK_ENV_KWARGS.get(env_id, {})),
            )
