"""Reptile with Stable-Baselines3's own on-policy algorithms as the inner learner."""

from sb3_meta.reptile.inner_algorithms import inner_algorithms
from sb3_meta.reptile.meta_update import reptile_direction
from sb3_meta.reptile.parallel import InnerLearnerError
from sb3_meta.reptile.reptile import Reptile

__all__ = ["InnerLearnerError", "Reptile", "inner_algorithms", "reptile_direction"]
