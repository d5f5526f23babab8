"""The figures and tables of the paper's MuJoCo section (the ``paper-mujoco`` sweep): post-adaptation return by
Ant-Velocity speed, per-speed learning curves ("antvel-convergence"), negative adaptation, Ant-Navigation goal
heatmaps and the Humanoid-Direction Tables 1-2 beside the paper's own numbers.

Every function takes plain data (cells, curves, points), so it runs on a partial sweep: a cell without runs is
skipped, and a band (the 95% bootstrap interval over seeds of :func:`~sb3_meta.common.statistics.mean_interval`) is
drawn only where that interval exists, i.e. with at least
:data:`~sb3_meta.common.statistics.MIN_VALUES_FOR_INTERVAL` seeds; fewer seeds draw the mean alone. The plotting
functions save a PNG (headless, without pyplot, as :mod:`sb3_meta.common.plotting` does) and return its path; pass
``figure`` to draw on a figure of your own (to inspect or restyle it).
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from functools import reduce
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory
from matplotlib.typing import ColorType

from sb3_meta.common.plotting import _finish, plot_task_heatmap
from sb3_meta.common.results import AdaptationResults
from sb3_meta.common.statistics import mean_interval
from sb3_meta.evaluation.learning_curves import LEARNING_CURVES_FILE, read_learning_curves
from sb3_meta.experiments.aggregate import Cell, merge_seeds, negative_adaptation_points
from sb3_meta.experiments.tables import markdown_table, write_csv
from sb3_meta.experiments.task_claims import correlation_interval

#: the paper's Humanoid-Direction results, (training range, sampler) -> {heading in degrees: (mean, ± spread)}:
#: Table 1 (``table:humanoid-evals1``) gives headings 0, 30 and 60, Table 2 (``table:humanoid-evals2``) 180, 330 and
#: 300. Both tables are of uniform sampling only ("agents trained with random curricula"). Transcribed as printed:
#: the 0 - 180 row has 87.78 ± 45.41 at both 60 and 180 degrees in the paper.
PAPER_HUMANOID: dict[tuple[str, str], dict[int, tuple[float, float]]] = {
    ("0 - 360", "uniform"): {
        0: (62.39, 7.01),
        30: (64.7, 5.38),
        60: (99.93, 77.5),
        180: (154.1, 121.6),
        330: (81.26, 16.39),
        300: (75.47, 18.92),
    },
    ("0 - 60", "uniform"): {
        0: (71.51, 16.74),
        30: (82.95, 32.06),
        60: (95.96, 37.49),
        180: (120.2, 62.74),
        330: (84.34, 35.9),
        300: (126.2, 101.3),
    },
    ("0 - 180", "uniform"): {
        0: (171.77, 117.8),
        30: (221.4, 91.66),
        60: (87.78, 45.41),
        180: (87.78, 45.41),
        330: (103.5, 87.24),
        300: (89.49, 31.0),
    },
    ("300 - 360", "uniform"): {
        0: (65.64, 10.42),
        30: (95.21, 40.08),
        60: (105.4, 50.75),
        180: (116.03, 52.44),
        330: (81.25, 43.82),
        300: (100.45, 48.41),
    },
    ("180 - 360", "uniform"): {
        0: (134.52, 70.07),
        30: (79.69, 26.01),
        60: (59.52, 2.73),
        180: (99.1, 88.85),
        330: (80.52, 21.79),
        300: (80.67, 21.82),
    },
}

#: the sweep's Humanoid-Direction distribution labels -> the paper's training-range labels
HUMANOID_RANGES = {"humanoid-deg0-360": "0 - 360", "humanoid-deg0-180": "0 - 180", "humanoid-deg180-360": "180 - 360"}


def _seeds(n: int) -> str:
    """:return: ``"1 seed"``, ``"n seeds"``."""
    return f"{n} seed{'s' if n != 1 else ''}"


def _seed_band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    :param values: ``[n_seeds, n_points]``
    :return: per point the mean over seeds and the bounds of its 95% interval (``nan`` with too few seeds)
    """
    intervals = [mean_interval(column) for column in values.T]
    return (
        np.array([i.estimate for i in intervals]),
        np.array([i.low for i in intervals]),
        np.array([i.high for i in intervals]),
    )


