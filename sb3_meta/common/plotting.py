"""Figures of meta-training (matplotlib, headless: figures are built without pyplot)."""

from __future__ import annotations

import csv
import pathlib
import textwrap
from collections.abc import Sequence
from typing import Any

import matplotlib
import numpy as np
from gymnasium import spaces
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.patches import Rectangle
from matplotlib.textpath import text_to_path

from sb3_meta.common.results import AdaptationResults

#: (width, height) in inches of a heatmap panel of :func:`plot_task_heatmap`'s own figures
_HEATMAP_PANEL_INCHES = (3.6, 3.3)


def _history_of(source: Any) -> list[np.ndarray]:
    """Accept a model, a sampler, or a list of ``[n_tasks, d]`` arrays."""
    for owner in (source, getattr(source, "sampler", None)):
        history = getattr(owner, "history", None)
        if history is not None:
            return list(history)
    if isinstance(source, Sequence) and not isinstance(source, (str, bytes)):
        return [np.asarray(h, dtype=np.float64) for h in source]
    raise ValueError(f"No curriculum history in {source!r}: pass a MAML model with a MetaADR sampler, the sampler, or a list.")


def _task_box(source: Any, task_space: spaces.Box | None) -> spaces.Box | None:
    if task_space is not None:
        return task_space
    for owner in (source, getattr(source, "sampler", None)):
        box = getattr(owner, "task_space", None)
        if isinstance(box, spaces.Box):
            return box
    return None


def _finish(figure: Any, path: str | pathlib.Path | None) -> Figure:
    if path is not None:
        path = pathlib.Path(path)
        if path.suffix.lower() not in (".png", ".pdf", ".svg"):
            raise ValueError(f"Save figures as .png, .pdf or .svg, got {str(path)!r}.")
        path.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(path, bbox_inches="tight", dpi=150)
    return figure


def plot_curriculum(
    source: Any, task_space: spaces.Box | None = None, ax: Axes | None = None, path: str | pathlib.Path | None = None
) -> Figure:
    """
    Where the sampler proposed tasks over training: for 2D tasks a scatter over the task box coloured by
    meta-iteration (the box drawn in red), for 1D tasks a histogram of the proposals per iteration.

    :param source: a MAML model, a sampler with a ``history``, or a list of ``[n_tasks, d]`` arrays per iteration
    :param task_space: the box to draw (default: the sampler's)
    :param ax: axes to draw on (default: a new figure)
    :param path: where to save the figure (.png, .pdf or .svg)
    :return: the figure
    """
    history = _history_of(source)
    if not history:
        raise ValueError("The curriculum history is empty: train for at least one meta-iteration first.")
    figure = ax.figure if ax is not None else Figure(figsize=(5.0, 4.2))
    ax = ax or figure.add_subplot()
    tasks = np.concatenate([np.asarray(h).reshape(len(h), -1) for h in history])
    iterations = np.concatenate([np.full(len(h), i) for i, h in enumerate(history)])
    box = _task_box(source, task_space)
    if tasks.shape[1] == 1:
        low, high = (box.low[0], box.high[0]) if box is not None else (tasks.min(), tasks.max())
        counts, _, _ = np.histogram2d(iterations, tasks[:, 0], bins=(len(history), 30), range=((0, len(history)), (low, high)))
        image = ax.imshow(counts.T, origin="lower", aspect="auto", extent=(0, len(history), low, high), cmap="viridis")
        figure.colorbar(image, ax=ax, label="proposals")
        ax.set_xlabel("meta-iteration")
        ax.set_ylabel("task")
    elif tasks.shape[1] == 2:
        points = ax.scatter(tasks[:, 0], tasks[:, 1], c=iterations, s=6, cmap="viridis", alpha=0.7)
        figure.colorbar(points, ax=ax, label="meta-iteration")
        if box is not None:
            ax.add_patch(Rectangle(tuple(box.low), *(box.high - box.low), fill=False, edgecolor="red", linewidth=1.5))
        ax.set_xlabel("task[0]")
        ax.set_ylabel("task[1]")
        ax.set_aspect("equal", adjustable="datalim")
    else:
        raise ValueError(f"plot_curriculum draws 1D or 2D task spaces, got {tasks.shape[1]} dimensions.")
    ax.set_title("proposed tasks over training")
    return _finish(figure, path)


