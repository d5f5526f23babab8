"""The verdicts of README and docs/experiments.md, rendered from the committed reports: one source, so that they
cannot disagree.

Sources, all under ``benchmarks/results/``: each experiment's ``report.json`` (``<experiment>/report.json`` or
``<experiment>/report/report.json``: its claims with verdicts and its summary over seeds), ``comparison.csv`` beside
a report (the comparison over seeds with bootstrap intervals), ``navigation-meta-adr/claims_intervals.md`` (the
2D-navigation claims re-derived with intervals by ``navigation_claims.py``; its verdicts replace the report's
mean-only ones) and ``mujoco-standard/table.md`` (that experiment's table and ordering verdicts); the experiments
themselves are the package configs (``sb3_meta/experiments/configs/*.yaml``).

One claim is judged by two experiments: "Meta-ADR (package default) generalizes better than uniform", by
``navigation-meta-adr`` on four boxes and ``navigation-teachers`` on +-0.5 and +-2.0. Where both ran a box with the
same settings (checked here: the configs' base, box and sampler, and the committed run folders' ``config.json``), the
seeds are pooled and judged once, by one interval method for every box: Welch's 95% t interval of the difference of
means over seeds (:func:`~sb3_meta.common.statistics.welch_difference_interval`). It is the one method both reports
support: ``navigation-meta-adr``'s report predates the per-seed lists and its run folders were not kept, so only
each cell's mean and std over its seeds exist, from which the pooled mean and std of the union are exact. A box whose
settings differ is judged per experiment, each verdict labelled.

Each block lies between ``<!-- verdicts:begin NAME -->`` and ``<!-- verdicts:end NAME -->`` in its file.

    python benchmarks/render_verdicts.py           # rewrite the blocks
    python benchmarks/render_verdicts.py --check   # exit 1 with a diff where a file differs from what it would write
"""

from __future__ import annotations

import argparse
import csv
import difflib
import json
import math
import pathlib
import re
import sys
from dataclasses import dataclass
from typing import Any

import yaml

from sb3_meta.common.statistics import Interval, verdict, welch_difference_interval

ROOT = pathlib.Path(__file__).resolve().parent.parent
BOXES = ["pm0.3", "pm0.5", "pm1.0", "pm2.0"]
PARTS = {"in": "in distribution", "out": "out of distribution"}
#: the claim two experiments judge: the package-default Meta-ADR against uniform, on the boxes both ran
POOLED_SAMPLER, POOLED_BASELINE = "meta-adr", "uniform"
POOLED_EXPERIMENTS = ["navigation-meta-adr", "navigation-teachers"]
TEACHERS = {"meta-adr": "Meta-ADR", "alp-gmm": "ALP-GMM", "boundary-adr": "BoundaryADR", "prioritized": "PrioritizedTasks"}
#: the experiments in the order of README's table (others follow by name)
ORDER = ["navigation-uniform", "navigation-meta-adr", "navigation-teachers", "mujoco-standard"]
FAMILIES = {
    "half-cheetah-direction": "HalfCheetah-Direction",
    "half-cheetah-velocity": "HalfCheetah-Velocity",
    "ant-direction": "Ant-Direction",
}


# --- reading the committed files ------------------------------------------------------------------------------------


def results(root: pathlib.Path) -> pathlib.Path:
    return root / "benchmarks" / "results"


def report_json(root: pathlib.Path, experiment: str) -> dict[str, Any] | None:
    """:return: the experiment's committed ``report.json`` (``<experiment>/`` or ``<experiment>/report/``), if any"""
    for path in (results(root) / experiment / "report.json", results(root) / experiment / "report" / "report.json"):
        if path.is_file():
            return json.loads(path.read_text())
    return None


def comparison_rows(root: pathlib.Path, experiment: str) -> list[dict[str, str]]:
    for path in (results(root) / experiment / "comparison.csv", results(root) / experiment / "report" / "comparison.csv"):
        if path.is_file():
            with open(path, newline="") as handle:
                return list(csv.DictReader(handle))
    return []