def _draw_band(
    ax: Axes, x: np.ndarray, values: np.ndarray, colour: ColorType | None = None, label: str | None = None
) -> ColorType:
    """
    Draw the mean over seeds of ``values`` (``[n_seeds, len(x)]``) and, where it exists, its interval band.

    :return: the line's colour
    """
    mean, low, high = _seed_band(values)
    (line,) = ax.plot(x, mean, color=colour, label=label)
    if x.size and np.all(np.isfinite(low)):
        ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    return line.get_color()


def _seed_values(cell: Cell, value: str) -> np.ndarray:
    """:return: ``[n_seeds, n_tasks]`` of a per-task quantity, after checking that every seed has the same tasks."""
    tasks = cell.results[0].tasks
    for result in cell.results[1:]:
        if result.tasks.shape != tasks.shape or not np.allclose(result.tasks, tasks):
            raise ValueError(f"{cell.distribution} / {cell.sampler}: the seeds were evaluated on different tasks.")
    return np.stack([getattr(result, value) for result in cell.results])


def _training_range(result: AdaptationResults) -> tuple[float, float] | None:
    """:return: the 1D training range, from ``info["training_box"]`` or else the in-distribution tasks."""
    box = result.info.get("training_box")
    if box:
        return float(box[0][0]), float(box[1][0])
    inside = result.tasks[result.in_distribution, 0]
    return (float(inside.min()), float(inside.max())) if inside.size else None


def _with_results(cells: Sequence[Cell]) -> list[Cell]:
    drawn = [cell for cell in cells if cell.results]
    if not drawn:
        raise ValueError("No cell has finished runs to draw.")
    return drawn


def plot_return_by_task(
    cells: list[Cell],
    path: str | pathlib.Path,
    title: str = "post-adaptation return by task",
    figure: Figure | None = None,
) -> pathlib.Path:
    """
    Post-adaptation return against a 1D task (Ant-Velocity's target speed): one line per cell, the mean over seeds
    with its 95% interval as a band, and each distribution's training range as a bar of the line's colour along the
    bottom of the axes.

    :param cells: cells on 1D tasks; those without results are skipped
    :param path: where to save the figure (.png, .pdf or .svg)
    :param title: the axes' title
    :param figure: figure to draw on (default: a new one)
    :return: ``path``
    """
    figure = figure or Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = figure.add_subplot()
    # x in data units, y in axes units: the bars stay at the bottom whatever the returns.
    along_bottom = blended_transform_factory(ax.transData, ax.transAxes)
    for index, cell in enumerate(_with_results(cells)):
        first = cell.results[0]
        if first.tasks.shape[1] != 1:
            raise ValueError(f"plot_return_by_task needs 1D tasks, got {first.tasks.shape[1]}D for {cell.distribution}.")
        order = np.argsort(first.tasks[:, 0])
        label = f"{cell.distribution} / {cell.sampler} ({_seeds(len(cell.results))})"
        colour = _draw_band(ax, first.tasks[order, 0], _seed_values(cell, "post_mean")[:, order], label=label)
        training = _training_range(first)
        if training is not None:
            height = 0.03 + 0.025 * index
            ax.plot(training, [height, height], color=colour, linewidth=3, solid_capstyle="butt", transform=along_bottom)
    ax.set_xlabel("evaluated task (bars: training ranges)")
    ax.set_ylabel("post-adaptation return")
    ax.set_title(title)
    ax.legend(fontsize="small")
    _finish(figure, path)
    return pathlib.Path(path)


