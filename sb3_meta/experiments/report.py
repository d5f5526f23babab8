"""Aggregation of a sweep: tables (CSV and Markdown), converged counts, claims with verdicts, and the figures.

What the report reads: each finished run's ``evaluation.json`` (the final policy, adapted on the evaluation tasks),
``progress.csv`` (for convergence) and ``curriculum.csv``. What it writes, into ``OUTPUT/report/``:

- ``summary.csv`` / ``.md``: per distribution x sampler, seeds, converged seeds, in-distribution,
  out-of-distribution and all-task post-adaptation means (mean +- std over seeds), pre-adaptation mean, gain;
- ``tasks.csv``: every evaluation task, per distribution x sampler: pre/post mean and std over seeds;
- ``table_<name>.csv`` / ``.md``: the paper's Tables 1-2 layout (rows: distributions x samplers; columns: chosen
  tasks; cells: post-adaptation mean +- std over seeds);
- ``claims.md``: each claim of the config, what was measured, and a verdict;
- figures: ``heatmaps.png`` (Fig. 2/3: rows distributions, columns samplers, mean over seeds) or ``curves.png``
  (Fig. 5/7) for 1D tasks, ``seeds_<sampler>.png`` (per-seed panels), ``negative_adaptation_<sampler>.png``
  (Fig. 8), ``curriculum_<sampler>.png``;
- ``report.md`` (all of it) and ``report.json`` (the numbers).

Report settings (the config's ``report:`` mapping): ``converged_threshold`` (a number, or one per distribution
label), ``converged_window`` (default 10), ``tables`` (``[{name, tasks, labels}]``), ``include`` (other package
experiments whose runs sit beside this sweep's folder, e.g. the uniform baseline of a Meta-ADR experiment),
``claims`` (see :func:`judge_claims`).
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
import sys
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
from gymnasium import spaces
from matplotlib.figure import Figure

from sb3_meta.common.plotting import (
    load_curriculum_csv,
    plot_curriculum,
    plot_negative_adaptation,
    plot_task_curve,
    plot_task_heatmap,
)
from sb3_meta.common.results import AdaptationResults, merge_results
from sb3_meta.experiments.config import ConfigError
from sb3_meta.experiments.sweep import FINISHED_FILE, SweepConfig, default_output, load_sweep_config

#: the one definition of "converged" (the paper's "3 of 5 seeds converge" has none); see :func:`seed_converged`
CONVERGED_DEFINITION = (
    "a seed converged when its post-adaptation return on its training tasks, averaged over its last {window} "
    "meta-iterations (progress.csv, rollout/post_adaptation_return), is at least the threshold of its training "
    "distribution ({thresholds})"
)
POST_RETURN_KEY = "rollout/post_adaptation_return"
_REPORT_KEYS = {"converged_threshold", "converged_window", "tables", "include", "claims"}
_CLAIM_KINDS = {"converged", "better", "lower_seed_std"}
_METRICS = {"in_post_mean", "out_post_mean", "all_post_mean"}


def _fail(source: str, key: str, message: str) -> ConfigError:
    return ConfigError(source, f"report.{key}", message)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_report_config(sweep: SweepConfig) -> None:
    """Check the ``report:`` settings of an experiment config; :raises ConfigError: naming the file and key."""
    report, source = sweep.report, sweep.source
    unknown = sorted(set(report) - _REPORT_KEYS)
    if unknown:
        raise _fail(source, unknown[0], f"unknown key (known: {', '.join(sorted(_REPORT_KEYS))})")
    labels = [label for label, *_ in sweep.distributions]
    threshold = report.get("converged_threshold")
    if isinstance(threshold, dict):
        missing = [label for label in labels if label not in threshold]
        extra = sorted(set(threshold) - set(labels))
        if missing or extra or not all(_is_number(v) for v in threshold.values()):
            raise _fail(source, "converged_threshold", f"needs one number per distribution {labels}, got {threshold!r}")
    elif threshold is not None and not _is_number(threshold):
        raise _fail(source, "converged_threshold", f"expected a number or one per distribution, got {threshold!r}")
    window = report.get("converged_window", 10)
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise _fail(source, "converged_window", f"expected an integer >= 1, got {window!r}")
    task_dim = sweep.runs[0].config.evaluation.task_array(1).shape[1] if sweep.runs[0].config.evaluation else None
    _check_tables(source, report.get("tables") or [], task_dim)
    include = report.get("include") or []
    if not isinstance(include, list) or not all(isinstance(name, str) for name in include):
        raise _fail(source, "include", f"expected a list of experiment names, got {include!r}")
    _check_claims(source, report.get("claims") or [], threshold is not None)


def _check_tables(source: str, tables: list[Any], task_dim: int | None) -> None:
    for index, table in enumerate(tables):
        key = f"tables[{index}]"
        if not isinstance(table, dict) or set(table) - {"name", "tasks", "labels"} or not {"name", "tasks"} <= set(table):
            raise _fail(source, key, f"expected {{name, tasks, labels}}, got {table!r}")
        tasks = table["tasks"]
        if not isinstance(tasks, list) or not tasks or not all(isinstance(t, list) and all(map(_is_number, t)) for t in tasks):
            raise _fail(source, f"{key}.tasks", f"expected a list of tasks (lists of numbers), got {tasks!r}")
        if task_dim is not None and any(len(t) != task_dim for t in tasks):
            raise _fail(source, f"{key}.tasks", f"tasks must have {task_dim} values like the evaluation tasks, got {tasks!r}")
        labels = table.get("labels")
        if labels is not None and (not isinstance(labels, list) or len(labels) != len(tasks)):
            raise _fail(source, f"{key}.labels", f"expected one label per task ({len(tasks)}), got {labels!r}")


def _check_claims(source: str, claims: list[Any], has_threshold: bool) -> None:
    needed = {
        "converged": {"distribution", "sampler", "expected"},
        "better": {"sampler", "baseline", "metric"},
        "lower_seed_std": {"sampler", "baseline"},
    }
    for index, claim in enumerate(claims):
        key = f"claims[{index}]"
        if not isinstance(claim, dict) or "claim" not in claim or claim.get("kind") not in _CLAIM_KINDS:
            raise _fail(source, key, f"expected {{claim: text, kind: one of {sorted(_CLAIM_KINDS)}, ...}}, got {claim!r}")
        missing = sorted(needed[claim["kind"]] - set(claim))
        if missing:
            raise _fail(source, key, f"a {claim['kind']!r} claim needs {missing[0]!r}")
        if claim["kind"] == "better" and claim["metric"] not in _METRICS:
            raise _fail(source, f"{key}.metric", f"expected one of {sorted(_METRICS)}, got {claim['metric']!r}")
        if claim["kind"] == "converged" and not has_threshold:
            raise _fail(source, key, "a 'converged' claim needs report.converged_threshold")


def _threshold(report: dict[str, Any], distribution: str) -> float | None:
    threshold = report.get("converged_threshold")
    if isinstance(threshold, dict):
        value = threshold.get(distribution)
        return None if value is None else float(value)
    return None if threshold is None else float(threshold)


def final_training_return(run_dir: pathlib.Path, window: int) -> float | None:
    """:return: the mean post-adaptation training return of a run's last ``window`` meta-iterations, if logged."""
    path = run_dir / "progress.csv"
    if not path.exists():
        return None
    with open(path, newline="") as handle:
        values = [row.get(POST_RETURN_KEY) for row in csv.DictReader(handle)]
    numbers = [float(v) for v in values if v not in (None, "")]
    return float(np.mean(numbers[-window:])) if numbers else None