def markdown_tables(path: pathlib.Path) -> list[list[list[str]]]:
    """:return: the file's tables, each a list of rows of cells (header first, the ``---`` line dropped)"""
    tables: list[list[list[str]]] = []
    current: list[list[str]] = []
    for line in [*path.read_text().splitlines(), ""]:
        if line.startswith("|"):
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            if not all(set(cell) <= {"-", " ", ":"} for cell in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def configs(root: pathlib.Path) -> dict[str, dict[str, Any]]:
    """:return: the package's experiment configs by name (``tiny``, the test grid, left out)"""
    found = {}
    for path in sorted((root / "sb3_meta" / "experiments" / "configs").glob("*.yaml")):
        config = yaml.safe_load(path.read_text())
        if config["name"] != "tiny":
            found[config["name"]] = config
    rank = {name: index for index, name in enumerate(ORDER)}
    return dict(sorted(found.items(), key=lambda item: (rank.get(item[0], len(rank)), item[0])))


# --- small formatting helpers ---------------------------------------------------------------------------------------


def signed(value: float, digits: int = 2) -> str:
    return f"{value:+.{digits}f}"


def interval_text(interval: Interval, digits: int = 2) -> str:
    if math.isnan(interval.low):
        return f"{signed(interval.estimate, digits)} (no interval)"
    return f"{signed(interval.estimate, digits)} [{signed(interval.low, digits)}, {signed(interval.high, digits)}]"


def box_text(box: str) -> str:
    """``pm0.5`` -> ``+-0.5``"""
    return box.replace("pm", "+-", 1) if box.startswith("pm") else box


def count_verdict(better: int, judged: int) -> str:
    """The reports' rule: "better" on every box is reproduced, on some partly, on none not reproduced."""
    if judged and better == judged:
        return "reproduced"
    return "partly" if better else "not reproduced"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


# --- the pooled claim -----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """One cell's post-adaptation return over seeds: mean, std (``ddof=0``, as the reports write it) and count."""

    mean: float
    std: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.2f} +- {self.std:.2f} ({self.n})"


def pooled(cells: list[Cell]) -> Cell:
    """:return: the mean and std (``ddof=0``) of the union of the cells' seeds, exact from their moments"""
    n = sum(cell.n for cell in cells)
    mean = sum(cell.mean * cell.n for cell in cells) / n
    squares = sum(cell.n * (cell.std**2 + (cell.mean - mean) ** 2) for cell in cells)
    return Cell(mean, math.sqrt(squares / n), n)


def welch(method: Cell, baseline: Cell) -> Interval:
    return welch_difference_interval(method.mean, method.std, method.n, baseline.mean, baseline.std, baseline.n)


def summary_cell(report: dict[str, Any], box: str, sampler: str, part: str) -> Cell | None:
    for row in report["summary"]:
        if row["distribution"] == box and row["sampler"] == sampler:
            mean, std = row.get(f"{part}_post_mean"), row.get(f"{part}_post_std")
            if mean is None or std is None or not (math.isfinite(mean) and math.isfinite(std)):
                return None
            return Cell(float(mean), float(std), int(row["seeds"]))
    return None


def config_of(all_configs: dict[str, dict[str, Any]], experiment: str, sampler: str) -> dict[str, Any] | None:
    """:return: the config whose runs a report's cell of ``sampler`` holds (the experiment's or one it includes)"""
    config = all_configs[experiment]
    for name in [experiment, *config.get("report", {}).get("include", [])]:
        if any(spec_of(s)["label"] == sampler for s in all_configs[name]["samplers"]):
            return all_configs[name]
    return None


def spec_of(sampler: str | dict[str, Any]) -> dict[str, Any]:
    spec = {"sampler": sampler, "sampler_kwargs": {}} if isinstance(sampler, str) else dict(sampler)
    spec.setdefault("label", spec["sampler"])
    spec.setdefault("sampler_kwargs", {})
    return spec