def load_learning_curves(run_dir: str | pathlib.Path) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """
    A run's 1D learning curves (:func:`~sb3_meta.evaluation.learning_curves.read_learning_curves`).

    :param run_dir: the run folder
    :return: task value -> (meta-iterations, post-adaptation mean return), by increasing task and iteration; empty
        when the run has no learning curves (yet)
    """
    path = pathlib.Path(run_dir) / LEARNING_CURVES_FILE
    if not path.exists():
        return {}
    return {task[0]: (iterations, post) for task, (iterations, _pre, post) in sorted(read_learning_curves(path).items())}


def plot_task_learning_curves(
    curves_by_cell: dict[str, list[dict[float, tuple[np.ndarray, np.ndarray]]]],
    path: str | pathlib.Path,
    figure: Figure | None = None,
) -> pathlib.Path:
    """
    The paper's "antvel-convergence" figure: one panel per cell, one line per evaluated speed (coloured by speed),
    post-adaptation return against meta-iteration, the mean over seeds with its interval band. Seeds of a cell are
    averaged on the iterations they all reached.

    :param curves_by_cell: panel title (e.g. ``"antvel-v0-3 / uniform"``) -> one :func:`load_learning_curves` per
        seed; cells without curves are skipped
    :param path: where to save the figure (.png, .pdf or .svg)
    :param figure: figure to draw on (default: a new one)
    :return: ``path``
    """
    panels = {label: [curves for curves in seeds if curves] for label, seeds in curves_by_cell.items()}
    panels = {label: seeds for label, seeds in panels.items() if seeds}
    if not panels:
        raise ValueError("No cell has learning curves to draw.")
    speeds = sorted({speed for seeds in panels.values() for curves in seeds for speed in curves})
    colours, norm = colormaps["viridis"], Normalize(speeds[0], speeds[-1])
    n_cols = min(2, len(panels))
    n_rows = math.ceil(len(panels) / n_cols)
    figure = figure or Figure(figsize=(5.0 * n_cols + 1.0, 3.6 * n_rows), layout="constrained")
    axes = figure.subplots(n_rows, n_cols, squeeze=False, sharex=True, sharey=True).ravel()
    for ax in axes[len(panels) :]:
        ax.remove()
    for ax, (label, seeds) in zip(axes, panels.items()):
        for speed in speeds:
            runs = [curves[speed] for curves in seeds if speed in curves]
            if not runs:
                continue
            common = reduce(np.intersect1d, [iterations for iterations, _ in runs])
            values = np.stack([returns[np.isin(iterations, common)] for iterations, returns in runs])
            _draw_band(ax, common, values, colour=colours(norm(speed)))
        ax.set_title(f"{label} ({_seeds(len(seeds))})")
        ax.set_xlabel("meta-iteration")
    for ax in axes[::n_cols]:
        ax.set_ylabel("post-adaptation return")
    figure.colorbar(ScalarMappable(norm, colours), ax=list(axes[: len(panels)]), label="evaluated task (target speed)")
    _finish(figure, path)
    return pathlib.Path(path)


