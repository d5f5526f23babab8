"""The inner learners Reptile accepts: Stable-Baselines3's on-policy algorithms, by class or by name."""

from __future__ import annotations

from stable_baselines3 import A2C, PPO
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm


def inner_algorithms() -> dict[str, type[OnPolicyAlgorithm]]:
    """:return: the inner algorithms a config or the CLI can name: SB3's PPO and A2C, and sb3-contrib's TRPO"""
    from sb3_contrib import TRPO

    return {"ppo": PPO, "a2c": A2C, "trpo": TRPO}


def resolve_inner_algorithm(algorithm: object) -> type[OnPolicyAlgorithm]:
    """
    :param algorithm: an on-policy SB3 algorithm class, or its name in :func:`inner_algorithms`
    :return: the class
    :raises ValueError: for an unknown name, an off-policy algorithm (its replay buffer would be refilled from
        scratch for every task and update) or anything else
    """
    known = inner_algorithms()
    if isinstance(algorithm, str):
        if algorithm.lower() in known:
            return known[algorithm.lower()]
        if algorithm.lower() in ("sac", "td3", "ddpg", "dqn", "tqc", "crossq"):
            raise ValueError(_OFF_POLICY.format(name=algorithm.upper()))
        raise ValueError(f"Unknown inner algorithm {algorithm!r}: Reptile takes {', '.join(known)} or an on-policy SB3 class.")
    if isinstance(algorithm, type) and issubclass(algorithm, OffPolicyAlgorithm):
        raise ValueError(_OFF_POLICY.format(name=algorithm.__name__))
    if not (isinstance(algorithm, type) and issubclass(algorithm, OnPolicyAlgorithm)):
        raise ValueError(
            f"inner_algorithm must be an on-policy SB3 algorithm class such as PPO (or its name), got {algorithm!r}."
        )
    return algorithm


_OFF_POLICY = (
    "Reptile does not take off-policy inner algorithms such as {name}: their replay buffer would start empty for "
    "every task and update; use PPO, A2C or sb3-contrib's TRPO."
)