def run_settings(config: dict[str, Any], box: str, sampler: str) -> dict[str, Any]:
    """:return: what a run of ``config`` on ``box`` with ``sampler`` is trained and evaluated with, by its config"""
    (distribution,) = [d for d in config["distributions"] if d["label"] == box]
    (spec,) = [spec_of(s) for s in config["samplers"] if spec_of(s)["label"] == sampler]
    base = config["base"]
    return {
        "env": base["env"],
        "env_kwargs": distribution.get("env_kwargs", {}),
        "sampler": spec["sampler"],
        "sampler_kwargs": spec["sampler_kwargs"],
        "maml_kwargs": base.get("maml_kwargs", {}),
        "iterations": distribution.get("iterations", base["iterations"]),
        "evaluation": base.get("evaluation", {}),
    }


def run_folder_differences(root: pathlib.Path, experiment: str, box: str, sampler: str, expected: dict[str, Any]) -> list[str]:
    """:return: where the committed run folders' ``config.json`` differ from ``expected`` (none kept: nothing)"""
    differences = []
    for path in sorted((results(root) / experiment / "sweep" / box / sampler).glob("seed*/config.json")):
        run = json.loads(path.read_text())
        for key, value in expected.items():
            got = run.get(key)
            if isinstance(value, dict) and isinstance(got, dict):
                got = {k: got.get(k) for k in value}
            if got != value:
                differences.append(f"{path.parent.relative_to(results(root))}: {key} {got!r}, expected {value!r}")
    return differences


def settings_differences(root: pathlib.Path, all_configs: dict[str, dict[str, Any]], box: str) -> list[str]:
    """:return: every difference of settings between the pooled experiments' runs on ``box`` (empty: poolable)"""
    differences = []
    for sampler in (POOLED_SAMPLER, POOLED_BASELINE):
        settings = []
        for experiment in POOLED_EXPERIMENTS:
            config = config_of(all_configs, experiment, sampler)
            if config is None or box not in [d["label"] for d in config["distributions"]]:
                return [f"{experiment} has no {sampler} runs on {box}"]
            settings.append(run_settings(config, box, sampler))
            differences += run_folder_differences(root, experiment, box, sampler, settings[-1])
        differences += [f"{sampler}: {key} differs" for key in settings[0] if settings[0][key] != settings[1][key]]
    return differences


@dataclass(frozen=True)
class PooledRow:
    box: str
    part: str
    parts: dict[str, tuple[Cell, Cell, Interval]]  # experiment -> (method, baseline, interval), each alone
    pooled: tuple[Cell, Cell, Interval] | None  # None where the settings differ
    differences: tuple[str, ...]


def pooled_claims(root: pathlib.Path) -> list[PooledRow]:
    """The package-default Meta-ADR against uniform, per box and part, pooled where both experiments ran it alike."""
    all_configs = configs(root)
    reports = {name: report_json(root, name) for name in POOLED_EXPERIMENTS}
    rows = []
    for part in PARTS:
        for box in BOXES:
            parts = {}
            for name, report in reports.items():
                if report is None:
                    continue
                method = summary_cell(report, box, POOLED_SAMPLER, part)
                baseline = summary_cell(report, box, POOLED_BASELINE, part)
                if method is not None and baseline is not None:
                    parts[name] = (method, baseline, welch(method, baseline))
            if not parts:
                continue
            differences = tuple(settings_differences(root, all_configs, box)) if len(parts) > 1 else ()
            together = None
            if len(parts) > 1 and not differences:
                method = pooled([cells[0] for cells in parts.values()])
                baseline = pooled([cells[1] for cells in parts.values()])
                together = (method, baseline, welch(method, baseline))
            rows.append(PooledRow(box, part, parts, together, differences))
    return rows


