"""Gymnasium registration of sb3-meta's task envs, by entry-point string so that no MuJoCo or Meta-World import
happens here."""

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

#: Meta-World's ML1 environment names (``metaworld.ML1.ENV_NAMES`` of metaworld 3.1.1, in its order; a test checks the
#: list against the installed metaworld), each registered as ``sb3_meta/MetaWorld-<name>``
METAWORLD_ENV_NAMES: tuple[str, ...] = (
    "assembly-v3",
    "basketball-v3",
    "bin-picking-v3",
    "box-close-v3",
    "button-press-topdown-v3",
    "button-press-topdown-wall-v3",
    "button-press-v3",
    "button-press-wall-v3",
    "coffee-button-v3",
    "coffee-pull-v3",
    "coffee-push-v3",
    "dial-turn-v3",
    "disassemble-v3",
    "door-close-v3",
    "door-lock-v3",
    "door-open-v3",
    "door-unlock-v3",
    "hand-insert-v3",
    "drawer-close-v3",
    "drawer-open-v3",
    "faucet-open-v3",
    "faucet-close-v3",
    "hammer-v3",
    "handle-press-side-v3",
    "handle-press-v3",
    "handle-pull-side-v3",
    "handle-pull-v3",
    "lever-pull-v3",
    "pick-place-wall-v3",
    "pick-out-of-hole-v3",
    "pick-place-v3",
    "plate-slide-v3",
    "plate-slide-side-v3",
    "plate-slide-back-v3",
    "plate-slide-back-side-v3",
    "peg-insert-side-v3",
    "peg-unplug-side-v3",
    "soccer-v3",
    "stick-push-v3",
    "stick-pull-v3",
    "push-v3",
    "push-wall-v3",
    "push-back-v3",
    "reach-v3",
    "reach-wall-v3",
    "shelf-place-v3",
    "sweep-into-v3",
    "sweep-v3",
    "window-open-v3",
    "window-close-v3",
)
#: Meta-World's episode length (``max_path_length``), the horizon of its families
METAWORLD_HORIZON = 500
#: the metaworld release sb3-meta's mujoco-4 fix was checked on
METAWORLD_VERSION = "3.1.1"
#: its install beside sb3-meta's mujoco: metaworld pins ``mujoco==3.3.0``, which no extra can override
METAWORLD_INSTALL = f"pip install --no-deps metaworld=={METAWORLD_VERSION}"
#: env id -> Meta-World name; all need metaworld (:data:`METAWORLD_INSTALL`)
METAWORLD_TASK_ENVS: dict[str, str] = {f"sb3_meta/MetaWorld-{name}": name for name in METAWORLD_ENV_NAMES}


def register_envs() -> None:
    """Register the MuJoCo, maze and Meta-World task envs with gymnasium (idempotent); ``sb3_meta`` registers
    Navigation2D itself."""
    for env_id, entry_point in MUJOCO_TASK_ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=DEFAULT_HORIZON,
                kwargs=dict(MUJOCO_TASK_ENV_KWARGS.get(env_id, {})),
            )
    for env_id, name in METAWORLD_TASK_ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="sb3_meta.envs.metaworld:MetaWorldTaskEnv",
                max_episode_steps=METAWORLD_HORIZON,
                kwargs={"env_name": name},
            )
