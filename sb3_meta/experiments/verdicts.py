"""Verdicts on an experiment's claims, measured mechanically on the report's summary rows."""

from __future__ import annotations

import math
from typing import Any

from sb3_meta.common.statistics import MIN_VALUES_FOR_INTERVAL, difference_interval
from sb3_meta.common.statistics import verdict as interval_verdict


def judge_claims(claims: list[dict[str, Any]], rows: list[dict[str, Any]]) -> list[dict[str, str]]:
    """
    Measure each claim on the summary rows and give a verdict, mechanically (no judgement in between):

    - ``converged`` (``distribution``, ``sampler``, ``expected``): reproduced when the converged count equals
      ``expected``, else not reproduced;
    - ``better`` (``sampler``, ``baseline``, ``metric``, optional ``distributions``): ``sampler``'s ``metric`` is
      better than ``baseline``'s on a distribution when the 95% bootstrap interval of the difference of their means
      over seeds lies above zero (:func:`~sb3_meta.common.statistics.difference_interval`; "not significant"
      otherwise, and with fewer than three seeds a side); reproduced when better on every distribution, partly on
      some, not reproduced on none;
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
            if kind == "better":
                won, part = _significantly_better(ours, theirs, metric)
                parts.append(f"{distribution}: {a:.2f} vs {b:.2f}{part}")
            else:
                won = a < b
                parts.append(f"{distribution}: {a:.2f} vs {b:.2f}")
            wins += int(won)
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
        better = "significantly better" if kind == "better" else "better"
        measured = f"{claim['sampler']} vs {claim['baseline']} ({label}): {better} on {wins} of {compared}; " + "; ".join(
            parts
        )
        out.append({"claim": claim["claim"], "measured": measured, "verdict": verdict})
    return out


def _significantly_better(ours: dict[str, Any], theirs: dict[str, Any], metric: str) -> tuple[bool, str]:
    """
    :return: whether the 95% interval of ``mean(ours) - mean(theirs)`` over seeds lies above zero, and the text
        that reports it (the interval and "better" or "not significant")
    """
    key = metric.removesuffix("_mean") + "_seeds"
    values = [[v for v in row.get(key) or [] if v is not None and math.isfinite(v)] for row in (ours, theirs)]
    if min(len(v) for v in values) < MIN_VALUES_FOR_INTERVAL:
        return False, f" (fewer than {MIN_VALUES_FOR_INTERVAL} seeds a side: not significant)"
    interval = difference_interval(values[0], values[1])
    judged = interval_verdict(interval)
    return judged == "better", f", difference {interval}: {judged}"