def judged(row: PooledRow) -> list[tuple[str, Interval]]:
    """:return: the row's verdict intervals: the pooled one, or one per experiment where pooling was not valid"""
    if row.pooled is not None or len(row.parts) == 1:
        return [("pooled" if row.pooled else next(iter(row.parts)), (row.pooled or next(iter(row.parts.values())))[2])]
    return [(name, cells[2]) for name, cells in row.parts.items()]


def pooled_summary(rows: list[PooledRow], part: str) -> str:
    """:return: the claim's verdict over the boxes (reproduced / partly / not reproduced) with each box's decision"""
    better, total, notes = 0, 0, []
    for row in rows:
        if row.part != part:
            continue
        for label, interval in judged(row):
            decision = verdict(interval)
            total += 1
            better += decision == "better"
            where = box_text(row.box) + ("" if label == "pooled" or len(row.parts) == 1 else f" ({label})")
            notes.append(f"{where} {interval_text(interval)} {decision}")
    return f"**{count_verdict(better, total)}** (better on {better} of {total}: {'; '.join(notes)})"


def pooled_runs(rows: list[PooledRow]) -> str:
    """:return: how many seeds a side each box's verdict rests on"""
    by_count: dict[str, list[str]] = {}
    for row in rows:
        if row.part == "in":
            cells = row.pooled or next(iter(row.parts.values()))
            by_count.setdefault(f"{cells[0].n} + {cells[1].n}", []).append(box_text(row.box))
    return "Meta-ADR vs uniform, seeds: " + "; ".join(f"{n} on {', '.join(boxes)}" for n, boxes in by_count.items())


def render_pooled(root: pathlib.Path, rows: list[PooledRow]) -> list[str]:
    body = []
    for row in rows:
        cells = [box_text(row.box), PARTS[row.part]]
        for name in POOLED_EXPERIMENTS:
            entry = row.parts.get(name)
            cells.append(f"{entry[0]} vs {entry[1]}: {interval_text(entry[2])}" if entry else "-")
        if row.pooled is not None:
            method, baseline, interval = row.pooled
            cells += [f"{method} vs {baseline}: {interval_text(interval)}", verdict(interval)]
        elif len(row.parts) > 1:
            cells += ["not pooled: " + "; ".join(row.differences), ", ".join(f"{n}: {verdict(i)}" for n, i in judged(row))]
        else:
            cells += ["- (one experiment)", verdict(judged(row)[0][1])]
        body.append(cells)
    alone = [f"`{name}` alone: Meta-ADR vs uniform, mean +- std (seeds): difference" for name in POOLED_EXPERIMENTS]
    header = ["box", "tasks", *alone]
    lines = table([*header, "pooled: difference [95% Welch interval]", "verdict"], body)
    boxes = list(dict.fromkeys(box_text(row.box) for row in rows if row.pooled is not None))
    folders = {
        name: sum(
            len(list((results(root) / name / "sweep" / row.box / s).glob("seed*/config.json")))
            for row in rows
            if row.pooled is not None and row.part == "in"
            for s in (POOLED_SAMPLER, POOLED_BASELINE)
        )
        for name in POOLED_EXPERIMENTS
    }
    kept = "; ".join(f"`{name}`: {count or 'none kept'}" for name, count in folders.items())
    lines += [
        "",
        f"Pooled: {', '.join(boxes) or 'no box'}. There the configs give both experiments' Meta-ADR and uniform runs the"
        " same env, box, sampler and sampler arguments, MAML arguments, iterations and evaluation, and so do the"
        f" committed run folders' `config.json` ({kept}).",
        "",
        "**The package's verdict** on the paper's claims for the package-default Meta-ADR (every box both experiments ran"
        " with the same settings pooled, one method for all):",
        "",
        f"- better than uniform in distribution: {pooled_summary(rows, 'in')};",
        f"- better than uniform out of distribution: {pooled_summary(rows, 'out')}.",
    ]
    return lines


# --- per-experiment claims ------------------------------------------------------------------------------------------


