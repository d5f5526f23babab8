"""Checks of an experiment config's ``report:`` settings (see :mod:`sb3_meta.experiments.report`), when it is read."""

from __future__ import annotations

from typing import Any

from sb3_meta.experiments.config import ConfigError, EvaluationConfig, expect_count
from sb3_meta.experiments.convergence import DEFAULT_WINDOW
from sb3_meta.utils.checks import is_number

_REPORT_KEYS = {"converged_threshold", "converged_window", "tables", "include", "claims", "figures"}
#: the figure kinds a report may list under ``figures`` (:mod:`sb3_meta.experiments.paper_figures`)
FIGURE_KINDS = ("return_by_task", "learning_curves", "goal_heatmaps", "negative_adaptation", "humanoid_table")
#: the summary columns a ``better`` claim may compare
_METRICS = {"in_post_mean", "out_post_mean", "all_post_mean"}
#: what each kind of claim must name
_CLAIM_KEYS = {
    "converged": {"distribution", "sampler", "expected"},
    "better": {"sampler", "baseline", "metric"},
    "lower_seed_std": {"sampler", "baseline"},
    # judged on each seed's per-task results (sb3_meta.experiments.task_claims)
    "no_difference": {"sampler", "baseline", "margin"},
    "distributions_differ": {"distributions"},
    "best_near": {"near", "within"},
    "trend": {"rising"},
    "lower_spread": {"sampler", "baseline"},
    "mirrored_differ": {"distributions"},
    "worst_task_better": {"sampler", "baseline"},
    "correlation": set(),
}
_CLAIM_KINDS = set(_CLAIM_KEYS)


def check_report_config(
    report: dict[str, Any], source: str, distributions: list[str], evaluation: EvaluationConfig | None
) -> None:
    """
    Check the ``report:`` settings of an experiment config.

    :param report: the settings
    :param source: the config's file, for error messages
    :param distributions: the labels of the experiment's training distributions
    :param evaluation: the evaluation of its first run (table tasks must match its task dimension)
    :raises ConfigError: naming the file and the key (``report.<key>``)
    """
    unknown = sorted(set(report) - _REPORT_KEYS)
    if unknown:
        raise ConfigError(source, f"report.{unknown[0]}", f"unknown key (known: {', '.join(sorted(_REPORT_KEYS))})")
    threshold = report.get("converged_threshold")
    if isinstance(threshold, dict):
        missing = [label for label in distributions if label not in threshold]
        extra = sorted(set(threshold) - set(distributions))
        if missing or extra or not all(is_number(v) for v in threshold.values()):
            raise ConfigError(
                source, "report.converged_threshold", f"needs one number per distribution {distributions}, got {threshold!r}"
            )
    elif threshold is not None and not is_number(threshold):
        raise ConfigError(
            source, "report.converged_threshold", f"expected a number or one per distribution, got {threshold!r}"
        )
    window = report.get("converged_window", DEFAULT_WINDOW)
    expect_count(source, "report.converged_window", window)
    task_dim = evaluation.task_array(1).shape[1] if evaluation else None
    _check_tables(source, report.get("tables") or [], task_dim)
    include = report.get("include") or []
    if not isinstance(include, list) or not all(isinstance(name, str) for name in include):
        raise ConfigError(source, "report.include", f"expected a list of experiment names, got {include!r}")
    _check_claims(source, report.get("claims") or [], threshold is not None)
    _check_figures(source, report.get("figures") or [], distributions)


def _check_figures(source: str, figures: Any, distributions: list[str]) -> None:
    if not isinstance(figures, list):
        raise ConfigError(source, "report.figures", f"expected a list of {{kind, name, distributions}}, got {figures!r}")
    for index, figure in enumerate(figures):
        key = f"report.figures[{index}]"
        if not isinstance(figure, dict) or set(figure) - {"kind", "name", "distributions", "title"} or "name" not in figure:
            raise ConfigError(source, key, f"expected {{kind, name, distributions, title}}, got {figure!r}")
        if figure.get("kind") not in FIGURE_KINDS:
            raise ConfigError(source, f"{key}.kind", f"expected one of {', '.join(FIGURE_KINDS)}, got {figure.get('kind')!r}")
        unknown = sorted(set(figure.get("distributions") or []) - set(distributions))
        if unknown:
            raise ConfigError(source, f"{key}.distributions", f"unknown distribution {unknown[0]!r} (known: {distributions})")


def _check_tables(source: str, tables: list[Any], task_dim: int | None) -> None:
    for index, table in enumerate(tables):
        key = f"report.tables[{index}]"
        if not isinstance(table, dict) or set(table) - {"name", "tasks", "labels"} or not {"name", "tasks"} <= set(table):
            raise ConfigError(source, key, f"expected {{name, tasks, labels}}, got {table!r}")
        tasks = table["tasks"]
        if not isinstance(tasks, list) or not tasks or not all(isinstance(t, list) and all(map(is_number, t)) for t in tasks):
            raise ConfigError(source, f"{key}.tasks", f"expected a list of tasks (lists of numbers), got {tasks!r}")
        if task_dim is not None and any(len(t) != task_dim for t in tasks):
            raise ConfigError(
                source, f"{key}.tasks", f"tasks must have {task_dim} values like the evaluation tasks, got {tasks!r}"
            )
        labels = table.get("labels")
        if labels is not None and (not isinstance(labels, list) or len(labels) != len(tasks)):
            raise ConfigError(source, f"{key}.labels", f"expected one label per task ({len(tasks)}), got {labels!r}")


def _check_claims(source: str, claims: list[Any], has_threshold: bool) -> None:
    for index, claim in enumerate(claims):
        key = f"report.claims[{index}]"
        if not isinstance(claim, dict) or "claim" not in claim or claim.get("kind") not in _CLAIM_KINDS:
            raise ConfigError(
                source, key, f"expected {{claim: text, kind: one of {sorted(_CLAIM_KINDS)}, ...}}, got {claim!r}"
            )
        missing = sorted(_CLAIM_KEYS[claim["kind"]] - set(claim))
        if missing:
            raise ConfigError(source, key, f"a {claim['kind']!r} claim needs {missing[0]!r}")
        if claim["kind"] == "better" and claim["metric"] not in _METRICS:
            raise ConfigError(source, f"{key}.metric", f"expected one of {sorted(_METRICS)}, got {claim['metric']!r}")
        pair = claim.get("distributions")
        if claim["kind"] in ("distributions_differ", "mirrored_differ") and (not isinstance(pair, list) or len(pair) != 2):
            raise ConfigError(source, f"{key}.distributions", f"a {claim['kind']!r} claim compares two, got {pair!r}")
        if claim["kind"] == "no_difference" and (not is_number(claim["margin"]) or claim["margin"] <= 0):
            raise ConfigError(source, f"{key}.margin", f"expected a number > 0 (in return units), got {claim['margin']!r}")
        if claim["kind"] == "converged" and not has_threshold:
            raise ConfigError(source, key, "a 'converged' claim needs report.converged_threshold")