def seed_converged(run_dir: pathlib.Path, threshold: float, window: int = 10) -> bool | None:
    """:return: whether the run converged, as :data:`CONVERGED_DEFINITION` says (``None``: nothing logged)."""
    value = final_training_return(run_dir, window)
    return None if value is None else bool(value >= threshold)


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
            if (run_dir / FINISHED_FILE).exists() and evaluation.exists():
                result = AdaptationResults.load(evaluation)
                result.info.setdefault("seed", run.seed)
                cell.seeds.append(run.seed)
                cell.results.append(result)
                cell.run_dirs.append(run_dir)
            else:
                cell.missing.append(run.label)
    return list(cells.values())


def _merge(results: list[AdaptationResults]) -> AdaptationResults:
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


def _mean_std(values: list[float]) -> tuple[float, float]:
    """:return: mean and std over seeds; the std is ``nan`` below two seeds (one seed has no spread to show)."""
    if not values:
        return math.nan, math.nan
    return float(np.mean(values)), float(np.std(values)) if len(values) > 1 else math.nan


def _fmt(mean: float, std: float | None = None) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:.2f}" if std is None or math.isnan(std) else f"{mean:.2f} ± {std:.2f}"


def summarise(cell: Cell, report: dict[str, Any]) -> dict[str, Any]:
    """:return: the summary row of a cell (means and stds over seeds; ``nan`` where there is nothing)."""
    window = report.get("converged_window", 10)
    threshold = _threshold(report, cell.distribution)
    row: dict[str, Any] = {"distribution": cell.distribution, "sampler": cell.sampler, "seeds": len(cell.results)}
    if threshold is not None:
        flags = [seed_converged(path, threshold, window) for path in cell.run_dirs]
        row["converged"] = sum(1 for flag in flags if flag)
        row["converged_threshold"] = threshold
    for part in ("in", "out", "all"):
        values = [r.summary().get(f"{part}/post_mean") for r in cell.results]
        mean, std = _mean_std([v for v in values if v is not None])
        row[f"{part}_post_mean"], row[f"{part}_post_std"] = mean, std
    row["all_pre_mean"], row["all_pre_std"] = _mean_std([float(r.pre_mean.mean()) for r in cell.results])
    row["all_gain_mean"] = _mean_std([float(r.adaptation_gain.mean()) for r in cell.results])[0]
    # The seed-to-seed spread task by task (the paper's "variance" between seeds), averaged over tasks.
    row["task_seed_std"] = float(_merge(cell.results).post_std.mean()) if cell.results else math.nan
    return row