def interval_verdicts(root: pathlib.Path, experiment: str) -> dict[str, str]:
    """:return: claim -> "significantly better on k of n boxes", from ``claims_intervals.md``'s summary table"""
    path = results(root) / experiment / "claims_intervals.md"
    if not path.is_file():
        return {}
    for rows in markdown_tables(path):
        if rows[0] == ["claim", "verdict with the interval rule"]:
            return {row[0]: row[1] for row in rows[1:]}
    return {}


def counted(text: str) -> str:
    """``significantly better on 1 of 3 boxes`` -> ``partly (significantly better on 1 of 3 boxes)``"""
    match = re.search(r"(\d+) of (\d+)", text)
    if match is None:
        return text
    better, total = int(match.group(1)), int(match.group(2))
    return f"**{count_verdict(better, total)}** ({text})"


def is_pooled_claim(claim: str) -> bool:
    """Whether the claim is the package-default Meta-ADR's better in / out of distribution (judged pooled)."""
    return re.fullmatch(r"Meta-ADR generalizes better (than uniform )?(in|out of) distribution", claim) is not None


def short_claim(claim: str) -> str:
    return claim.replace(" generalizes better than uniform ", " better ").replace(" generalizes better ", " better ")


def converged_verdicts(claims: list[dict[str, Any]]) -> list[str]:
    """``uniform +-0.3 converges on 3 of 5 seeds`` claims, grouped by verdict: the seeds converged against the paper's"""
    by_verdict: dict[str, list[str]] = {}
    for claim in claims:
        match = re.fullmatch(r"uniform (\S+) converges on (\d+) of \d+ seeds", claim["claim"])
        measured = re.match(r"(\d+ of \d+) seeds converged", claim["measured"])
        if match is None or measured is None:
            return []
        by_verdict.setdefault(claim["verdict"], []).append(f"{match.group(1)} ({measured.group(1)}, paper {match.group(2)})")
    return [f"**{v}** on {', '.join(boxes)}" for v, boxes in by_verdict.items()]


def experiment_verdicts(root: pathlib.Path, experiment: str, report: dict[str, Any]) -> list[str]:
    """:return: "claim: verdict" for each claim of the report not judged pooled, the interval verdicts preferred"""
    claims = [c for c in report.get("claims", []) if not is_pooled_claim(c["claim"])]
    if claims and (grouped := converged_verdicts(claims)):
        return ["seeds converged: " + "; ".join(grouped)]
    intervals = interval_verdicts(root, experiment)
    items = []
    for claim in claims:
        name = claim["claim"]
        if name in intervals:
            items.append(f"{short_claim(name)}: {counted(intervals[name])}")
            continue
        notes = re.findall(r"(pm[\d.]+): [^;]*difference ([^;]*\]): (better|worse)", claim["measured"])
        detail = "; ".join(f"{box_text(box)} {d} {v}" for box, d, v in notes)
        items.append(f"{short_claim(name)}: **{claim['verdict']}**" + (f" ({detail})" if detail else ""))
    return items


def mujoco_standard(root: pathlib.Path) -> list[tuple[str, str, list[list[str]]]]:
    """:return: per family of ``mujoco-standard/table.md``: name, ordering verdict, the family's table rows"""
    path = results(root) / "mujoco-standard" / "table.md"
    if not path.is_file():
        return []
    (rows,) = [t for t in markdown_tables(path) if t[0][0] == "task"]
    families: list[tuple[str, str, list[list[str]]]] = []
    for row in rows[1:]:
        if row[0]:
            families.append((FAMILIES.get(row[0], row[0]), row[6], []))
        families[-1][2].append(row[1:6])
    return families


def mujoco_verdict_text(ordering: str) -> str:
    """``partly reproduced (3 seeds, ...): MAML - pretrained 181.28 [113.68, 282.40]: better; ...`` shortened"""
    head, _, tail = ordering.partition("): ")
    comparisons = re.findall(r"(\w+ - \w+) [-\d.]+ \[[^\]]*\]: ([\w ]+)", tail)
    word = head.split(" (")[0]
    return f"**{word}**" + (" (" + "; ".join(f"{c}: {v}" for c, v in comparisons) + ")" if comparisons else "")


