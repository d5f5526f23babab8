"""Aggregation of a sweep's finished runs: one cell per distribution x sampler, summarised over its seeds."""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_meta.common.results import AdaptationResults, merge_results
from sb3_meta.experiments.convergence import DEFAULT_WINDOW, converged_threshold, seed_converged
from sb3_meta.experiments.run_folder import is_finished
from sb3_meta.experiments.sweep_config import SweepConfig, load_sweep_config


@dataclass
class Cell:
    """
    The finished runs of one distribution x sampler.

    :param distribution: distribution label
    :param sampler: sampler label
    :param seeds: seeds with an evaluation
    :param results: their evaluations, by seed order
    :param run_dirs: their folders
    :param missing: labels of the grid's runs not finished (or without evaluation)
    """

    distribution: str
    sampler: str
    seeds: list[int]
    results: list[AdaptationResults]
    run_dirs: list[pathlib.Path]
    missing: list[str]


def collect_cells(sweep: SweepConfig, output: pathlib.Path) -> list[Cell]:
    """
    :return: one :class:`Cell` per distribution x sampler of the sweep and of its ``report.include`` experiments
        (whose folders are looked up beside ``output``: ``output.parent/<name>``), included ones first
    """
    sources: list[tuple[SweepConfig, pathlib.Path]] = []
    for name in sweep.report.get("include") or []:
        sources.append((load_sweep_config(name), output.parent / name))
    sources.append((sweep, output))
    cells: dict[tuple[str, str], Cell] = {}
    for source, root in sources:
        for run in source.runs:
            key = (run.distribution, run.sampler)
            if key not in cells:
                cells[key] = Cell(run.distribution, run.sampler, [], [], [], [])
            cell = cells[key]
            run_dir = root / run.relative_dir
            evaluation = run_dir / "evaluation.json"
            if is_finished(run_dir) and evaluation.exists():
                result = AdaptationResults.load(evaluation)
                result.info.setdefault("seed", run.seed)
                cell.seeds.append(run.seed)
                cell.results.append(result)
                cell.run_dirs.append(run_dir)
            else:
                cell.missing.append(run.label)
    return list(cells.values())


def merge_seeds(results: list[AdaptationResults]) -> AdaptationResults:
    """
    :func:`merge_results`, keeping the training box (for the red rectangle of the figures); the stds over seeds
    are ``nan`` for a single seed, which has no spread to show.
    """
    merged = merge_results(results)
    if len(results) < 2:
        merged.pre_std = np.full_like(merged.pre_std, np.nan)
        merged.post_std = np.full_like(merged.post_std, np.nan)
    if "training_box" in results[0].info:
        merged.info["training_box"] = results[0].info["training_box"]
    return merged


def mean_std(values: list[float]) -> tuple[float, float]:
    """:return: mean and std over seeds; the std is ``nan`` below two seeds (one seed has no spread to show)."""
    if not values:
        return math.nan, math.nan
    return float(np.mean(values)), float(np.std(values)) if len(values) > 1 else math.nan


def summarise(cell: Cell, report: dict[str, Any]) -> dict[str, Any]:
    """:return: the summary row of a cell (means and stds over seeds; ``nan`` where there is nothing)."""
    window = report.get("converged_window", DEFAULT_WINDOW)
    threshold = converged_threshold(report, cell.distribution)
    row: dict[str, Any] = {"distribution": cell.distribution, "sampler": cell.sampler, "seeds": len(cell.results)}
    if threshold is not None:
        flags = [seed_converged(path, threshold, window) for path in cell.run_dirs]
        row["converged"] = sum(1 for flag in flags if flag)
        row["converged_threshold"] = threshold
    for part in ("in", "out", "all"):
        values = [r.summary().get(f"{part}/post_mean") for r in cell.results]
        mean, std = mean_std([v for v in values if v is not None])
        row[f"{part}_post_mean"], row[f"{part}_post_std"] = mean, std
        # Per seed too, so that intervals and rank statistics can be computed from report.json alone.
        row[f"{part}_post_seeds"] = [None if v is None else float(v) for v in values]
    row["all_pre_mean"], row["all_pre_std"] = mean_std([float(r.pre_mean.mean()) for r in cell.results])
    row["all_gain_mean"] = mean_std([float(r.adaptation_gain.mean()) for r in cell.results])[0]
    for phase in ("pre", "post"):
        rates = [r.summary().get(f"all/{phase}_success") for r in cell.results]
        # Only where every seed's env reported success (Meta-World, the mazes): other families' reports stay as they were.
        if rates and all(rate is not None for rate in rates):
            mean, std = mean_std([float(rate) for rate in rates if rate is not None])
            row[f"all_{phase}_success_mean"], row[f"all_{phase}_success_std"] = mean, std
    # The seed-to-seed spread task by task (the paper's "variance" between seeds), averaged over tasks.
    row["task_seed_std"] = float(merge_seeds(cell.results).post_std.mean()) if cell.results else math.nan
    return row


def pool_seeds(results: list[AdaptationResults]) -> AdaptationResults:
    """All seeds' tasks as one result (for scatter plots of every task of every seed)."""
    return AdaptationResults(
        tasks=np.concatenate([r.tasks for r in results]),
        pre_mean=np.concatenate([r.pre_mean for r in results]),
        pre_std=np.concatenate([r.pre_std for r in results]),
        post_mean=np.concatenate([r.post_mean for r in results]),
        post_std=np.concatenate([r.post_std for r in results]),
        in_distribution=np.concatenate([r.in_distribution for r in results]),
    )


def negative_adaptation_points(cells: list[Cell]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """
    :param cells: cells of any distributions; those without results are skipped
    :return: sampler -> (post-adaptation return, post - pre) of every evaluated task of every seed and distribution,
        the points of :func:`~sb3_meta.experiments.paper_figures.plot_negative_adaptation`
    """
    points: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for cell in cells:
        if not cell.results:
            continue
        pooled = pool_seeds(cell.results)
        post, gain = points.get(cell.sampler, (np.empty(0), np.empty(0)))
        points[cell.sampler] = (np.concatenate([post, pooled.post_mean]), np.concatenate([gain, pooled.adaptation_gain]))
    return points
