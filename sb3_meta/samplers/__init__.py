from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.uniform import Uniform
from sb3_meta.samplers.wrappers import TaskSamplerWrapper, UniformTaskWrapper, find_task_sampler_wrapper

__all__ = ["TaskSampler", "TaskSamplerWrapper", "Uniform", "UniformTaskWrapper", "find_task_sampler_wrapper"]
