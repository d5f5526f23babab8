"""Aggregation of a sweep: tables (CSV and Markdown), converged counts, claims with verdicts, and the figures.

What the report reads: each finished run's ``evaluation.json`` (the final policy, adapted on the evaluation tasks),
``progress.csv`` (for convergence) and ``curriculum.csv``. What it writes, into ``OUTPUT/report/``:

- ``summary.csv`` / ``.md``: per distribution x sampler, seeds, converged seeds, in-distribution,
  out-of-distribution and all-task post-adaptation means (mean +- std over seeds), pre-adaptation mean, gain;
- ``tasks.csv``: every evaluation task, per distribution x sampler: pre/post mean and std over seeds;
- ``table_<name>.csv`` / ``.md``: the paper's Tables 1-2 layout (rows: distributions x samplers; columns: chosen
  tasks; cells: post-adaptation mean +- std over seeds);
- ``claims.md``: each claim of the config, what was measured, and a verdict;
- ``curriculum_health.csv`` / ``.md``: per run that recorded its proposals, the checks for a sampler that
  misbehaves (:mod:`sb3_meta.experiments.curriculum_health`);
- figures: ``heatmaps.png`` (Fig. 2/3: rows distributions, columns samplers, mean over seeds) or ``curves.png``
  (Fig. 5/7) for 1D tasks, ``seeds_<sampler>.png`` (per-seed panels), ``negative_adaptation_<sampler>.png``
  (Fig. 8), ``curriculum_<sampler>.png``;
- ``report.md`` (all of it) and ``report.json`` (the numbers).

Report settings (the config's ``report:`` mapping): ``converged_threshold`` (a number, or one per distribution
label), ``converged_window`` (default 10), ``tables`` (``[{name, tasks, labels}]``), ``include`` (other package
experiments whose runs sit beside this sweep's folder, e.g. the uniform baseline of a Meta-ADR experiment),
``claims`` (see :func:`judge_claims`).
"""

from __future__ import annotations

import json
import pathlib
import sys
from typing import Any, TextIO

import numpy as np

from sb3_meta.experiments.aggregate import Cell, collect_cells, summarise
from sb3_meta.experiments.convergence import (
    CONVERGED_DEFINITION,
    POST_RETURN_KEY,
    describe_convergence,
    final_training_return,
    seed_converged,
)
from sb3_meta.experiments.curriculum_health import CURRICULUM_HEALTH_NOTE, cells_health, health_markdown
from sb3_meta.experiments.figures import write_figures
from sb3_meta.experiments.paper_figures import write_configured_figures
from sb3_meta.experiments.sweep_config import SweepConfig, default_output
from sb3_meta.experiments.tables import (
    DEFAULT_BASELINE,
    comparison_markdown,
    comparison_rows,
    markdown_table,
    summary_markdown,
    task_rows,
    task_table,
    write_csv,
)
from sb3_meta.experiments.task_claims import TASK_CLAIM_KINDS, judge_task_claims
from sb3_meta.experiments.verdicts import judge_claims

__all__ = [
    "CONVERGED_DEFINITION",
    "POST_RETURN_KEY",
    "Cell",
    "collect_cells",
    "final_training_return",
    "judge_claims",
    "seed_converged",
    "summarise",
    "write_figures",
    "write_report",
]


def _judge(claims: list[dict[str, Any]], rows: list[dict[str, Any]], cells: list[Cell]) -> list[dict[str, str]]:
    """:return: the verdict of every claim, in the config's order (summary-row claims and per-task claims)"""
    on_rows = iter(judge_claims([c for c in claims if c["kind"] not in TASK_CLAIM_KINDS], rows))
    on_tasks = iter(judge_task_claims([c for c in claims if c["kind"] in TASK_CLAIM_KINDS], cells))
    return [next(on_tasks) if claim["kind"] in TASK_CLAIM_KINDS else next(on_rows) for claim in claims]


def _write_figures(sweep: SweepConfig, cells: list[Cell], folder: pathlib.Path) -> list[pathlib.Path]:
    """The standard figures (one subfolder per env family where the grid spans several) and the configured ones."""
    env_of = {run.distribution: run.config.env for run in sweep.runs}
    families: dict[str, list[Cell]] = {}
    for cell in cells:
        families.setdefault(env_of.get(cell.distribution, ""), []).append(cell)
    paths = []
    for env, family in families.items():
        target = folder if len(families) == 1 else folder / env.split("/")[-1].split(":")[-1]
        target.mkdir(parents=True, exist_ok=True)
        paths += write_figures(family, target)
    return paths + write_configured_figures(sweep.report.get("figures") or [], cells, folder)


def _write_table(
    files: dict[str, pathlib.Path], folder: pathlib.Path, name: str, rows: list[dict[str, Any]], markdown: str
) -> None:
    """Write ``name.csv`` (``rows``) and ``name.md`` (``markdown``) into ``folder`` and record both in ``files``."""
    files[f"{name}.csv"], files[f"{name}.md"] = folder / f"{name}.csv", folder / f"{name}.md"
    write_csv(files[f"{name}.csv"], rows)
    files[f"{name}.md"].write_text(markdown)