def _write_csv(path: pathlib.Path, rows: list[dict[str, Any]]) -> None:
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns)
        writer.writeheader()
        writer.writerows(rows)


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _summary_markdown(rows: list[dict[str, Any]]) -> str:
    header = ["p(τ)", "sampler", "seeds", "converged", "in-distribution post", "out-of-distribution post", "all tasks post"]
    header += ["all tasks pre", "task seed std"]
    body = []
    for row in rows:
        converged = f"{row['converged']}/{row['seeds']}" if "converged" in row else "-"
        body.append(
            [row["distribution"], row["sampler"], str(row["seeds"]), converged]
            + [_fmt(row[f"{part}_post_mean"], row[f"{part}_post_std"]) for part in ("in", "out", "all")]
            + [_fmt(row["all_pre_mean"], row["all_pre_std"]), _fmt(row["task_seed_std"])]
        )
    return _markdown(header, body)


def _task_rows(cells: list[Cell]) -> list[dict[str, Any]]:
    rows = []
    for cell in cells:
        if not cell.results:
            continue
        merged = _merge(cell.results)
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


def _table(cells: list[Cell], tasks: np.ndarray, labels: list[str]) -> tuple[list[dict[str, Any]], str]:
    """:return: a Tables 1-2 layout (rows: cells; columns: tasks; post-adaptation mean +- std over seeds)."""
    csv_rows, md_rows = [], []
    for cell in cells:
        row: dict[str, Any] = {"distribution": cell.distribution, "sampler": cell.sampler, "seeds": len(cell.results)}
        cells_md = []
        merged = _merge(cell.results) if cell.results else None
        for task, label in zip(tasks, labels):
            mean = std = math.nan
            if merged is not None:
                match = np.flatnonzero(np.all(np.isclose(merged.tasks, task, atol=1e-6), axis=1))
                if len(match) == 0:
                    raise ValueError(f"Table task {task.tolist()} is not an evaluation task; add it to evaluation.tasks.")
                mean, std = float(merged.post_mean[match[0]]), float(merged.post_std[match[0]])
            row[f"{label} mean"], row[f"{label} std"] = mean, std
            cells_md.append(_fmt(mean, std))
        csv_rows.append(row)
        md_rows.append([cell.distribution, cell.sampler, *cells_md])
    return csv_rows, _markdown(["p(τ)", "sampler", *labels], md_rows)


def _pool(results: list[AdaptationResults]) -> AdaptationResults:
    """All seeds' tasks as one result (for scatter plots of every task of every seed)."""
    return AdaptationResults(
        tasks=np.concatenate([r.tasks for r in results]),
        pre_mean=np.concatenate([r.pre_mean for r in results]),
        pre_std=np.concatenate([r.pre_std for r in results]),
        post_mean=np.concatenate([r.post_mean for r in results]),
        post_std=np.concatenate([r.post_std for r in results]),
        in_distribution=np.concatenate([r.in_distribution for r in results]),
    )


