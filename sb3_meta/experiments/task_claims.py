"""Verdicts on claims about evaluated tasks, learning curves and correlations, with the interval rule.

:func:`~sb3_meta.experiments.verdicts.judge_claims` judges claims on the report's summary rows (one number per seed
and cell). The claims here need each seed's per-task results (:class:`~sb3_meta.experiments.aggregate.Cell`) or
its learning curves; every verdict comes from a 95% interval, never from means alone:

- ``no_difference`` (``sampler``, ``baseline``, ``margin``, optional ``distributions``): the interval of the
  difference of the seeds' mean post-adaptation returns (over every evaluated task) lies inside
  ``[-margin, margin]``: "equivalent"; it excludes zero: "different"; otherwise "not significant" (neither shown).
  The margin is stated in the config, before any result;
- ``distributions_differ`` (``distributions: [a, b]``, optional ``samplers``): the same interval between two training
  distributions of one sampler, on the tasks both evaluate, excludes zero;
- ``best_near`` (``near``, ``within``, optional ``distributions``/``samplers``): per seed, the mean return on the tasks
  within ``within`` of ``near`` minus that on the others; the interval over seeds lies above zero. With
  ``out_of_distribution: true``, the near tasks are the out-of-distribution ones and the others the
  in-distribution ones farther than ``within`` (the paper's "OOD speeds near 0 beat in-distribution high speeds");
- ``trend`` (``rising``, ``not_rising``, optional ``distributions``/``samplers``): per seed and task, the
  least-squares slope of the learning curve's post-adaptation return over meta-iterations; a task "rises" when the
  interval of its slope over seeds lies above zero; reproduced when every ``rising`` task rises and no
  ``not_rising`` task does;
- ``lower_spread`` (``sampler``, ``baseline``, optional ``distributions``): the seed-to-seed variance of the mean
  return, as a ratio to the baseline's with its F interval, lies below 1;
- ``mirrored_differ`` (``distributions: [a, b]``, optional ``samplers``): the return on heading ``theta`` after
  training on ``a`` minus that on ``2 pi - theta`` after training on ``b``, paired by seed and heading; the
  interval over those pairs excludes zero;
- ``worst_task_better`` (``sampler``, ``baseline``, optional ``distributions``): per seed and distribution (pooled),
  the lowest post-adaptation return over the evaluated tasks; the interval of the difference lies above zero;
- ``correlation`` (optional ``samplers``, ``distributions``): over every evaluated task of every seed and
  distribution, Pearson's r between the post-adaptation return and post minus pre, with a bootstrap interval;
  "positive" when it lies above zero; with two samplers, whether their r differ (interval of the difference).

A claim whose runs are not finished is "not run yet"; one measured on part of its runs says "so far".
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from scipy import stats

from sb3_meta.common.statistics import (
    MIN_VALUES_FOR_INTERVAL,
    Interval,
    difference_interval,
    mean_interval,
    variance_ratio_interval,
)
from sb3_meta.evaluation.learning_curves import LEARNING_CURVES_FILE, read_learning_curves
from sb3_meta.experiments.aggregate import Cell, negative_adaptation_points

#: the claim kinds of this module
TASK_CLAIM_KINDS = (
    "no_difference",
    "distributions_differ",
    "best_near",
    "trend",
    "lower_spread",
    "mirrored_differ",
    "worst_task_better",
    "correlation",
)


def judge_task_claims(claims: list[dict[str, Any]], cells: list[Cell]) -> list[dict[str, str]]:
    """
    :param claims: the config's claims of the kinds in :data:`TASK_CLAIM_KINDS` (others are skipped)
    :param cells: the sweep's cells
    :return: ``{claim, measured, verdict}`` per claim
    """
    by_key = {(cell.distribution, cell.sampler): cell for cell in cells}
    out = []
    for claim in claims:
        if claim["kind"] not in TASK_CLAIM_KINDS:
            continue
        judge = _JUDGES[claim["kind"]]
        keys = _keys(claim, cells)
        finished = [key for key in keys if key in by_key and by_key[key].results]
        if not finished:
            out.append({"claim": claim["claim"], "measured": "-", "verdict": "not run yet"})
            continue
        measured, verdict = judge(claim, by_key)
        partial = any(by_key[key].missing for key in keys if key in by_key) or len(finished) < len(keys)
        if partial and verdict != "not run yet":
            verdict += " so far"
        out.append({"claim": claim["claim"], "measured": measured, "verdict": verdict})
    return out


def _keys(claim: dict[str, Any], cells: list[Cell]) -> list[tuple[str, str]]:
    """:return: the cells a claim reads: its distributions x its samplers (all of the sweep's where not given)"""
    distributions = claim.get("distributions") or list(dict.fromkeys(cell.distribution for cell in cells))
    named = [claim[key] for key in ("sampler", "baseline") if key in claim]
    samplers = claim.get("samplers") or named or list(dict.fromkeys(cell.sampler for cell in cells))
    return [(d, s) for d in distributions for s in samplers]


def _distributions(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> list[str]:
    return claim.get("distributions") or list(dict.fromkeys(d for d, _ in by_key))


def _samplers(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> list[str]:
    return claim.get("samplers") or list(dict.fromkeys(s for _, s in by_key))


def _seed_means(cell: Cell | None) -> list[float]:
    """:return: each seed's mean post-adaptation return over the evaluated tasks"""
    return [float(np.mean(result.post_mean)) for result in cell.results] if cell is not None else []


#: the outcome of a comparison whose sides have too few seeds for an interval
TOO_FEW = f"too few seeds (an interval needs {MIN_VALUES_FOR_INTERVAL})"


def _summary(outcomes: list[str], wanted: str, empty: str = "not run yet") -> str:
    if not outcomes:
        return empty
    if all(outcome == TOO_FEW for outcome in outcomes):
        return f"needs {MIN_VALUES_FOR_INTERVAL} seeds or more"
    if all(outcome == wanted for outcome in outcomes):
        return "reproduced"
    return "partly" if wanted in outcomes else "not reproduced"


def _no_difference(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    margin = float(claim["margin"])
    parts, outcomes = [], []
    for distribution in _distributions(claim, by_key):
        ours, theirs = (_seed_means(by_key.get((distribution, claim[k]))) for k in ("sampler", "baseline"))
        if not ours or not theirs:
            continue
        interval = difference_interval(ours, theirs)
        if math.isnan(interval.low):
            outcome = TOO_FEW
        elif -margin <= interval.low and interval.high <= margin:
            outcome = "equivalent"
        elif interval.excludes_zero():
            outcome = "different"
        else:
            outcome = "not significant"
        parts.append(f"{distribution}: {claim['sampler']} - {claim['baseline']} = {interval}: {outcome}")
        outcomes.append(outcome)
    measured = f"equivalence margin +-{margin:g}; " + "; ".join(parts)
    if not outcomes:
        return "-", "not run yet"
    if all(o == TOO_FEW for o in outcomes):
        return measured, f"needs {MIN_VALUES_FOR_INTERVAL} seeds or more a side"
    if all(o == "equivalent" for o in outcomes):
        return measured, "reproduced (equivalent)"
    if any(o == "different" for o in outcomes):
        return measured, "not reproduced (they differ)"
    return measured, "not significant (neither a difference nor equivalence shown)"


def _distribution_pairs(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> Iterator[tuple[str, Cell, Cell]]:
    """:return: per sampler of the claim, its cells on the claim's two distributions, where both have results"""
    first, second = claim["distributions"]
    for sampler in _samplers(claim, by_key):
        a, b = by_key.get((first, sampler)), by_key.get((second, sampler))
        if a is not None and b is not None and a.results and b.results:
            yield sampler, a, b


def _distributions_differ(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    first, second = claim["distributions"]
    parts, outcomes = [], []
    for sampler, a, b in _distribution_pairs(claim, by_key):
        shared = _shared_tasks(a.results[0].tasks, b.results[0].tasks)
        values = [[float(np.mean(r.post_mean[index])) for r in cell.results] for cell, index in zip((a, b), shared)]
        interval = difference_interval(values[0], values[1])
        outcome = TOO_FEW if math.isnan(interval.low) else "differ" if interval.excludes_zero() else "not significant"
        parts.append(f"{sampler}: {first} - {second} on {len(shared[0])} shared tasks = {interval}: {outcome}")
        outcomes.append(outcome)
    return "; ".join(parts), _summary(outcomes, "differ")


def _shared_tasks(tasks_a: np.ndarray, tasks_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:return: the indices, in each, of the tasks both evaluate"""
    close = np.all(np.isclose(tasks_a[:, None, :], tasks_b[None, :, :], atol=1e-6), axis=-1)
    rows, columns = np.nonzero(close)
    return rows, columns


def _best_near(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    near = np.atleast_1d(np.asarray(claim["near"], dtype=np.float64))
    within = float(claim["within"])
    ood = bool(claim.get("out_of_distribution", False))
    parts, outcomes = [], []
    for (distribution, sampler), cell in by_key.items():
        if (distribution, sampler) not in _keys(claim, list(by_key.values())) or not cell.results:
            continue
        result = cell.results[0]
        distance = np.linalg.norm(result.tasks - near, axis=1)
        is_near, in_box = distance <= within, result.in_distribution
        low, high = (is_near & ~in_box, ~is_near & in_box) if ood else (is_near, ~is_near)
        label = f"{distribution}/{sampler}"
        if not low.any() or not high.any():
            what = "out-of-distribution task near" if ood else "task on each side of the distance to"
            parts.append(f"{label}: no {what} {near.tolist()}")
            continue
        differences = [float(r.post_mean[low].mean() - r.post_mean[high].mean()) for r in cell.results]
        interval = mean_interval(differences)
        outcome = TOO_FEW if math.isnan(interval.low) else "better" if interval.low > 0 else "not significant"
        best = result.tasks[int(np.argmax(np.mean([r.post_mean for r in cell.results], axis=0)))].tolist()
        parts.append(f"{label}: near - rest = {interval} ({outcome}); best task {best}")
        outcomes.append(outcome)
    verdict = _summary(outcomes, "better", empty="not testable (no such tasks in these distributions)")
    return "; ".join(parts), verdict


def curve_slopes(run_dir: pathlib.Path) -> dict[tuple[float, ...], float]:
    """
    :return: per task of the run's learning curves, the least-squares slope of the post-adaptation return per
        100 meta-iterations (empty when the run has no learning curves)
    """
    path = run_dir / LEARNING_CURVES_FILE
    if not path.exists():
        return {}
    slopes = {}
    for task, (iterations, _pre, post) in read_learning_curves(path).items():
        if len(iterations) >= 2:
            slopes[task] = 100 * float(np.polyfit(iterations.astype(np.float64), post, 1)[0])
    return slopes


def _trend(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    rising = [tuple(np.atleast_1d(task).astype(float)) for task in claim.get("rising", [])]
    not_rising = [tuple(np.atleast_1d(task).astype(float)) for task in claim.get("not_rising", [])]
    parts, outcomes = [], []
    for key in _keys(claim, list(by_key.values())):
        cell = by_key.get(key)
        if cell is None or not cell.run_dirs:
            continue
        per_seed = [curve_slopes(run_dir) for run_dir in cell.run_dirs]
        rises: dict[tuple[float, ...], bool] = {}
        texts = []
        for task in rising + not_rising:
            values = [seed[match] for seed in per_seed if (match := _match(task, seed)) is not None]
            if not values:
                continue
            interval = mean_interval(values)
            rises[task] = bool(interval.low > 0)
            texts.append(f"{_task_text(task)}: {interval}{' rises' if rises[task] else ''}")
        if not rises:
            parts.append(f"{key[0]}/{key[1]}: no learning curves")
            continue
        if len(cell.run_dirs) < MIN_VALUES_FOR_INTERVAL:
            parts.append(f"{key[0]}/{key[1]} (slope per 100 iterations, over seeds): " + ", ".join(texts))
            outcomes.append(TOO_FEW)
            continue
        ok = all(rises.get(task, False) for task in rising) and not any(rises.get(task, False) for task in not_rising)
        outcome = "as claimed" if ok else "not as claimed"
        parts.append(f"{key[0]}/{key[1]} (slope per 100 iterations, over seeds): " + ", ".join(texts) + f": {outcome}")
        outcomes.append(outcome)
    return "; ".join(parts), _summary(outcomes, "as claimed")


def _match(task: tuple[float, ...], slopes: dict[tuple[float, ...], float]) -> tuple[float, ...] | None:
    return next((other for other in slopes if np.allclose(other, task, atol=1e-6)), None)


def _task_text(task: tuple[float, ...]) -> str:
    return ", ".join(f"{value:g}" for value in task)


def _lower_spread(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    parts, outcomes = [], []
    for distribution in _distributions(claim, by_key):
        ours, theirs = (_seed_means(by_key.get((distribution, claim[k]))) for k in ("sampler", "baseline"))
        if len(ours) < 2 or len(theirs) < 2:
            continue
        interval = variance_ratio_interval(float(np.std(ours, ddof=1)), len(ours), float(np.std(theirs, ddof=1)), len(theirs))
        outcome = "lower" if interval.high < 1 else "not significant"
        parts.append(f"{distribution}: variance ratio {interval}: {outcome}")
        outcomes.append(outcome)
    return "; ".join(parts), _summary(outcomes, "lower", empty="needs two seeds or more a side")


def _mirrored_differ(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    first, second = claim["distributions"]
    parts, outcomes = [], []
    for sampler, a, b in _distribution_pairs(claim, by_key):
        mirrored = np.mod(2 * np.pi - b.results[0].tasks, 2 * np.pi)
        rows, columns = _shared_tasks(np.mod(a.results[0].tasks, 2 * np.pi), mirrored)
        differences = [
            float(ra.post_mean[i] - rb.post_mean[j]) for ra, rb in zip(a.results, b.results) for i, j in zip(rows, columns)
        ]
        if not differences:
            continue
        interval = mean_interval(differences)
        outcome = "differ" if interval.excludes_zero() else "not significant"
        parts.append(
            f"{sampler}: {first}(theta) - {second}(2 pi - theta), {len(differences)} seed x heading pairs = {interval}: "
            f"{outcome}"
        )
        outcomes.append(outcome)
    return "; ".join(parts), _summary(outcomes, "differ")


def _worst_task_better(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    worst: dict[str, list[float]] = {claim["sampler"]: [], claim["baseline"]: []}
    for distribution in _distributions(claim, by_key):
        for sampler, values in worst.items():
            cell = by_key.get((distribution, sampler))
            values += [float(np.min(result.post_mean)) for result in cell.results] if cell is not None else []
    ours, theirs = worst[claim["sampler"]], worst[claim["baseline"]]
    if not ours or not theirs:
        return "-", "not run yet"
    interval = difference_interval(ours, theirs)
    outcome = "better" if interval.low > 0 else "not significant"
    measured = (
        f"lowest task return per seed and distribution ({len(ours)} vs {len(theirs)}): {np.mean(ours):.2f} vs "
        f"{np.mean(theirs):.2f}, difference {interval}: {outcome}"
    )
    return measured, "reproduced" if outcome == "better" else "not reproduced"


def correlation_interval(x: np.ndarray, y: np.ndarray, n_resamples: int = 2_000, seed: int = 0) -> Interval:
    """:return: Pearson's r of ``x`` and ``y`` with a 95% bootstrap interval (points resampled in pairs)"""
    r = float(stats.pearsonr(x, y).statistic)
    if len(x) < MIN_VALUES_FOR_INTERVAL:
        return Interval(r, np.nan, np.nan)
    result = stats.bootstrap(
        (x, y), _pearson, paired=True, vectorized=False, n_resamples=n_resamples, method="percentile", rng=seed
    )
    return Interval(r, float(result.confidence_interval.low), float(result.confidence_interval.high))


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    return float(stats.pearsonr(x, y).statistic) if np.std(x) > 0 and np.std(y) > 0 else 0.0


def _correlation(claim: dict[str, Any], by_key: dict[tuple[str, str], Cell]) -> tuple[str, str]:
    distributions = _distributions(claim, by_key)
    parts, positive, points = [], [], {}
    for sampler in _samplers(claim, by_key):
        pooled = negative_adaptation_points([by_key[(d, sampler)] for d in distributions if (d, sampler) in by_key])
        x, y = pooled.get(sampler, (np.zeros(0), np.zeros(0)))
        if len(x) < MIN_VALUES_FOR_INTERVAL:
            continue
        points[sampler] = (x, y)
        interval = correlation_interval(x, y)
        positive.append(interval.low > 0)
        parts.append(f"{sampler}: r = {interval} over {len(x)} tasks x seeds{' (positive)' if interval.low > 0 else ''}")
    if not parts:
        return "-", "not run yet"
    unchanged = True
    if len(points) == 2:
        (x1, y1), (x2, y2) = points.values()
        difference = _correlation_difference(x1, y1, x2, y2)
        unchanged = not difference.excludes_zero()
        parts.append(f"difference of r: {difference}: {'not significant' if unchanged else 'different'}")
    verdict = "reproduced" if all(positive) and unchanged else "partly" if any(positive) else "not reproduced"
    return "; ".join(parts), verdict


def _correlation_difference(
    x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray, n_resamples: int = 2_000, seed: int = 0
) -> Interval:
    """:return: ``r(x1, y1) - r(x2, y2)`` with a bootstrap interval, each sample's pairs resampled on their own"""
    rng = np.random.default_rng(seed)
    estimate = _pearson(x1, y1) - _pearson(x2, y2)
    draws = []
    for _ in range(n_resamples):
        i, j = rng.integers(0, len(x1), len(x1)), rng.integers(0, len(x2), len(x2))
        draws.append(_pearson(x1[i], y1[i]) - _pearson(x2[j], y2[j]))
    low, high = np.percentile(draws, [2.5, 97.5])
    return Interval(estimate, float(low), float(high))


_JUDGES: dict[str, Callable[[dict[str, Any], dict[tuple[str, str], Cell]], tuple[str, str]]] = {
    "no_difference": _no_difference,
    "distributions_differ": _distributions_differ,
    "best_near": _best_near,
    "trend": _trend,
    "lower_spread": _lower_spread,
    "mirrored_differ": _mirrored_differ,
    "worst_task_better": _worst_task_better,
    "correlation": _correlation,
}
