"""Task grids and per-task adaptation results (returns, and success rates where the env reports them, before and
after the inner loop), with no algorithm code."""

from __future__ import annotations

import csv
import json
import pathlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_meta.utils.checks import check_count

#: the most tasks :func:`task_grid` builds: each is a batch of episodes to evaluate, and 10**6 already take hours
MAX_GRID_TASKS = 1_000_000


def task_grid(low: float | np.ndarray, high: float | np.ndarray, step: float | np.ndarray, dim: int = 2) -> np.ndarray:
    """
    Regular grid of tasks ``{low, low + step, ..., high}`` per dimension, endpoints included.

    :param low: lower corner (scalar, or one value per dimension)
    :param high: upper corner, likewise
    :param step: spacing, likewise
    :param dim: task dimension when ``low``, ``high`` and ``step`` are all scalars
    :return: ``[n, d]`` tasks, the first dimension varying slowest; ``task_grid(-2, 2, 0.5)`` is the 81 goals of
        the paper's navigation figures
    """
    arrays = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (low, high, step)]
    n_dims = max(a.size for a in arrays) if any(a.size > 1 for a in arrays) else dim
    n_dims = check_count("dim", n_dims)
    try:
        low_arr, high_arr, step_arr = (np.broadcast_to(a, (n_dims,)) for a in arrays)
    except ValueError:
        raise ValueError(
            f"low, high and step must be scalars or have the same length, got {low!r}, {high!r}, {step!r}."
        ) from None
    if not (np.all(np.isfinite(low_arr)) and np.all(np.isfinite(high_arr)) and np.all(np.isfinite(step_arr))):
        raise ValueError("task_grid needs finite low, high and step.")
    if np.any(step_arr <= 0) or np.any(high_arr < low_arr):
        raise ValueError(f"task_grid needs step > 0 and high >= low, got low={low!r}, high={high!r}, step={step!r}.")
    counts = [int(np.floor((hi - lo) / st + 1e-9)) + 1 for lo, hi, st in zip(low_arr, high_arr, step_arr)]
    if np.prod(counts, dtype=np.float64) > MAX_GRID_TASKS:
        raise ValueError(
            f"task_grid would have {np.prod(counts, dtype=np.float64):.3g} tasks ({' x '.join(map(str, counts))}), more "
            f"than {MAX_GRID_TASKS:,}: use a larger step."
        )
    axes = [np.round(lo + st * np.arange(count), 12) for lo, st, count in zip(low_arr, step_arr, counts)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=-1)


