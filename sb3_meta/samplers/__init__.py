from sb3_meta.samplers.alp_gmm import ALPGMM
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.boundary_adr import BoundaryADR
from sb3_meta.samplers.choice import Choice
from sb3_meta.samplers.discriminator import TransitionDiscriminator
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.prioritized import PrioritizedTasks
from sb3_meta.samplers.svpg import SVPG
from sb3_meta.samplers.uniform import Uniform
from sb3_meta.samplers.wrappers import (
    MetaADRTaskWrapper,
    TaskSamplerWrapper,
    UniformTaskWrapper,
    find_task_sampler_wrapper,
)

__all__ = [
    "ALPGMM",
    "SVPG",
    "BoundaryADR",
    "Choice",
    "MetaADR",
    "MetaADRTaskWrapper",
    "PrioritizedTasks",
    "TaskSampler",
    "TaskSamplerWrapper",
    "TransitionDiscriminator",
    "Uniform",
    "UniformTaskWrapper",
    "find_task_sampler_wrapper",
]
