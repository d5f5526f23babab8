"""Evaluation of trained models (needs the algorithm, so it sits above ``sb3_meta.maml``)."""

from sb3_meta.evaluation.adaptation import evaluate_adaptation
from sb3_meta.evaluation.callbacks import MetaEvalCallback
from sb3_meta.evaluation.curriculum_diagnostics import CurriculumDiagnosticsCallback
from sb3_meta.evaluation.fixed_tasks import FixedTasksCallback
from sb3_meta.evaluation.learning_curves import TaskLearningCurves
from sb3_meta.evaluation.video import AdaptationVideo, configure_headless_rendering, record_adaptation

__all__ = [
    "AdaptationVideo",
    "CurriculumDiagnosticsCallback",
    "FixedTasksCallback",
    "MetaEvalCallback",
    "TaskLearningCurves",
    "configure_headless_rendering",
    "evaluate_adaptation",
    "record_adaptation",
]