def _grid(cells: list[Cell]) -> tuple[list[str], list[str], dict[tuple[str, str], Cell]]:
    distributions = list(dict.fromkeys(c.distribution for c in cells))
    samplers = list(dict.fromkeys(c.sampler for c in cells))
    return distributions, samplers, {(c.distribution, c.sampler): c for c in cells}


def write_figures(cells: list[Cell], folder: pathlib.Path) -> list[pathlib.Path]:
    """Draw the report's figures from the cells with results; :return: their paths."""
    done = [c for c in cells if c.results]
    if not done:
        return []
    distributions, samplers, by_key = _grid(done)
    task_dim = done[0].results[0].tasks.shape[1]
    paths: list[pathlib.Path] = []
    complete = [d for d in distributions if all((d, s) in by_key for s in samplers)]
    if task_dim == 2 and complete:
        grid = [[_merge(by_key[(d, s)].results) for s in samplers] for d in complete]
        # Two lines: a sampler name beside a distribution label is wider than a panel.
        titles = [[f"{s}\n{d}, {len(by_key[(d, s)].results)} seeds" for s in samplers] for d in complete]
        paths.append(folder / "heatmaps.png")
        plot_task_heatmap(grid, titles=titles, path=paths[-1])
    elif task_dim == 1:
        figure = Figure(figsize=(5.5 * len(distributions), 3.8), layout="constrained")
        for index, distribution in enumerate(distributions):
            present = [s for s in samplers if (distribution, s) in by_key]
            ax = figure.add_subplot(1, len(distributions), index + 1)
            plot_task_curve([_merge(by_key[(distribution, s)].results) for s in present], labels=present, ax=ax)
            ax.set_title(distribution)
        paths.append(folder / "curves.png")
        figure.savefig(paths[-1], bbox_inches="tight", dpi=150)
    for sampler in samplers:
        rows = [by_key[(d, sampler)] for d in distributions if (d, sampler) in by_key]
        n_seeds = max(len(c.results) for c in rows)
        if task_dim == 2:
            # Per-seed panels need equal-length rows: a distribution with fewer finished seeds is left out.
            full = [c for c in rows if len(c.results) == n_seeds]
            paths.append(folder / f"seeds_{sampler}.png")
            plot_task_heatmap(
                [c.results for c in full],
                titles=[[f"{c.distribution}, seed {seed}" for seed in c.seeds] for c in full],
                path=paths[-1],
            )
        elif task_dim == 1:
            figure = Figure(figsize=(5.5 * len(rows), 3.8), layout="constrained")
            for index, cell in enumerate(rows):
                ax = figure.add_subplot(1, len(rows), index + 1)
                plot_task_curve(cell.results, labels=[f"seed {s}" for s in cell.seeds], ax=ax)
                ax.set_title(f"{cell.distribution}, {sampler}")
            paths.append(folder / f"seeds_{sampler}.png")
            figure.savefig(paths[-1], bbox_inches="tight", dpi=150)
        paths.append(folder / f"negative_adaptation_{sampler}.png")
        plot_negative_adaptation([_pool(c.results) for c in rows], labels=[c.distribution for c in rows], path=paths[-1])
        curricula = [(c, [p / "curriculum.csv" for p in c.run_dirs]) for c in rows]
        curricula = [(c, files) for c, files in curricula if files and all(f.exists() for f in files)]
        if curricula and task_dim <= 2:
            n_cols = max(len(files) for _, files in curricula)
            figure = Figure(figsize=(5.0 * n_cols, 4.2 * len(curricula)), layout="constrained")
            for i, (cell, files) in enumerate(curricula):
                training_box = cell.results[0].info.get("training_box")
                box = (
                    spaces.Box(np.asarray(training_box[0]), np.asarray(training_box[1]), dtype=np.float64)
                    if training_box
                    else None
                )
                for j, (seed, file) in enumerate(zip(cell.seeds, files)):
                    ax = figure.add_subplot(len(curricula), n_cols, i * n_cols + j + 1)
                    plot_curriculum(load_curriculum_csv(file), task_space=box, ax=ax)
                    ax.set_title(f"{cell.distribution}, seed {seed}")
            paths.append(folder / f"curriculum_{sampler}.png")
            # Thousands of proposals per panel: a lower resolution keeps the file small enough to commit.
            figure.savefig(paths[-1], bbox_inches="tight", dpi=80)
    return paths