# --- the blocks -----------------------------------------------------------------------------------------------------


def paper_of(config: dict[str, Any]) -> str:
    description = config.get("description", "")
    return description.split(": ")[0] if ": " in description else "-"


def readme_block(root: pathlib.Path) -> list[str]:
    rows = []
    pooled_rows = pooled_claims(root)
    link = "docs/experiments.md"
    for name, config in configs(root).items():
        report = report_json(root, name)
        if name == "mujoco-standard" and (families := mujoco_standard(root)):
            seeds = ", ".join(f"{family} {cells[0][1]}" for family, _, cells in families)
            verdicts = "; ".join(f"{family}: {mujoco_verdict_text(ordering)}" for family, ordering, _ in families)
            rows.append(
                [
                    f"[`{name}`]({link}#mujoco-learning-on-the-maml-papers-protocol)",
                    paper_of(config),
                    f"seeds: {seeds}",
                    "MAML > pretrained > random after one step: " + verdicts,
                ]
            )
        elif report is None:
            cut = results(root) / f"{name}-short"
            note = f"; its cut `{name}-short` measured the cost only" if cut.is_dir() else ""
            rows.append([f"`{name}`", paper_of(config), "not run at full scale", f"no report committed{note}"])
        else:
            items = experiment_verdicts(root, name, report)
            if name == "reptile":
                items += [f"HalfCheetah-Velocity, {item}" for item in reptile_half_cheetah_verdicts(root)]
            rows.append([f"[`{name}`]({anchor(name)})", paper_of(config), grid_of(report), "; ".join(items)])
        if name == POOLED_EXPERIMENTS[0]:
            rows.append(
                [
                    f"[`{'` + `'.join(POOLED_EXPERIMENTS)}`, pooled]({link}#meta-adr-against-uniform-one-verdict)",
                    paper_of(config),
                    pooled_runs(pooled_rows),
                    f"Meta-ADR better in distribution: {pooled_summary(pooled_rows, 'in')}; "
                    f"Meta-ADR better out of distribution: {pooled_summary(pooled_rows, 'out')}",
                ]
            )
    return table(["experiment", "paper", "runs", "verdicts"], rows)


def anchor(name: str) -> str:
    """:return: the docs page and section of an experiment, relative to the repository"""
    return {
        "navigation-uniform": "docs/experiments.md#the-2d-navigation-reproduction",
        "navigation-meta-adr": "docs/experiments.md#the-2d-navigation-claims-with-intervals",
        "navigation-teachers": "docs/experiments.md#teachers-compared-in-maml",
        "paper-mujoco": "docs/experiments.md#the-papers-mujoco-experiments-paper-mujoco",
        "reptile": "docs/reptile.md#results",
    }.get(name, "docs/experiments.md#the-experiments")


def grid_of(report: dict[str, Any]) -> str:
    cells = report["summary"]
    boxes = ", ".join(box_text(b) for b in dict.fromkeys(c["distribution"] for c in cells))
    samplers = ", ".join(dict.fromkeys(c["sampler"] for c in cells))
    if report.get("missing"):
        finished = sum(c["seeds"] for c in cells)
        return f"{boxes} x {samplers}: {finished} of {finished + len(report['missing'])} runs finished"
    seeds = "/".join(str(n) for n in sorted({c["seeds"] for c in cells}))
    return f"{boxes} x {samplers} x {seeds} seeds"


def navigation_reports_block(root: pathlib.Path) -> list[str]:
    """The 2D-navigation claims as the reports wrote them (the converged counts; Meta-ADR from means only)."""
    rows = []
    for name in ("navigation-uniform", "navigation-meta-adr"):
        report = report_json(root, name)
        if report is None:
            continue
        for claim in report["claims"]:
            measured = claim["measured"]
            match = re.match(r"uniform (\S+) converges", claim["claim"])
            if match:
                cell = summary_cell(report, match.group(1).replace("+-", "pm"), "uniform", "in")
                measured += f" (in-box post {cell.mean:.2f} +- {cell.std:.2f})" if cell else ""
            rows.append([f"`{name}`", claim["claim"], measured, claim["verdict"]])
    return table(["report", "claim (paper)", "measured", "verdict"], rows)


