"""Task envs on gymnasium's MuJoCo v5 envs and gymnasium-robotics' mazes (the ``[mujoco]`` extra).

Importing this package needs ``mujoco``; ``import sb3_meta`` does not, as the envs are registered by name and
their modules loaded only by ``gym.make``.
"""

from gymnasium.error import DependencyNotInstalled

MISSING_MUJOCO = 'The MuJoCo task envs need the mujoco extra: pip install "sb3-meta[mujoco]"'

try:
    import mujoco  # noqa: F401
    from gymnasium.envs.mujoco import mujoco_env  # noqa: F401
except (ImportError, DependencyNotInstalled) as error:
    raise DependencyNotInstalled(f"{MISSING_MUJOCO} ({error}).") from error

from sb3_meta.envs.mujoco.ant import AntDirectionEnv, AntNavigationEnv, AntVelocityEnv  # noqa: E402
from sb3_meta.envs.mujoco.half_cheetah import HalfCheetahDirectionEnv, HalfCheetahVelocityEnv  # noqa: E402
from sb3_meta.envs.mujoco.humanoid import HumanoidDirectionEnv  # noqa: E402

__all__ = [
    "MISSING_MUJOCO",
    "AntDirectionEnv",
    "AntNavigationEnv",
    "AntVelocityEnv",
    "HalfCheetahDirectionEnv",
    "HalfCheetahVelocityEnv",
    "HumanoidDirectionEnv",
]