def judge_claims(claims: list[dict[str, Any]], rows: list[dict[str, Any]]) -> list[dict[str, str]]:
    """
    Measure each claim on the summary rows and give a verdict, mechanically (no judgement in between):

    - ``converged`` (``distribution``, ``sampler``, ``expected``): reproduced when the converged count equals
      ``expected``, else not reproduced;
    - ``better`` (``sampler``, ``baseline``, ``metric``, optional ``distributions``): ``sampler``'s mean ``metric``
      is higher than ``baseline``'s on every distribution (reproduced), on some (partly) or on none (not
      reproduced);
    - ``lower_seed_std`` (``sampler``, ``baseline``): the same for a lower task seed std (seed-to-seed spread).

    A claim whose runs are not finished is "not run yet", or its verdict says "so far" while some are missing; a
    distribution with no evaluation task for the metric (no out-of-distribution goal when the box covers the grid)
    is named and left out.

    :return: ``{claim, measured, verdict}`` per claim
    """
    by_key = {(r["distribution"], r["sampler"]): r for r in rows}
    out = []
    for claim in claims:
        kind = claim["kind"]
        if kind == "converged":
            row = by_key.get((claim["distribution"], claim["sampler"]))
            if row is None or row["seeds"] == 0:
                out.append({"claim": claim["claim"], "measured": "-", "verdict": "not run yet"})
                continue
            measured = f"{row['converged']} of {row['seeds']} seeds converged"
            verdict = "reproduced" if row["converged"] == claim["expected"] else "not reproduced"
            out.append({"claim": claim["claim"], "measured": measured, "verdict": verdict})
            continue
        metric = claim.get("metric", "all_post_mean") if kind == "better" else "task_seed_std"
        distributions = claim.get("distributions") or list(dict.fromkeys(r["distribution"] for r in rows))
        wins, parts = 0, []
        compared, not_run, no_tasks, one_seed = 0, 0, [], []
        for distribution in distributions:
            ours, theirs = by_key.get((distribution, claim["sampler"])), by_key.get((distribution, claim["baseline"]))
            if ours is None or theirs is None or not ours["seeds"] or not theirs["seeds"]:
                not_run += 1
                continue
            a, b = ours[metric], theirs[metric]
            if kind == "lower_seed_std" and min(ours["seeds"], theirs["seeds"]) < 2:
                one_seed.append(distribution)
                continue
            if math.isnan(a) or math.isnan(b):
                no_tasks.append(distribution)  # e.g. no evaluation task lies outside a box that covers the grid
                continue
            compared += 1
            won = a > b if kind == "better" else a < b
            wins += int(won)
            parts.append(f"{distribution}: {a:.2f} vs {b:.2f}")
        single = f"{', '.join(one_seed)}: one seed, no seed-to-seed spread"
        if compared == 0:
            if not_run:
                verdict = "not run yet"
            else:
                verdict = "needs two seeds or more" if one_seed else "no evaluation task to compare on"
            out.append({"claim": claim["claim"], "measured": single if one_seed else "-", "verdict": verdict})
            continue
        if not_run:
            parts.append(f"{not_run} distribution(s) not run yet")
        if no_tasks:
            parts.append(f"{', '.join(no_tasks)}: no evaluation task to compare on")
        if one_seed:
            parts.append(single)
        verdict = "reproduced" if wins == compared else "partly" if wins else "not reproduced"
        if not_run:
            verdict += f" so far ({len(distributions) - not_run} of {len(distributions)} distributions run)"
        label = metric.replace("_", " ")
        measured = f"{claim['sampler']} vs {claim['baseline']} ({label}): better on {wins} of {compared}; " + "; ".join(parts)
        out.append({"claim": claim["claim"], "measured": measured, "verdict": verdict})
    return out