def write_report(
    sweep: SweepConfig, output: str | pathlib.Path | None = None, stream: TextIO | None = None
) -> dict[str, pathlib.Path]:
    """
    Aggregate a sweep's finished runs into ``OUTPUT/report/`` (see the module docstring).

    :param sweep: the experiment
    :param output: the sweep folder (default ``runs/sweeps/<name>``)
    :param stream: where the summary is printed (default stdout)
    :return: name -> path of every file written
    """
    stream = stream or sys.stdout
    output = pathlib.Path(output) if output is not None else default_output(sweep)
    folder = output / "report"
    folder.mkdir(parents=True, exist_ok=True)
    cells = collect_cells(sweep, output)
    rows = [summarise(cell, sweep.report) for cell in cells]
    files: dict[str, pathlib.Path] = {}
    files["summary.csv"] = folder / "summary.csv"
    # One value per cell in the CSV; the per-seed lists stay in report.json.
    write_csv(files["summary.csv"], [{k: v for k, v in row.items() if not k.endswith("_seeds")} for row in rows])
    summary_md = summary_markdown(rows)
    files["summary.md"] = folder / "summary.md"
    files["summary.md"].write_text(summary_md)
    comparison = comparison_rows(rows)
    comparison_md = comparison_markdown(comparison) if comparison else ""
    if comparison:
        _write_table(files, folder, "comparison", comparison, comparison_md)
    every_task = task_rows(cells)
    if every_task:
        files["tasks.csv"] = folder / "tasks.csv"
        write_csv(files["tasks.csv"], every_task)
    tables = list(sweep.report.get("tables") or [])
    evaluation = sweep.runs[0].config.evaluation
    shared = all(run.config.evaluation == evaluation for run in sweep.runs)  # not so in a grid over task families
    if not tables and shared and evaluation is not None and evaluation.tasks is not None and len(evaluation.tasks) <= 12:
        tables = [{"name": "tasks", "tasks": evaluation.tasks}]
    table_md = []
    for table in tables:
        tasks = np.asarray(table["tasks"], dtype=np.float64).reshape(len(table["tasks"]), -1)
        labels = table.get("labels") or [", ".join(f"{v:g}" for v in task) for task in tasks]
        csv_rows, markdown = task_table(cells, tasks, labels)
        _write_table(files, folder, f"table_{table['name']}", csv_rows, markdown)
        table_md.append(f"### {table['name']}: post-adaptation return, mean ± std over seeds\n\n{markdown}")
    claims = _judge(sweep.report.get("claims") or [], rows, cells)
    claims_md = markdown_table(["claim", "measured", "verdict"], [[c["claim"], c["measured"], c["verdict"]] for c in claims])
    if claims:
        files["claims.md"] = folder / "claims.md"
        files["claims.md"].write_text(claims_md)
    health = cells_health(cells)
    health_md = health_markdown(health) if health else ""
    if health:
        _write_table(files, folder, "curriculum_health", health, health_md)
    for path in _write_figures(sweep, cells, folder):
        files[str(path.relative_to(folder))] = path
    for spec in sweep.report.get("figures") or []:
        if spec["kind"] == "humanoid_table" and f"{spec['name']}.md" in files:
            text_md = files[f"{spec['name']}.md"].read_text()
            table_md.append(f"### {spec['name']}: post-adaptation return, mean [95% interval] over seeds\n\n{text_md}")
    definition = describe_convergence(sweep.report, [label for label, *_ in sweep.distributions])
    missing = [label for cell in cells for label in cell.missing]
    text = [f"# {sweep.name}\n", sweep.description.strip() + "\n" if sweep.description else ""]
    text.append(f"Post-adaptation returns of the final policies (mean ± std over seeds).\n\n**Converged:** {definition}.\n")
    text.append(summary_md)
    if comparison:
        text.append(
            "### Comparison over seeds\n\nMean with its 95% bootstrap interval over seeds, the interquartile mean (5 "
            f"seeds or more), and against {DEFAULT_BASELINE}: the probability of improvement and the 95% interval of the "
            'difference; the verdict is "better" or "worse" only when that interval excludes zero.\n\n' + comparison_md
        )
    text += table_md
    if claims:
        text.append(f"### Claims\n\n{claims_md}")
    if health:
        text.append(f"### Curricula, run by run (second half of training)\n\n{CURRICULUM_HEALTH_NOTE}\n\n{health_md}")
    figures = [name for name in files if name.endswith(".png")]
    text.append("### Figures\n\n" + "\n".join(f"![{name}]({name})" for name in figures) + "\n" if figures else "")
    text.append(f"Runs not finished ({len(missing)}): {', '.join(missing)}\n" if missing else "All runs finished.\n")
    files["report.md"] = folder / "report.md"
    files["report.md"].write_text("\n".join(part for part in text if part))
    files["report.json"] = folder / "report.json"
    payload = {"name": sweep.name, "converged": definition, "summary": rows, "claims": claims, "missing": missing}
    files["report.json"].write_text(json.dumps(payload, indent=2, default=float))
    print(f"[report] {sweep.name}: {sum(len(c.results) for c in cells)} runs aggregated", file=stream)
    print(f"Converged: {definition}.", file=stream)
    print(summary_md, file=stream, end="")
    print(comparison_md, file=stream, end="")
    if claims:
        print(claims_md, file=stream, end="")
    print(f"[report] wrote {folder}/report.md and {len(files) - 1} other files", file=stream, flush=True)
    return files
