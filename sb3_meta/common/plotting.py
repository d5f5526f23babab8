"""Figures of meta-training (matplotlib, headless: figures are built without pyplot)."""

from __future__ import annotations

import csv
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle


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


def _finish(figure: Figure, path: str | pathlib.Path | None) -> Figure:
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
            ax.add_patch(Rectangle(box.low, *(box.high - box.low), fill=False, edgecolor="red", linewidth=1.5))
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
