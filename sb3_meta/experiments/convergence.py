"""The package's one definition of a converged seed: its text, the test of a run folder, and its settings in a report.

The paper's "3 of 5 seeds converge" comes with no definition; this is the one every count of the package uses (the
sweep reports' ``converged`` columns and claims). A report's ``converged_threshold`` (a number, or one per
distribution label) and ``converged_window`` set it.
"""

from __future__ import annotations

import csv
import pathlib
from typing import Any

import numpy as np

#: the one definition of "converged"; see :func:`seed_converged`
CONVERGED_DEFINITION = (
    "a seed converged when its post-adaptation return on its training tasks, averaged over its last {window} "
    "meta-iterations (progress.csv, rollout/post_adaptation_return), is at least the threshold of its training "
    "distribution ({thresholds})"
)
POST_RETURN_KEY = "rollout/post_adaptation_return"
#: meta-iterations averaged when a report does not set ``converged_window``
DEFAULT_WINDOW = 10


def final_training_return(run_dir: pathlib.Path, window: int) -> float | None:
    """:return: the mean post-adaptation training return of a run's last ``window`` meta-iterations, if logged."""
    path = run_dir / "progress.csv"
    if not path.exists():
        return None
    with open(path, newline="") as handle:
        values = [row.get(POST_RETURN_KEY) for row in csv.DictReader(handle)]
    numbers = [float(v) for v in values if v not in (None, "")]
    return float(np.mean(numbers[-window:])) if numbers else None


def seed_converged(run_dir: pathlib.Path, threshold: float, window: int = DEFAULT_WINDOW) -> bool | None:
    """:return: whether the run converged, as :data:`CONVERGED_DEFINITION` says (``None``: nothing logged)."""
    value = final_training_return(run_dir, window)
    return None if value is None else bool(value >= threshold)


def converged_threshold(report: dict[str, Any], distribution: str) -> float | None:
    """:return: the threshold a report's settings give the runs of ``distribution`` (``None``: no threshold set)."""
    threshold = report.get("converged_threshold")
    if isinstance(threshold, dict):
        value = threshold.get(distribution)
        return None if value is None else float(value)
    return None if threshold is None else float(threshold)


def describe_convergence(report: dict[str, Any], distributions: list[str]) -> str:
    """:return: :data:`CONVERGED_DEFINITION` with a report's window and the threshold of each of ``distributions``."""
    return CONVERGED_DEFINITION.format(
        window=report.get("converged_window", DEFAULT_WINDOW),
        thresholds=", ".join(f"{label}: {converged_threshold(report, label)}" for label in distributions)
        if report.get("converged_threshold") is not None
        else "no threshold set, so no counts",
    )