def text_tables(path: pathlib.Path) -> list[list[list[str]]]:
    """:return: the plain-text tables of a benchmark's output (``a | b`` rows under a ``--+--`` rule), header first"""
    lines = path.read_text().splitlines()
    tables: list[list[list[str]]] = []
    for index, line in enumerate(lines[1:], start=1):
        if re.fullmatch(r"-+(\+-+)+", line.strip()):
            rows = [lines[index - 1], *_rows_after(lines, index + 1)]
            tables.append([[cell.strip() for cell in row.split(" | ")] for row in rows])
    return tables


def _rows_after(lines: list[str], start: int) -> list[str]:
    rows = []
    for line in lines[start:]:
        if " | " not in line:
            break
        rows.append(line)
    return rows


def reptile_half_cheetah_results(root: pathlib.Path) -> list[tuple[str, list[list[list[str]]]]]:
    """:return: per meta step size of ``reptile_half_cheetah.py``'s committed tables: the step, its two tables"""
    paths = sorted((results(root) / "reptile").glob("half_cheetah_velocity_step*.txt"))
    return [(path.stem.removeprefix("half_cheetah_velocity_step"), text_tables(path)) for path in paths]


def reptile_half_cheetah_verdicts(root: pathlib.Path) -> list[str]:
    """:return: "meta step e: method - baseline: verdict (difference)" of each committed comparison"""
    items = []
    for step, tables in reptile_half_cheetah_results(root):
        differences = "; ".join(f"{name}: **{verdict}** ({value})" for name, value, verdict in tables[-1][1:])
        items.append(f"meta step {step}: {differences}")
    return items


def reptile_half_cheetah_block(root: pathlib.Path) -> list[str]:
    lines: list[str] = []
    for step, tables in reptile_half_cheetah_results(root):
        lines += [*([""] if lines else []), f"Meta step size {step}:", ""]
        for index, rows in enumerate(tables):
            lines += [*([""] if index else []), *table(rows[0], rows[1:])]
    return lines


def reptile_navigation_block(root: pathlib.Path) -> list[str]:
    report = report_json(root, "reptile")
    if report is None:
        return ["Not run yet."]
    rows = [[claim["claim"], claim["measured"], f"**{claim['verdict']}**"] for claim in report["claims"]]
    return table(["claim", "measured (post-adaptation return, 95% interval of the difference)", "verdict"], rows)


def copied_tables_block(root: pathlib.Path, path: pathlib.Path) -> list[str]:
    lines: list[str] = []
    for rows in markdown_tables(path):
        lines += [*([""] if lines else []), *table(rows[0], rows[1:])]
    return lines


def comparison_cell(row: dict[str, str] | None, digits: int = 1) -> tuple[str, str]:
    """:return: "mean [CI], IQM" and "difference [CI], verdict" of a comparison row (``-`` where absent)"""
    if row is None:
        return "-", "-"
    value = f"{float(row['mean']):.{digits}f} [{float(row['ci_low']):.{digits}f}, {float(row['ci_high']):.{digits}f}]"
    value += f", IQM {float(row['iqm']):.{digits}f}" if row.get("iqm") else ""
    if not row.get("difference"):
        return value, ""
    low, high = float(row["difference_low"]), float(row["difference_high"])
    difference = f"{signed(float(row['difference']), digits)} [{signed(low, digits)}, {signed(high, digits)}]"
    difference += f", {row['verdict']}"
    return value, difference


