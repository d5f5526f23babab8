"""Evaluation of trained models (needs the algorithm, so it sits above ``sb3_meta.maml``)."""

from sb3_meta.evaluation.adaptation import evaluate_adaptation
from sb3_meta.evaluation.callbacks import MetaEvalCallback

__all__ = ["MetaEvalCallback", "evaluate_adaptation"]
