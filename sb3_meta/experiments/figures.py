"""The report's figures: task heatmaps or curves, per-seed panels, negative adaptation and curricula."""

from __future__ import annotations

import pathlib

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
from sb3_meta.experiments.aggregate import Cell, merge_seeds, pool_seeds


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
        grid = [[merge_seeds(by_key[(d, s)].results) for s in samplers] for d in complete]
        # Two lines: a sampler name beside a distribution label is wider than a panel.
        titles = [[f"{s}\n{d}, {len(by_key[(d, s)].results)} seeds" for s in samplers] for d in complete]
        paths.append(folder / "heatmaps.png")
        plot_task_heatmap(grid, titles=titles, path=paths[-1])
    elif task_dim == 1:
        figure = Figure(figsize=(5.5 * len(distributions), 3.8), layout="constrained")
        for index, distribution in enumerate(distributions):
            present = [s for s in samplers if (distribution, s) in by_key]
            ax = figure.add_subplot(1, len(distributions), index + 1)
            plot_task_curve([merge_seeds(by_key[(distribution, s)].results) for s in present], labels=present, ax=ax)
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
        plot_negative_adaptation([pool_seeds(c.results) for c in rows], labels=[c.distribution for c in rows], path=paths[-1])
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
