"""The 2D-navigation claims re-derived with intervals, from the committed reports alone (no re-training).

The navigation-uniform / navigation-meta-adr reports kept each cell's mean and standard deviation over its 5 seeds
(``summary.csv``) and each goal's mean over seeds (``tasks.csv``), not the seeds' values, so the interval of a
difference over seeds is Welch's t interval from those statistics
(:func:`~sb3_meta.common.statistics.welch_difference_interval`), and the seed-to-seed variance claim uses the
F interval of the ratio of the in-box variances (:func:`~sb3_meta.common.statistics.variance_ratio_interval`).
A second interval treats the grid's goals as the unit: a bootstrap over the goals of the paired per-goal difference
of the seed means, stratified by the report's in/out flag. "better" needs the seed interval of the difference
above zero; "not significant" otherwise.

    python benchmarks/navigation_claims.py [--report benchmarks/results/navigation-meta-adr]
"""

from __future__ import annotations

import csv
import pathlib

from bench_utils import RESULTS, command_line, make_parser, parse, print_table

from sb3_meta.common.statistics import mean_interval, variance_ratio_interval, verdict, welch_difference_interval

BOXES = ["pm0.3", "pm0.5", "pm1.0", "pm2.0"]
METHODS = {"meta-adr": "Meta-ADR", "meta-adr-adr-defaults": "Meta-ADR (ADR defaults)"}


def read_csv(path: pathlib.Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def task_interval(tasks: list[dict[str, str]], box: str, sampler: str, in_distribution: str) -> str:
    """:return: the bootstrap interval over goals of the paired per-goal difference ``sampler - uniform``"""

    def by_goal(name: str) -> dict[tuple[str, str], float]:
        return {
            (r["task_0"], r["task_1"]): float(r["post_mean"])
            for r in tasks
            if r["distribution"] == box and r["sampler"] == name and r["in_distribution"] == in_distribution
        }

    method, baseline = by_goal(sampler), by_goal("uniform")
    differences = [method[goal] - baseline[goal] for goal in method if goal in baseline]
    if len(differences) < 2:
        return "-"
    return f"{mean_interval(differences)} ({len(differences)} goals)"


def main() -> None:
    parser = make_parser(__doc__, threads=None)
    parser.add_argument("--report", type=pathlib.Path, default=RESULTS / "navigation-meta-adr")
    parser.add_argument("--output", type=pathlib.Path, default=None, help="markdown file (default REPORT/claims_intervals.md)")
    args = parse(parser)
    summary = {(r["distribution"], r["sampler"]): r for r in read_csv(args.report / "summary.csv")}
    tasks = read_csv(args.report / "tasks.csv")
    rows, verdicts = [], []
    for sampler, label in METHODS.items():
        for metric, flag, claim in (("in", "1", "in distribution"), ("out", "0", "out of distribution")):
            counts = [0, 0]
            for box in BOXES:
                method, baseline = summary.get((box, sampler)), summary.get((box, "uniform"))
                if method is None or baseline is None or method[f"{metric}_post_mean"] in ("", "nan"):
                    continue
                stats_ = [float(method[f"{metric}_post_{k}"]) for k in ("mean", "std")]
                base = [float(baseline[f"{metric}_post_{k}"]) for k in ("mean", "std")]
                interval = welch_difference_interval(
                    stats_[0], stats_[1], int(method["seeds"]), base[0], base[1], int(baseline["seeds"])
                )
                decision = verdict(interval)
                counts[0] += decision == "better"
                counts[1] += 1
                rows.append(
                    [
                        f"{label} generalizes better {claim}",
                        box,
                        f"{stats_[0]:.2f} +- {stats_[1]:.2f} vs {base[0]:.2f} +- {base[1]:.2f}",
                        str(interval),
                        task_interval(tasks, box, sampler, flag),
                        decision,
                    ]
                )
            verdicts.append(
                [f"{label} generalizes better {claim}", f"significantly better on {counts[0]} of {counts[1]} boxes"]
            )
        counts = [0, 0]
        for box in BOXES:
            method, baseline = summary.get((box, sampler)), summary.get((box, "uniform"))
            if method is None or baseline is None:
                continue
            ratio = variance_ratio_interval(
                float(method["in_post_std"]), int(method["seeds"]), float(baseline["in_post_std"]), int(baseline["seeds"])
            )
            lower = bool(ratio.high < 1)
            counts[0] += lower
            counts[1] += 1
            rows.append(
                [
                    f"{label} reduces the seed-to-seed variance",
                    box,
                    f"in-box std over seeds {float(method['in_post_std']):.2f} vs {float(baseline['in_post_std']):.2f}",
                    f"variance ratio {ratio}",
                    "-",
                    "lower" if lower else ("higher" if ratio.low > 1 else "not significant"),
                ]
            )
        verdicts.append(
            [f"{label} reduces the seed-to-seed variance", f"significantly lower on {counts[0]} of {counts[1]} boxes"]
        )
    headers = [
        "claim",
        "box",
        "mean +- std over seeds (method vs uniform)",
        "difference [95% CI, seeds]",
        "[95% CI, goals]",
        "verdict",
    ]
    print_table(headers, rows)
    print()
    print_table(["claim", "verdict with the interval rule"], verdicts)
    print(command_line())
    output = args.output or args.report / "claims_intervals.md"
    lines = [
        "# The 2D-navigation claims with intervals",
        "",
        f"Made by `{command_line().removeprefix('command: ')}` from `summary.csv` and `tasks.csv` beside it "
        "(5 seeds per cell). Difference: method - uniform, Welch's 95% t interval over seeds from the means and "
        "stds; goals: a bootstrap over the grid's goals of the paired per-goal difference of seed means. "
        'Verdict "better" needs the seed interval above zero. Variance: the F interval of the ratio of the '
        'in-box variances over seeds; "lower" needs it below 1.',
        "",
        "| " + " | ".join(headers) + " |",
        "| " + " | ".join("---" for _ in headers) + " |",
        *("| " + " | ".join(row) + " |" for row in rows),
        "",
        "| claim | verdict with the interval rule |",
        "| --- | --- |",
        *("| " + " | ".join(row) + " |" for row in verdicts),
        "",
    ]
    output.write_text("\n".join(lines))
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