def teachers_block(root: pathlib.Path) -> list[str]:
    rows = comparison_rows(root, "navigation-teachers")
    by_key = {(r["distribution"], r["sampler"], r["tasks"]): r for r in rows}
    body = []
    for box in dict.fromkeys(r["distribution"] for r in rows):
        for index, sampler in enumerate(["uniform", *TEACHERS]):
            inside = by_key.get((box, sampler, "in"))
            if inside is None:
                continue
            in_value, in_difference = comparison_cell(inside)
            out_value, out_difference = comparison_cell(by_key.get((box, sampler, "out")))
            improvement = f"{float(inside['probability_of_improvement']):.2f}" if inside["probability_of_improvement"] else ""
            label = box_text(box) if index == 0 else ""
            body.append(
                [
                    label,
                    TEACHERS.get(sampler, sampler),
                    inside["seeds"],
                    in_value,
                    in_difference,
                    improvement,
                    out_value,
                    out_difference,
                ]
            )
    header = [
        "training box",
        "teacher",
        "seeds",
        "in-distribution post [95% CI], IQM",
        "- uniform [95% CI], verdict",
        "P(> uniform)",
        "out-of-distribution post [95% CI], IQM",
        "- uniform [95% CI], verdict",
    ]
    lines = table(header, body)
    report = report_json(root, "navigation-teachers")
    if report is not None:
        lines += [
            "",
            *table(
                ["claim", "measured", "verdict (this sweep alone)"],
                [[c["claim"], c["measured"], c["verdict"]] for c in report["claims"]],
            ),
        ]
    return lines


def mujoco_block(root: pathlib.Path) -> list[str]:
    body, verdicts = [], []
    for family, ordering, cells in mujoco_standard(root):
        for index, (method, seeds, *steps) in enumerate(cells):
            if method == "MAML":
                steps[1] = f"**{steps[1]}**"
            body.append([family if index == 0 else "", method, seeds, *steps])
        verdicts.append(f"- {family}: {ordering}")
    return [*table(["task", "method", "seeds", "0 steps", "1 step", "3 steps"], body), "", *verdicts]


def blocks(root: pathlib.Path) -> dict[pathlib.Path, dict[str, list[str]]]:
    """:return: for each file, its blocks' rendered lines by name"""
    return {
        root / "README.md": {"README": readme_block(root)},
        root / "docs" / "experiments.md": {
            "navigation-reports": navigation_reports_block(root),
            "navigation-intervals": copied_tables_block(root, results(root) / "navigation-meta-adr" / "claims_intervals.md"),
            "meta-adr-pooled": render_pooled(root, pooled_claims(root)),
            "navigation-teachers": teachers_block(root),
            "mujoco-standard": mujoco_block(root),
        },
        root / "docs" / "reptile.md": {
            "reptile-navigation": reptile_navigation_block(root),
            "reptile-half-cheetah": reptile_half_cheetah_block(root),
        },
    }


def rewrite(text: str, name: str, lines: list[str], path: pathlib.Path) -> str:
    begin, end = f"<!-- verdicts:begin {name} -->", f"<!-- verdicts:end {name} -->"
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.DOTALL)
    if len(pattern.findall(text)) != 1:
        raise SystemExit(f"{path}: needs exactly one '{begin}' ... '{end}' block")
    return pattern.sub(lambda _: "\n".join([begin, *lines, end]), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 with a diff where a file differs")
    parser.add_argument("--root", type=pathlib.Path, default=ROOT, help="the repository (default: this checkout)")
    args = parser.parse_args(argv)
    changed = []
    for path, named in blocks(args.root).items():
        old = path.read_text()
        new = old
        for name, lines in named.items():
            new = rewrite(new, name, lines, path)
        if new == old:
            continue
        changed.append(path)
        if args.check:
            sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), new.splitlines(True), str(path), str(path)))
        else:
            path.write_text(new)
    if args.check and changed:
        print(f"\n{len(changed)} file(s) differ from the reports' verdicts: run python benchmarks/render_verdicts.py")
        return 1
    for path in changed:
        print(f"rewrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