def write_report(
    sweep: SweepConfig, output: str | pathlib.Path | None = None, stream: TextIO | None = None
) -> dict[str, pathlib.Path]:
    """
    Aggregate a sweep's finished runs into ``OUTPUT/report/`` (see the module docstring).

    :param sweep: the experiment
    :param output: the sweep folder (default ``runs/sweeps/<name>``)
    :param stream: where the summary is printed (default stdout)
    :return: name -> path of every file written
    """
    stream = stream or sys.stdout
    output = pathlib.Path(output) if output is not None else default_output(sweep)
    folder = output / "report"
    folder.mkdir(parents=True, exist_ok=True)
    cells = collect_cells(sweep, output)
    rows = [summarise(cell, sweep.report) for cell in cells]
    files: dict[str, pathlib.Path] = {}
    files["summary.csv"] = folder / "summary.csv"
    _write_csv(files["summary.csv"], rows)
    summary_md = _summary_markdown(rows)
    files["summary.md"] = folder / "summary.md"
    files["summary.md"].write_text(summary_md)
    task_rows = _task_rows(cells)
    if task_rows:
        files["tasks.csv"] = folder / "tasks.csv"
        _write_csv(files["tasks.csv"], task_rows)
    tables = list(sweep.report.get("tables") or [])
    evaluation = sweep.runs[0].config.evaluation
    shared = all(run.config.evaluation == evaluation for run in sweep.runs)  # not so in a grid over task families
    if not tables and shared and evaluation is not None and evaluation.tasks is not None and len(evaluation.tasks) <= 12:
        tables = [{"name": "tasks", "tasks": evaluation.tasks}]
    table_md = []
    for table in tables:
        tasks = np.asarray(table["tasks"], dtype=np.float64).reshape(len(table["tasks"]), -1)
        labels = table.get("labels") or [", ".join(f"{v:g}" for v in task) for task in tasks]
        csv_rows, markdown = _table(cells, tasks, labels)
        files[f"table_{table['name']}.csv"] = folder / f"table_{table['name']}.csv"
        _write_csv(files[f"table_{table['name']}.csv"], csv_rows)
        files[f"table_{table['name']}.md"] = folder / f"table_{table['name']}.md"
        files[f"table_{table['name']}.md"].write_text(markdown)
        table_md.append(f"### {table['name']}: post-adaptation return, mean ± std over seeds\n\n{markdown}")
    claims = judge_claims(sweep.report.get("claims") or [], rows)
    claims_md = _markdown(["claim", "measured", "verdict"], [[c["claim"], c["measured"], c["verdict"]] for c in claims])
    if claims:
        files["claims.md"] = folder / "claims.md"
        files["claims.md"].write_text(claims_md)
    for path in write_figures(cells, folder):
        files[path.name] = path
    definition = CONVERGED_DEFINITION.format(
        window=sweep.report.get("converged_window", 10),
        thresholds=", ".join(f"{label}: {_threshold(sweep.report, label)}" for label, *_ in sweep.distributions)
        if sweep.report.get("converged_threshold") is not None
        else "no threshold set, so no counts",
    )
    missing = [label for cell in cells for label in cell.missing]
    text = [f"# {sweep.name}\n", sweep.description.strip() + "\n" if sweep.description else ""]
    text.append(f"Post-adaptation returns of the final policies (mean ± std over seeds).\n\n**Converged:** {definition}.\n")
    text.append(summary_md)
    text += table_md
    if claims:
        text.append(f"### Claims\n\n{claims_md}")
    figures = [name for name in files if name.endswith(".png")]
    text.append("### Figures\n\n" + "\n".join(f"![{name}]({name})" for name in figures) + "\n" if figures else "")
    text.append(f"Runs not finished ({len(missing)}): {', '.join(missing)}\n" if missing else "All runs finished.\n")
    files["report.md"] = folder / "report.md"
    files["report.md"].write_text("\n".join(part for part in text if part))
    files["report.json"] = folder / "report.json"
    payload = {"name": sweep.name, "converged": definition, "summary": rows, "claims": claims, "missing": missing}
    files["report.json"].write_text(json.dumps(payload, indent=2, default=float))
    print(f"[report] {sweep.name}: {sum(len(c.results) for c in cells)} runs aggregated", file=stream)
    print(f"Converged: {definition}.", file=stream)
    print(summary_md, file=stream, end="")
    if claims:
        print(claims_md, file=stream, end="")
    print(f"[report] wrote {folder}/report.md and {len(files) - 1} other files", file=stream, flush=True)
    return files