@dataclass
class AdaptationResults:
    """
    Per-task returns of a meta-policy before and after adaptation (mean and std over episodes), and success rates
    where the env reports ``info["success"]``.

    :param tasks: ``[n, d]``
    :param pre_mean: ``[n]`` mean return of the meta (pre-adaptation) policy
    :param pre_std: ``[n]``
    :param post_mean: ``[n]`` mean return of the adapted policy on fresh episodes
    :param post_std: ``[n]``
    :param in_distribution: ``[n]`` whether the task lies in the model's training box
    :param info: how the results were made (episodes, steps, seed...)
    :param pre_success: ``[n]`` share of the pre-adaptation episodes that succeeded at some step (Meta-World's success
        rate), ``None`` where the env reports no success
    :param post_success: ``[n]`` the same for the adapted policy's episodes
    """

    tasks: np.ndarray
    pre_mean: np.ndarray
    pre_std: np.ndarray
    post_mean: np.ndarray
    post_std: np.ndarray
    in_distribution: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    pre_success: np.ndarray | None = None
    post_success: np.ndarray | None = None

    @property
    def adaptation_gain(self) -> np.ndarray:
        """``post_mean - pre_mean``: negative where the policy adapted negatively."""
        return self.post_mean - self.pre_mean

    @property
    def negative_adaptation(self) -> np.ndarray:
        """Alias of :attr:`adaptation_gain` (Deleu and Bengio, 2018): ``post - pre``, negative when adapting hurts."""
        return self.adaptation_gain

    def __len__(self) -> int:
        return len(self.tasks)

    def summary(self) -> dict[str, float]:
        """:return: mean pre/post returns and gain, and pre/post success rates where there are any, overall and in/out
        of the training box."""
        out: dict[str, float] = {}
        for name, selection in (("all", slice(None)), ("in", self.in_distribution), ("out", ~self.in_distribution)):
            if np.any(np.ones(len(self), dtype=bool)[selection]):
                out[f"{name}/pre_mean"] = float(np.mean(self.pre_mean[selection]))
                out[f"{name}/post_mean"] = float(np.mean(self.post_mean[selection]))
                out[f"{name}/adaptation_gain"] = float(np.mean(self.adaptation_gain[selection]))
                for phase, rates in (("pre", self.pre_success), ("post", self.post_success)):
                    if rates is not None:
                        out[f"{name}/{phase}_success"] = float(np.mean(rates[selection]))
        return out

    def _columns(self) -> dict[str, np.ndarray]:
        columns = {f"task_{i}": self.tasks[:, i] for i in range(self.tasks.shape[1])}
        columns.update(
            pre_mean=self.pre_mean,
            pre_std=self.pre_std,
            post_mean=self.post_mean,
            post_std=self.post_std,
            adaptation_gain=self.adaptation_gain,
            in_distribution=self.in_distribution.astype(int),
        )
        for name, rates in (("pre_success", self.pre_success), ("post_success", self.post_success)):
            if rates is not None:
                columns[name] = rates
        return columns

    def save(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write the results as CSV or JSON, chosen by the suffix of ``path``; :return: the path."""
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        columns = self._columns()
        if path.suffix == ".csv":
            with open(path, "w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(columns)
                writer.writerows(zip(*(c.tolist() for c in columns.values())))
        elif path.suffix == ".json":
            payload = {name: c.tolist() for name, c in columns.items()}
            payload["info"] = self.info
            path.write_text(json.dumps(payload, indent=2))
        else:
            raise ValueError(f"Save results to a .csv or .json file, got {str(path)!r}.")
        return path

    @classmethod
    def load(cls, path: str | pathlib.Path) -> AdaptationResults:
        """Read results written by :meth:`save` (CSV or JSON)."""
        path = pathlib.Path(path)
        if not path.exists():
            raise ValueError(f"No results file at {str(path)!r}.")
        info: dict[str, Any] = {}
        if path.suffix == ".csv":
            with open(path, newline="") as handle:
                rows = list(csv.reader(handle))
            if not rows:
                raise ValueError(f"{str(path)!r} is empty.")
            header, values = rows[0], np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
            columns = {name: values[:, i] for i, name in enumerate(header)}
        elif path.suffix == ".json":
            try:
                payload = json.loads(path.read_text())
                if not isinstance(payload, dict):
                    raise ValueError("expected a JSON object of columns")
                info = payload.pop("info", {})
                columns = {name: np.asarray(v, dtype=np.float64) for name, v in payload.items()}
            except (ValueError, TypeError) as error:
                raise ValueError(f"{str(path)!r} is not an AdaptationResults file ({error}).") from None
        else:
            raise ValueError(f"Results files are .csv or .json, got {str(path)!r}.")
        task_names = sorted((n for n in columns if n.startswith("task_")), key=lambda n: int(n.split("_")[1]))
        required = {"pre_mean", "pre_std", "post_mean", "post_std", "in_distribution"}
        if not task_names or not required <= set(columns):
            raise ValueError(f"{str(path)!r} is not an AdaptationResults file (missing {sorted(required - set(columns))}).")
        if len({column.shape for column in columns.values()}) != 1 or columns["pre_mean"].ndim != 1:
            raise ValueError(f"{str(path)!r} is not an AdaptationResults file: its columns differ in length.")
        return cls(
            tasks=np.stack([columns[n] for n in task_names], axis=-1),
            pre_mean=columns["pre_mean"],
            pre_std=columns["pre_std"],
            post_mean=columns["post_mean"],
            post_std=columns["post_std"],
            in_distribution=columns["in_distribution"].astype(bool),
            info=info,
            pre_success=columns.get("pre_success"),
            post_success=columns.get("post_success"),
        )


def merge_results(results: Sequence[AdaptationResults], converged_threshold: float | None = None) -> AdaptationResults:
    """
    Combine the results of several seeds on the same tasks: per task, the mean across seeds of the pre/post
    means, with the std across seeds in ``pre_std``/``post_std``.

    :param results: one result per seed, all on the same tasks
    :param converged_threshold: deprecated (a :class:`DeprecationWarning`): a count against this threshold of the
        seeds' mean in-distribution post-adaptation evaluation returns, in ``info["n_converged"]`` (per-seed flags in
        ``info["converged"]``). It is not the package's definition of a converged seed, which reads the training
        returns: :data:`sb3_meta.experiments.report.CONVERGED_DEFINITION` (what sweep reports count).
    :return: the merged results (``info["n_seeds"]`` seeds); success rates are the mean across seeds, where every
        seed's results have them
    """
    if len(results) == 0 or not all(isinstance(r, AdaptationResults) for r in results):
        raise ValueError(f"merge_results needs at least one AdaptationResults (and nothing else), got {results!r:.200}.")
    tasks = results[0].tasks
    for other in results[1:]:
        if other.tasks.shape != tasks.shape or not np.allclose(other.tasks, tasks):
            raise ValueError("merge_results needs results on the same tasks (same grid, same order).")
    pre = np.stack([r.pre_mean for r in results])
    post = np.stack([r.post_mean for r in results])
    info: dict[str, Any] = {"n_seeds": len(results), "seeds": [r.info.get("seed") for r in results]}
    if converged_threshold is not None:
        warnings.warn(
            "merge_results(converged_threshold=...) is deprecated: its count is not the package's definition of a "
            "converged seed (sb3_meta.experiments.report.CONVERGED_DEFINITION, counted by seed_converged); "
            "count with sb3_meta.experiments.report.seed_converged instead.",
            DeprecationWarning,
            stacklevel=2,
        )
        converged = []
        for r in results:
            inside = r.in_distribution if r.in_distribution.any() else np.ones(len(r), dtype=bool)
            converged.append(bool(np.mean(r.post_mean[inside]) >= converged_threshold))
        info.update(converged_threshold=converged_threshold, converged=converged, n_converged=int(sum(converged)))
    successes: dict[str, np.ndarray | None] = {}
    for phase in ("pre", "post"):
        per_seed = [getattr(r, f"{phase}_success") for r in results]
        successes[phase] = None if any(rates is None for rates in per_seed) else np.mean(np.stack(per_seed), axis=0)
    return AdaptationResults(
        tasks=tasks.copy(),
        pre_mean=pre.mean(axis=0),
        pre_std=pre.std(axis=0),
        post_mean=post.mean(axis=0),
        post_std=post.std(axis=0),
        in_distribution=results[0].in_distribution.copy(),
        info=info,
        pre_success=successes["pre"],
        post_success=successes["post"],
    )
