"""The report's tables: CSV files and Markdown of the summary rows, of every evaluation task, and of chosen tasks."""

from __future__ import annotations

import csv
import math
import pathlib
from typing import Any

import numpy as np

from sb3_meta.common.statistics import (
    MIN_VALUES_FOR_INTERVAL,
    MIN_VALUES_FOR_IQM,
    difference_interval,
    interquartile_mean,
    mean_interval,
    probability_of_improvement,
    verdict,
)
from sb3_meta.experiments.aggregate import Cell, merge_seeds

#: the sampler a report compares the others with, when it has runs
DEFAULT_BASELINE = "uniform"


def format_mean_std(mean: float, std: float | None = None) -> str:
    """:return: ``mean ± std`` to two decimals, the mean alone without a std, ``-`` for no value (``nan``)."""
    if math.isnan(mean):
        return "-"
    return f"{mean:.2f}" if std is None or math.isnan(std) else f"{mean:.2f} ± {std:.2f}"


def no_interval_note(n_values: int) -> str:
    """
    :param n_values: seeds behind an interval (for a difference, the fewer of its two sides)
    :return: why there is no interval, for the ``.md`` cell and the ``.csv`` note column alike; ``""`` when there is one
    """
    if n_values >= MIN_VALUES_FOR_INTERVAL:
        return ""
    return f"no interval: {n_values} seed{'s' if n_values != 1 else ''}, needs {MIN_VALUES_FOR_INTERVAL}"