def plot_negative_adaptation(
    points_by_sampler: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | pathlib.Path,
    stats: dict[str, str] | None = None,
    figure: Figure | None = None,
) -> pathlib.Path:
    """
    Negative adaptation (the paper's humanoid-correlation figure): one panel per sampler, post-adaptation return (x)
    against post - pre (y) of every task, with a least-squares line.

    :param points_by_sampler: sampler -> (post, post - pre), e.g. from :func:`negative_adaptation_points`; samplers
        without points are skipped
    :param path: where to save the figure (.png, .pdf or .svg)
    :param stats: sampler -> a statistic to show in its panel's title (e.g. ``"r = 0.62 [0.41, 0.78]"``)
    :param figure: figure to draw on (default: a new one)
    :return: ``path``
    """
    present = {
        sampler: (np.asarray(post, dtype=np.float64), np.asarray(gain, dtype=np.float64))
        for sampler, (post, gain) in points_by_sampler.items()
        if len(post)
    }
    if not present:
        raise ValueError("No sampler has points to draw.")
    figure = figure or Figure(figsize=(4.5 * len(present), 3.8), layout="constrained")
    axes = figure.subplots(1, len(present), squeeze=False, sharex=True, sharey=True)[0]
    for ax, (sampler, (post, gain)) in zip(axes, present.items()):
        if post.shape != gain.shape:
            raise ValueError(f"{sampler}: {post.shape[0]} post-adaptation returns but {gain.shape[0]} gains.")
        ax.scatter(post, gain, s=10, alpha=0.6)
        ax.axhline(0.0, color="grey", linewidth=0.8)
        if np.ptp(post) > 0:
            slope, intercept = np.polyfit(post, gain, 1)
            xs = np.array([post.min(), post.max()])
            ax.plot(xs, slope * xs + intercept, color="red", label=f"least squares, slope {slope:.2f}")
            ax.legend(fontsize="small")
        ax.set_title(sampler if stats is None or sampler not in stats else f"{sampler}: {stats[sampler]}")
        ax.set_xlabel("post-adaptation return")
    axes[0].set_ylabel("post - pre (below 0: negative adaptation)")
    _finish(figure, path)
    return pathlib.Path(path)


def plot_goal_heatmaps(cells: list[Cell], path: str | pathlib.Path, figure: Figure | None = None) -> pathlib.Path:
    """
    Ant-Navigation: pre- and post-adaptation return over the 2D goal grid, mean over seeds, one row per cell (one
    per sampler for one distribution), one colour scale for all panels.

    :param cells: cells on 2D tasks; those without results are skipped
    :param path: where to save the figure (.png, .pdf or .svg)
    :param figure: figure to draw on (default: a new one)
    :return: ``path``
    """
    drawn = _with_results(cells)
    merged = [merge_seeds(cell.results) for cell in drawn]
    returns = np.concatenate([np.concatenate([m.pre_mean, m.post_mean]) for m in merged])
    figure = figure or Figure(figsize=(8.6, 3.4 * len(drawn)), layout="constrained")
    axes = figure.subplots(len(drawn), 2, squeeze=False)
    for row, cell, result in zip(axes, drawn, merged):
        for ax, phase in zip(row, ("pre", "post")):
            title = f"{cell.distribution} / {cell.sampler}\n{phase}-adaptation, {_seeds(len(cell.results))}"
            plot_task_heatmap(
                result, value=f"{phase}_mean", titles=[title], vmin=float(returns.min()), vmax=float(returns.max()), ax=ax
            )
    _finish(figure, path)
    return pathlib.Path(path)


def heading_index(tasks: np.ndarray, heading_deg: float, tolerance_deg: float = 0.5) -> int | None:
    """
    :param tasks: ``[n, 1]`` directions in radians
    :param heading_deg: the heading looked for, in degrees (modulo 360)
    :param tolerance_deg: the largest angle between the heading and the task matched
    :return: the index of the task nearest the heading, ``None`` if none is within the tolerance
    """
    offset = np.abs((np.degrees(tasks[:, 0]) - heading_deg + 180.0) % 360.0 - 180.0)
    index = int(np.argmin(offset))
    return index if offset[index] <= tolerance_deg else None


def _format_interval(values: list[float]) -> str:
    """:return: ``mean [low, high]``, ``mean (n seeds)`` when there is no interval, ``-`` for no value."""
    if not values:
        return "-"
    interval = mean_interval(values)
    if np.isnan(interval.low):
        return f"{interval.estimate:.2f} ({_seeds(len(values))})"
    return f"{interval.estimate:.2f} [{interval.low:.2f}, {interval.high:.2f}]"


