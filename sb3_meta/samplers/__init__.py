from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.choice import Choice
from sb3_meta.samplers.discriminator import TransitionDiscriminator
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.svpg import SVPG
from sb3_meta.samplers.uniform import Uniform
from sb3_meta.samplers.wrappers import (
    MetaADRTaskWrapper,
    TaskSamplerWrapper,
    UniformTaskWrapper,
    find_task_sampler_wrapper,
)

__all__ = [
    "SVPG",
    "Choice",
    "MetaADR",
    "MetaADRTaskWrapper",
    "TaskSampler",
    "TaskSamplerWrapper",
    "TransitionDiscriminator",
    "Uniform",
    "UniformTaskWrapper",
    "find_task_sampler_wrapper",
]