def write_csv(path: pathlib.Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` with the columns of all of them, in the order they first appear."""
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns)
        writer.writeheader()
        writer.writerows(rows)


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """:return: a Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """:return: the summary rows (:func:`~sb3_meta.experiments.aggregate.summarise`) as a Markdown table."""
    header = ["p(τ)", "sampler", "seeds", "converged", "in-distribution post", "out-of-distribution post", "all tasks post"]
    header += ["all tasks pre", "task seed std"]
    with_success = any("all_post_success_mean" in row for row in rows)
    if with_success:
        header += ["success pre", "success post"]
    body = []
    for row in rows:
        converged = f"{row['converged']}/{row['seeds']}" if "converged" in row else "-"
        cells = [row["distribution"], row["sampler"], str(row["seeds"]), converged]
        cells += [format_mean_std(row[f"{part}_post_mean"], row[f"{part}_post_std"]) for part in ("in", "out", "all")]
        cells += [format_mean_std(row["all_pre_mean"], row["all_pre_std"]), format_mean_std(row["task_seed_std"])]
        if with_success:
            cells += [
                format_mean_std(row.get(f"all_{phase}_success_mean", math.nan), row.get(f"all_{phase}_success_std"))
                for phase in ("pre", "post")
            ]
        body.append(cells)
    return markdown_table(header, body)


def comparison_rows(rows: list[dict[str, Any]], baseline: str = DEFAULT_BASELINE) -> list[dict[str, Any]]:
    """
    The rliable-style comparison (Agarwal et al. 2021) of each cell's post-adaptation returns over seeds, per part of
    the evaluation tasks (in / out of the training distribution, all): the mean with its 95% bootstrap interval, the
    interquartile mean (with at least :data:`~sb3_meta.common.statistics.MIN_VALUES_FOR_IQM` seeds), and against
    ``baseline``'s cell of the same distribution the probability of improvement, the 95% interval of the difference
    and its verdict ("better" / "worse" only when the interval excludes zero). ``ci_note`` and ``difference_note``
    say why an interval is missing (:func:`no_interval_note`; empty when there is one).

    :param rows: the summary rows, with their per-seed values (``<part>_post_seeds``)
    :param baseline: the sampler label compared with
    """
    by_cell = {(row["distribution"], row["sampler"]): row for row in rows}
    out = []
    for row in rows:
        for part in ("in", "out", "all"):
            values = [v for v in row.get(f"{part}_post_seeds", []) if v is not None]
            if not values:
                continue
            interval = mean_interval(values)
            entry: dict[str, Any] = {
                "distribution": row["distribution"],
                "sampler": row["sampler"],
                "tasks": part,
                "seeds": len(values),
                "mean": interval.estimate,
                "ci_low": interval.low,
                "ci_high": interval.high,
                "ci_note": no_interval_note(len(values)),
                "iqm": interquartile_mean(values) if len(values) >= MIN_VALUES_FOR_IQM else math.nan,
            }
            other = by_cell.get((row["distribution"], baseline))
            theirs = [v for v in (other or {}).get(f"{part}_post_seeds", []) if v is not None]
            if row["sampler"] != baseline and theirs:
                difference = difference_interval(values, theirs)
                entry.update(
                    probability_of_improvement=probability_of_improvement(values, theirs),
                    difference=difference.estimate,
                    difference_low=difference.low,
                    difference_high=difference.high,
                    difference_note=no_interval_note(min(len(values), len(theirs))),
                    verdict=verdict(difference),
                )
            out.append(entry)
    return out


def comparison_markdown(rows: list[dict[str, Any]], baseline: str = DEFAULT_BASELINE) -> str:
    """:return: :func:`comparison_rows` as a Markdown table"""

    def number(value: Any) -> str:
        return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.2f}"

    def interval(low: Any, high: Any, note: str) -> str:
        return f"({note})" if note else f"[{low:.2f}, {high:.2f}]"

    header = ["p(τ)", "sampler", "tasks", "seeds", "mean", "95% CI", "IQM", f"P(> {baseline})"]
    header += [f"difference to {baseline} [95% CI]", "verdict"]
    body = []
    for row in rows:
        difference = "-"
        if "difference" in row:
            difference_ci = interval(row["difference_low"], row["difference_high"], row["difference_note"])
            difference = f"{row['difference']:.2f} {difference_ci}"
        body.append(
            [row["distribution"], row["sampler"], row["tasks"], str(row["seeds"]), number(row["mean"])]
            + [interval(row["ci_low"], row["ci_high"], row["ci_note"]), number(row["iqm"])]
            + [number(row.get("probability_of_improvement"))]
            + [difference, row.get("verdict", "-")]
        )
    return markdown_table(header, body)


def task_rows(cells: list[Cell]) -> list[dict[str, Any]]:
    """:return: one row per evaluation task of each cell with results: pre/post mean and std over seeds, gain."""
    rows = []
    for cell in cells:
        if not cell.results:
            continue
        merged = merge_seeds(cell.results)
        for index, task in enumerate(merged.tasks):
            row: dict[str, Any] = {"distribution": cell.distribution, "sampler": cell.sampler}
            row.update({f"task_{i}": float(v) for i, v in enumerate(task)})
            row.update(
                in_distribution=int(merged.in_distribution[index]),
                seeds=len(cell.results),
                pre_mean=float(merged.pre_mean[index]),
                pre_std=float(merged.pre_std[index]),
                post_mean=float(merged.post_mean[index]),
                post_std=float(merged.post_std[index]),
                gain_mean=float(merged.adaptation_gain[index]),
            )
            rows.append(row)
    return rows


def task_table(cells: list[Cell], tasks: np.ndarray, labels: list[str]) -> tuple[list[dict[str, Any]], str]:
    """:return: a Tables 1-2 layout (rows: cells; columns: tasks; post-adaptation mean +- std over seeds)."""
    csv_rows, md_rows = [], []
    for cell in cells:
        row: dict[str, Any] = {"distribution": cell.distribution, "sampler": cell.sampler, "seeds": len(cell.results)}
        cells_md = []
        merged = merge_seeds(cell.results) if cell.results else None
        for task, label in zip(tasks, labels):
            mean = std = math.nan
            if merged is not None:
                match = np.flatnonzero(np.all(np.isclose(merged.tasks, task, atol=1e-6), axis=1))
                if len(match) == 0:
                    raise ValueError(f"Table task {task.tolist()} is not an evaluation task; add it to evaluation.tasks.")
                mean, std = float(merged.post_mean[match[0]]), float(merged.post_std[match[0]])
            row[f"{label} mean"], row[f"{label} std"] = mean, std
            cells_md.append(format_mean_std(mean, std))
        csv_rows.append(row)
        md_rows.append([cell.distribution, cell.sampler, *cells_md])
    return csv_rows, markdown_table(["p(τ)", "sampler", *labels], md_rows)