def humanoid_table(
    cells: list[Cell],
    headings_deg: Sequence[int] = (0, 30, 60, 180, 330, 300),
    paper: dict[tuple[str, str], dict[int, tuple[float, float]]] = PAPER_HUMANOID,
    tolerance_deg: float = 0.5,
) -> tuple[list[dict[str, str | int]], str]:
    """
    The paper's Tables 1-2: one row per training range and sampler, per heading the post-adaptation return (mean
    over seeds with its 95% interval) beside the paper's ``mean ± spread`` (``-`` where the paper has none).

    :param cells: Humanoid-Direction cells (distribution labels of :data:`HUMANOID_RANGES`; others keep their own
        label and get no paper values); those without results are skipped
    :param headings_deg: the table's headings, in degrees
    :param paper: (paper's range label, sampler) -> {heading: (mean, spread)}
    :param tolerance_deg: see :func:`heading_index`
    :return: the CSV rows and the Markdown table
    """
    rows: list[dict[str, str | int]] = []
    for cell in cells:
        if not cell.results:
            continue
        label = HUMANOID_RANGES.get(cell.distribution, cell.distribution)
        reported = paper.get((label, cell.sampler), {})
        row: dict[str, str | int] = {"range": label, "sampler": cell.sampler, "seeds": len(cell.results)}
        for heading in headings_deg:
            matches = [(result, heading_index(result.tasks, heading, tolerance_deg)) for result in cell.results]
            row[f"{heading} deg"] = _format_interval([float(r.post_mean[i]) for r, i in matches if i is not None])
            theirs = reported.get(heading)
            row[f"{heading} deg paper"] = "-" if theirs is None else f"{theirs[0]:g} ± {theirs[1]:g}"
        rows.append(row)
    header = ["p(τ)", "sampler", "seeds"]
    for heading in headings_deg:
        header += [f"θ={heading}", f"θ={heading} (paper)"]
    markdown = markdown_table(header, [[str(value) for value in row.values()] for row in rows])
    return rows, markdown


def write_configured_figures(figures: list[dict[str, Any]], cells: list[Cell], folder: pathlib.Path) -> list[pathlib.Path]:
    """
    Draw the figures and tables a report config lists, each from the cells of its ``distributions`` (all where not
    given); one whose cells have no finished run yet is left out.

    :param figures: ``{kind, name, distributions}`` per figure (kinds:
        :data:`~sb3_meta.experiments.report_config.FIGURE_KINDS`)
    :param cells: the sweep's cells
    :param folder: the report folder
    :return: the files written
    """
    paths: list[pathlib.Path] = []
    for spec in figures:
        chosen = [c for c in cells if c.results and c.distribution in (spec.get("distributions") or [c.distribution])]
        if not chosen:
            continue
        path = folder / f"{spec['name']}.png"
        if spec["kind"] == "return_by_task":
            paths.append(plot_return_by_task(chosen, path, title=spec.get("title", "post-adaptation return by task")))
        elif spec["kind"] == "learning_curves":
            curves = {f"{c.distribution} / {c.sampler}": [load_learning_curves(d) for d in c.run_dirs] for c in chosen}
            if any(curve for runs in curves.values() for curve in runs):
                paths.append(plot_task_learning_curves(curves, path))
        elif spec["kind"] == "goal_heatmaps":
            paths.append(plot_goal_heatmaps(chosen, path))
        elif spec["kind"] == "negative_adaptation":
            points = negative_adaptation_points(chosen)
            stats = {sampler: f"r = {correlation_interval(*xy)}" for sampler, xy in points.items() if len(xy[0]) >= 3}
            paths.append(plot_negative_adaptation(points, path, stats=stats))
        else:
            rows, markdown = humanoid_table(chosen)
            paths += [folder / f"{spec['name']}.csv", folder / f"{spec['name']}.md"]
            write_csv(paths[-2], rows)
            paths[-1].write_text(markdown)
    return paths
