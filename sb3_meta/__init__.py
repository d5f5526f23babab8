"""sb3-meta: gradient-based meta-reinforcement learning with learned task curricula for Stable-Baselines3."""

import os

import gymnasium as gym

from sb3_meta.common.callbacks import (
    IterationPrinter,
    MetaCheckpointCallback,
    MetaProgressBarCallback,
    StopTrainingOnMaxIterations,
)
from sb3_meta.common.episodes import EpisodeBatch
from sb3_meta.common.results import AdaptationResults, merge_results, task_grid
from sb3_meta.common.threads import AdaptiveThreads
from sb3_meta.envs.registration import register_envs
from sb3_meta.evaluation import (
    CurriculumDiagnosticsCallback,
    FixedTasksCallback,
    MetaEvalCallback,
    TaskLearningCurves,
    evaluate_adaptation,
)
from sb3_meta.maml import MAML, MetaPolicy
from sb3_meta.reptile import Reptile
from sb3_meta.samplers import (
    ALPGMM,
    BoundaryADR,
    Choice,
    MetaADR,
    MetaADRTaskWrapper,
    PrioritizedTasks,
    TaskSampler,
    TaskSamplerWrapper,
    Uniform,
    UniformTaskWrapper,
)

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

if "sb3_meta/Navigation2D-v0" not in gym.registry:
    gym.register(id="sb3_meta/Navigation2D-v0", entry_point="sb3_meta.envs.navigation:Navigation2DEnv")
register_envs()

__all__ = [
    "Reptile",
    "ALPGMM",
    "MAML",
    "AdaptationResults",
    "AdaptiveThreads",
    "BoundaryADR",
    "Choice",
    "CurriculumDiagnosticsCallback",
    "EpisodeBatch",
    "FixedTasksCallback",
    "IterationPrinter",
    "MetaADR",
    "MetaADRTaskWrapper",
    "MetaCheckpointCallback",
    "MetaEvalCallback",
    "MetaPolicy",
    "MetaProgressBarCallback",
    "PrioritizedTasks",
    "StopTrainingOnMaxIterations",
    "TaskLearningCurves",
    "TaskSampler",
    "TaskSamplerWrapper",
    "Uniform",
    "UniformTaskWrapper",
    "__version__",
    "evaluate_adaptation",
    "merge_results",
    "task_grid",
]