def save_curriculum_csv(source: Any, path: str | pathlib.Path) -> pathlib.Path:
    """Write the proposed tasks as CSV rows ``iteration, task_0, ..., task_{d-1}``; :return: the path."""
    history = _history_of(source)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        width = np.asarray(history[0]).reshape(len(history[0]), -1).shape[1] if history else 0
        writer.writerow(["iteration", *(f"task_{i}" for i in range(width))])
        for iteration, tasks in enumerate(history):
            for task in np.asarray(tasks).reshape(len(tasks), -1):
                writer.writerow([iteration, *task.tolist()])
    return path


def load_curriculum_csv(path: str | pathlib.Path) -> list[np.ndarray]:
    """:return: the per-iteration task arrays of a file written by :func:`save_curriculum_csv`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"No curriculum file at {str(path)!r}.")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if rows.size == 0:
        return []
    return [rows[rows[:, 0] == i, 1:] for i in np.unique(rows[:, 0]).astype(int)]


def _training_box(results: AdaptationResults, task_box: Any) -> tuple[np.ndarray, np.ndarray] | None:
    if task_box is not None:
        low, high = (task_box.low, task_box.high) if isinstance(task_box, spaces.Box) else task_box
        return np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    box = results.info.get("training_box")
    return (np.asarray(box[0]), np.asarray(box[1])) if box else None


def _panel_grid(results: Any) -> list[list[AdaptationResults]]:
    if isinstance(results, AdaptationResults):
        return [[results]]
    rows = list(results)
    if not rows:
        raise ValueError("No results to plot.")
    if all(isinstance(r, AdaptationResults) for r in rows):
        return [rows]
    grid = [list(row) for row in rows]
    if len({len(row) for row in grid}) != 1 or not all(isinstance(r, AdaptationResults) for row in grid for r in row):
        raise ValueError("Pass one AdaptationResults, a list of them (one row), or equal-length lists (rows x columns).")
    return grid


def _wrap_title(title: str, width_inches: float, font: FontProperties) -> str:
    """
    ``title`` broken (at spaces and hyphens, else anywhere) into the longest lines that fit 90% of ``width_inches``
    in ``font``: the titles of side-by-side panels (run folder names) otherwise run into each other. Lines of
    ``title`` stay lines.
    """
    limit = 0.9 * width_inches * 72

    def points(text: str) -> float:
        return text_to_path.get_text_width_height_descent(text, font, ismath=False)[0]

    lines = []
    for line in title.splitlines():
        characters, wrapped = len(line), [line]
        while characters > 1 and max((points(part) for part in wrapped), default=0.0) > limit:
            characters -= 1
            wrapped = textwrap.wrap(line, characters)
        lines += wrapped
    return "\n".join(lines)


def plot_task_heatmap(
    results: Any,
    value: str = "post_mean",
    titles: Sequence[Sequence[str]] | Sequence[str] | None = None,
    task_box: Any = None,
    vmin: float | None = None,
    vmax: float | None = None,
    ax: Axes | None = None,
    path: str | pathlib.Path | None = None,
) -> Figure:
    """
    Return over a 2D task grid, the training box drawn as a red rectangle (the paper's Fig. 2/3/6: redder is
    higher return). Several results give a grid of panels with one colour scale (e.g. rows = seeds, columns =
    training distributions).

    :param results: an :class:`AdaptationResults`, a list of them (one row) or a list of rows
    :param value: the per-task quantity: "post_mean", "pre_mean" or "adaptation_gain"
    :param titles: panel titles, shaped like ``results``
    :param task_box: training box to draw, ``(low, high)`` or a Box (default: the one stored in the results)
    :param vmin: lower end of the colour scale (default: the lowest value); lower values get its colour, so that
        one strongly negatively adapted task does not wash out the rest
    :param vmax: upper end of the colour scale (default: the highest value)
    :param ax: axes to draw on (a single result only)
    :param path: where to save the figure (.png, .pdf or .svg)
    :return: the figure: one axes per panel, plus one colour bar
    """
    grid = _panel_grid(results)
    n_rows, n_cols = len(grid), len(grid[0])
    if ax is not None and n_rows * n_cols != 1:
        raise ValueError("`ax` takes a single result; for several, let plot_task_heatmap make the figure.")
    values = [[np.asarray(getattr(r, value), dtype=np.float64) for r in row] for row in grid]
    lowest = min(v.min() for row in values for v in row)
    highest = max(v.max() for row in values for v in row)
    vmin = lowest if vmin is None else vmin
    vmax = highest if vmax is None else vmax
    if vmin > vmax:
        raise ValueError(f"The colour scale needs vmin <= vmax, got vmin={vmin} and vmax={vmax}.")
    below, above = lowest < vmin, highest > vmax
    extend = "both" if below and above else "min" if below else "max" if above else "neither"
    # Constrained layout leaves room for titles of several lines between the rows of panels.
    width, height = _HEATMAP_PANEL_INCHES
    figure = ax.figure if ax is not None else Figure(figsize=(width * n_cols + 0.8, height * n_rows), layout="constrained")
    axes = (
        [[ax]]
        if ax is not None
        else [[figure.add_subplot(n_rows, n_cols, i * n_cols + j + 1) for j in range(n_cols)] for i in range(n_rows)]
    )
    image = None
    title_font = FontProperties(size=matplotlib.rcParams["axes.titlesize"])
    title_inches = figure.bbox.width / figure.dpi if ax is not None else width
    for i, row in enumerate(grid):
        for j, result in enumerate(row):
            if result.tasks.shape[1] != 2:
                raise ValueError(f"plot_task_heatmap needs 2D tasks, got {result.tasks.shape[1]}D; use plot_task_curve.")
            xs, ys = np.unique(result.tasks[:, 0]), np.unique(result.tasks[:, 1])
            matrix = np.full((len(ys), len(xs)), np.nan)
            matrix[np.searchsorted(ys, result.tasks[:, 1]), np.searchsorted(xs, result.tasks[:, 0])] = values[i][j]
            dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.5
            dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.5
            panel = axes[i][j]
            image = panel.imshow(
                matrix,
                origin="lower",
                cmap="YlOrRd",
                vmin=vmin,
                vmax=vmax,
                extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy),
            )
            box = _training_box(result, task_box)
            if box is not None:
                panel.add_patch(Rectangle(tuple(box[0]), *(box[1] - box[0]), fill=False, edgecolor="red", linewidth=2))
            # Inner panels share their neighbours' axes: labels only on the outer ones.
            if i == n_rows - 1:
                panel.set_xlabel("task[0]")
            if j == 0:
                panel.set_ylabel("task[1]")
            if titles is not None:
                title = titles[j] if n_rows == 1 and isinstance(titles[0], str) else titles[i][j]
                panel.set_title(_wrap_title(str(title), title_inches, title_font))
    assert image is not None
    figure.colorbar(image, ax=[a for row in axes for a in row], label=value.replace("_", " "), extend=extend)
    return _finish(figure, path)


def plot_task_curve(
    results: Any,
    labels: Sequence[str] | None = None,
    task_box: Any = None,
    ax: Axes | None = None,
    path: str | pathlib.Path | None = None,
) -> Figure:
    """
    Pre- and post-adaptation return against a 1D task parameter (velocity, direction...), with the training range
    shaded (the paper's Fig. 5/7). Several results are overlaid.

    :param results: an :class:`AdaptationResults` on 1D tasks, or a list of them
    :param labels: one label per result
    :return: the figure
    """
    runs = [results] if isinstance(results, AdaptationResults) else list(results)
    figure = ax.figure if ax is not None else Figure(figsize=(5.5, 3.8))
    ax = ax or figure.add_subplot()
    for index, result in enumerate(runs):
        if result.tasks.shape[1] != 1:
            raise ValueError(f"plot_task_curve needs 1D tasks, got {result.tasks.shape[1]}D; use plot_task_heatmap.")
        order = np.argsort(result.tasks[:, 0])
        x = result.tasks[order, 0]
        label = labels[index] if labels is not None else f"run {index}" if len(runs) > 1 else ""
        for name, style in (("pre", "--"), ("post", "-")):
            mean, std = getattr(result, f"{name}_mean")[order], getattr(result, f"{name}_std")[order]
            (line,) = ax.plot(x, mean, style, label=f"{label} {name}-adaptation".strip())
            ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.15)
        box = _training_box(result, task_box)
        if box is not None and index == 0:
            ax.axvspan(float(box[0][0]), float(box[1][0]), color="grey", alpha=0.15, label="training range")
    ax.set_xlabel("task")
    ax.set_ylabel("return")
    ax.legend(fontsize="small")
    return _finish(figure, path)


def plot_task_learning_curves(
    source: Any,
    returns: np.ndarray | None = None,
    tasks: np.ndarray | None = None,
    value: str = "post",
    ax: Axes | None = None,
    path: str | pathlib.Path | None = None,
) -> Figure:
    """
    Per-task return over training (the paper's Fig. 9), from a :class:`~sb3_meta.evaluation.MetaEvalCallback`, the
    ``evaluations.npz`` it writes, or arrays.

    :param source: a ``MetaEvalCallback`` (after training), a path to its ``evaluations.npz``, or ``[n_evaluations]``
        timesteps (then give ``returns`` and ``tasks``)
    :param returns: ``[n_evaluations, n_tasks]`` returns, with timesteps as ``source``
    :param tasks: ``[n_tasks, d]`` (for the legend), with timesteps as ``source``
    :param value: ``"post"`` (post-adaptation) or ``"pre"`` returns, when ``source`` is a callback or a file
    :return: the figure
    """
    if value not in ("post", "pre"):
        raise ValueError(f"value must be 'post' or 'pre', got {value!r}.")
    if isinstance(source, (str, pathlib.Path)):
        with np.load(source) as data:
            timesteps, returns, tasks = data["timesteps"], data[f"{value}_returns"], data["tasks"]
    elif hasattr(source, "post_returns") and hasattr(source, "eval_tasks"):
        if not source.timesteps:
            raise ValueError("The MetaEvalCallback has no evaluations yet: train with it first.")
        timesteps, returns, tasks = source.timesteps, np.array(getattr(source, f"{value}_returns")), source.eval_tasks
    else:
        timesteps = source
        if returns is None or tasks is None:
            raise ValueError("Pass a MetaEvalCallback (or its evaluations.npz), or timesteps with returns= and tasks=.")
    returns = np.asarray(returns)
    if returns.ndim != 2 or returns.shape[0] != len(timesteps) or returns.shape[1] != len(tasks):
        raise ValueError(f"returns must be [n_evaluations={len(timesteps)}, n_tasks={len(tasks)}], got {returns.shape}.")
    figure = ax.figure if ax is not None else Figure(figsize=(5.5, 3.8))
    ax = ax or figure.add_subplot()
    for index, task in enumerate(np.asarray(tasks).reshape(len(tasks), -1)):
        ax.plot(timesteps, returns[:, index], label=np.array2string(task, precision=2))
    ax.set_xlabel("timesteps")
    ax.set_ylabel(f"{value}-adaptation return")
    if len(tasks) <= 12:
        ax.legend(fontsize="x-small", title="task")
    return _finish(figure, path)


def plot_negative_adaptation(
    results: Any,
    labels: Sequence[str] | None = None,
    ax: Axes | None = None,
    path: str | pathlib.Path | None = None,
) -> Figure:
    """
    Final (post-adaptation) return against the adaptation gain ``post - pre`` per task, with a least-squares line
    and the Pearson correlation coefficient of all tasks pooled in the title (the paper's Fig. 8).

    :param results: an :class:`AdaptationResults` or a list of them (one colour each)
    :param labels: legend labels, one per result
    :param ax: axes to draw on
    :param path: where to save the figure (.png, .pdf or .svg)
    :return: the figure
    """
    runs = [results] if isinstance(results, AdaptationResults) else list(results)
    if labels is not None and len(labels) != len(runs):
        raise ValueError(f"Got {len(labels)} labels for {len(runs)} results; give one per result.")
    gain = np.concatenate([r.adaptation_gain for r in runs])
    final = np.concatenate([r.post_mean for r in runs])
    figure = ax.figure if ax is not None else Figure(figsize=(5.0, 3.8))
    ax = ax or figure.add_subplot()
    for index, run in enumerate(runs):
        ax.scatter(run.adaptation_gain, run.post_mean, s=12, alpha=0.7, label=None if labels is None else labels[index])
    if labels is not None:
        ax.legend(loc="lower right")
    ax.axvline(0.0, color="grey", linewidth=0.8)
    title = "final return vs adaptation gain"
    if len(gain) >= 2 and np.std(gain) > 0 and np.std(final) > 0:
        slope, intercept = np.polyfit(gain, final, 1)
        xs = np.linspace(gain.min(), gain.max(), 50)
        ax.plot(xs, slope * xs + intercept, color="red")
        title += f" (r = {np.corrcoef(gain, final)[0, 1]:.2f})"
    ax.set_title(title)
    ax.set_xlabel("post - pre (negative: negative adaptation)")
    ax.set_ylabel("post-adaptation return")
    return _finish(figure, path)
