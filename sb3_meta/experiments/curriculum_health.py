"""A curriculum's health run by run: the checks for a sampler that misbehaves, from what a run folder keeps.

A learned curriculum can fail quietly: its proposals collapse onto one task, its discriminator saturates (every
reward the same, so the particles stop moving), or the returns it is rewarded by turn NaN. The report checks each
run that recorded its proposals (``curriculum.csv``) and its sampler's statistics (``progress.csv``), over the second
half of training, where a curriculum has settled:

- the share of proposals on the training box's boundary (a sampler that clips its proposals piles them there);
- the proposals' spread in the unit box (the mean over dimensions of their standard deviation, as the samplers log
  ``curriculum/task_spread``; uniform sampling gives about 0.29 in every dimension);
- the discriminator's accuracy over the last 10 iterations (Meta-ADR; 0.5 means it cannot tell pre- from
  post-adaptation trajectories);
- iterations whose post-adaptation return is not finite.

A run is flagged ``collapsed`` when the spread falls under :data:`COLLAPSE_SPREAD`, ``saturated`` when the accuracy
reaches :data:`SATURATED_ACCURACY`, ``non-finite returns`` when any return is; otherwise ``healthy``.
"""

from __future__ import annotations

import csv
import math
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_meta.common.plotting import load_curriculum_csv
from sb3_meta.experiments.tables import markdown_table

#: a spread in the unit box under this is a curriculum collapsed onto (nearly) one task
COLLAPSE_SPREAD = 0.05
#: a discriminator this accurate gives every proposal about the same reward
SATURATED_ACCURACY = 0.95
#: what the report says above the table
CURRICULUM_HEALTH_NOTE = (
    "Proposals on the training box's boundary, their spread in the unit box (uniform sampling: about 0.29) and the "
    f"discriminator's accuracy over the last 10 iterations (0.5: chance). Flagged collapsed under a spread of "
    f"{COLLAPSE_SPREAD}, saturated at an accuracy of {SATURATED_ACCURACY} or more."
)


def _column(rows: Sequence[dict[str, str]], key: str) -> np.ndarray:
    values = [float(row[key]) if row.get(key) not in (None, "") else math.nan for row in rows]
    return np.asarray(values, dtype=np.float64)


def run_health(
    proposals: Sequence[np.ndarray], progress: Sequence[dict[str, str]], box: tuple[np.ndarray, np.ndarray] | None
) -> dict[str, Any]:
    """
    :param proposals: each iteration's proposed tasks ``[n, task_dim]`` (:func:`~sb3_meta.common.plotting.load_curriculum_csv`)
    :param progress: the run's ``progress.csv`` rows
    :param box: the training box ``(low, high)``, or ``None`` where the run does not record it
    :return: ``iterations``, ``at_bound`` (share), ``spread``, ``discriminator_accuracy``, ``non_finite`` (count) and
        ``verdict``; a measure the run lacks is ``nan``
    """
    settled = [tasks for tasks in proposals[len(proposals) // 2 :] if len(tasks)]
    at_bound = spread = math.nan
    if settled and box is not None:
        low, high = (np.asarray(bound, dtype=np.float64) for bound in box)
        width = np.where(high > low, high - low, 1.0)
        tasks = np.concatenate(settled)
        on_edge = (np.abs(tasks - low) <= 1e-9 * width) | (np.abs(tasks - high) <= 1e-9 * width)
        at_bound = float(on_edge.any(axis=1).mean())
        spread = float(np.median([((t - low) / width).std(axis=0).mean() for t in settled]))
    rows = list(progress)
    accuracy = _column(rows[-10:], "curriculum/discriminator_accuracy")
    mean_accuracy = float(np.nanmean(accuracy)) if np.isfinite(accuracy).any() else math.nan
    returns = _column(rows, "rollout/post_adaptation_return")
    non_finite = int((~np.isfinite(returns)).sum()) if rows and "rollout/post_adaptation_return" in rows[0] else 0
    flags = []
    if spread < COLLAPSE_SPREAD:
        flags.append("collapsed")
    if mean_accuracy >= SATURATED_ACCURACY:
        flags.append("saturated")
    if non_finite:
        flags.append("non-finite returns")
    return {
        "iterations": len(proposals),
        "at_bound": at_bound,
        "spread": spread,
        "discriminator_accuracy": mean_accuracy,
        "non_finite": non_finite,
        "verdict": ", ".join(flags) or "healthy",
    }


def cells_health(cells: Sequence[Any]) -> list[dict[str, Any]]:
    """
    :param cells: the report's cells (:class:`~sb3_meta.experiments.aggregate.Cell`)
    :return: one row per finished run that recorded its proposals: distribution, sampler, seed and :func:`run_health`
    """
    rows = []
    for cell in cells:
        for seed, run_dir, result in zip(cell.seeds, cell.run_dirs, cell.results):
            curriculum, progress = pathlib.Path(run_dir) / "curriculum.csv", pathlib.Path(run_dir) / "progress.csv"
            if not curriculum.exists():
                continue
            training_box = result.info.get("training_box")
            box = (np.asarray(training_box[0]), np.asarray(training_box[1])) if training_box else None
            progress_rows = list(csv.DictReader(progress.open())) if progress.exists() else []
            health = run_health(load_curriculum_csv(curriculum), progress_rows, box)
            rows.append({"distribution": cell.distribution, "sampler": cell.sampler, "seed": seed, **health})
    return rows


def health_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """:return: the rows of :func:`cells_health` as a Markdown table"""

    def number(value: float, fmt: str) -> str:
        return "-" if math.isnan(value) else fmt.format(value)

    header = ["p(τ)", "sampler", "seed", "iterations", "proposals on the box's boundary", "spread (unit box)"]
    header += ["discriminator accuracy (last 10)", "non-finite returns", "verdict"]
    body = [
        [
            row["distribution"],
            row["sampler"],
            str(row["seed"]),
            str(row["iterations"]),
            number(row["at_bound"], "{:.0%}"),
            number(row["spread"], "{:.2f}"),
            number(row["discriminator_accuracy"], "{:.2f}"),
            str(row["non_finite"]),
            row["verdict"],
        ]
        for row in rows
    ]
    return markdown_table(header, body)
