"""Sweeps: every run of an experiment's grid (:mod:`sb3_meta.experiments.sweep_config`), run by a local process pool
(:mod:`~sb3_meta.experiments.pool`) or by Ray Tune (:mod:`~sb3_meta.experiments.ray_backend`), resumable by folder,
then its report (:mod:`~sb3_meta.experiments.report`).

A run folder holding ``summary.json`` is finished and skipped, any other one is resumed by
:func:`~sb3_meta.experiments.runner.train_run` from its last checkpoint. The names of the sweep's parts that this
module gathered before it was split stay importable from it.
"""

from __future__ import annotations

import json
import pathlib
import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

from sb3_meta.experiments.costs import SECONDS_PER_ITERATION, describe_sweeps, estimate_hours
from sb3_meta.experiments.pool import core_slots, run_local
from sb3_meta.experiments.progress import Progress, format_duration
from sb3_meta.experiments.ray_backend import run_with_ray
from sb3_meta.experiments.report import write_report
from sb3_meta.experiments.run_execution import ELSEWHERE, RunHeld, execute_run
from sb3_meta.experiments.run_folder import ERROR_FILE, FINISHED_FILE, run_state
from sb3_meta.experiments.sweep_config import (
    PRESET_SAMPLER,
    SweepConfig,
    SweepRun,
    default_output,
    list_sweep_configs,
    load_sweep_config,
    package_config_dir,
    resolve_config,
    sweep_config_from_dict,
)
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.system import available_cores

__all__ = [
    "ELSEWHERE",
    "ERROR_FILE",
    "FINISHED_FILE",
    "PRESET_SAMPLER",
    "SECONDS_PER_ITERATION",
    "STATUS_FILE",
    "Progress",
    "RunHeld",
    "SweepConfig",
    "SweepOutcome",
    "SweepRun",
    "available_cores",
    "core_slots",
    "default_output",
    "describe_sweeps",
    "estimate_hours",
    "execute_run",
    "list_sweep_configs",
    "load_sweep_config",
    "package_config_dir",
    "resolve_config",
    "run_state",
    "run_sweep",
    "sweep_config_from_dict",
]

#: the outcome of every run of the latest sweep, in the sweep's folder
STATUS_FILE = "sweep_status.json"


@dataclass
class SweepOutcome:
    """
    What a sweep did.

    :param output: its folder
    :param results: per run label, ``{"status": "finished" | "skipped" | "elsewhere" | "failed", ...}``
    :param seconds: wall time
    :param report: the report's files (empty when no report was made)
    """

    output: pathlib.Path
    results: dict[str, dict[str, Any]]
    seconds: float
    report: dict[str, pathlib.Path] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [label for label, result in self.results.items() if result["status"] == "failed"]

    @property
    def trained(self) -> list[str]:
        return [label for label, result in self.results.items() if result["status"] == "finished"]

    @property
    def elsewhere(self) -> list[str]:
        """The runs another sweep on the same folder finished or is training."""
        return [label for label, result in self.results.items() if result["status"] == ELSEWHERE]


def run_sweep(
    sweep: SweepConfig,
    output: str | pathlib.Path | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
    report: bool = True,
    stream: TextIO | None = None,
) -> SweepOutcome:
    """
    Run every unfinished run of the grid (finished ones are skipped, started ones resumed), then write the report.

    :param sweep: the experiment
    :param output: the sweep folder (default ``runs/sweeps/<name>``)
    :param workers: runs side by side (default: cores // cpus_per_run); each gets cores // workers torch threads
    :param ray_address: run each run as a Ray Tune trial: ``"local"`` (a Ray instance on this machine),
        ``"auto"`` (the cluster this machine belongs to) or an address (``host:port``, ``ray://...``)
    :param report: write the report (:func:`sb3_meta.experiments.report.write_report`) at the end
    :param stream: where progress lines go (default stdout)
    :return: what happened to each run; the report is written even when some runs failed
    """
    stream = stream or sys.stdout
    output = pathlib.Path(output) if output is not None else default_output(sweep)
    if workers is not None:
        check_count("workers", workers, owner="run_sweep")
    output = output.resolve()
    output.mkdir(parents=True, exist_ok=True)
    cores = available_cores()
    workers = workers or max(cores // sweep.cpus_per_run, 1)
    todo = [run for run in sweep.runs if run_state(output / run.relative_dir) != "finished"]
    start = time.perf_counter()
    results: dict[str, dict[str, Any]] = {
        run.label: {"status": "skipped", "seconds": 0.0} for run in sweep.runs if run not in todo
    }
    threads = max(cores // workers, 1)
    cores_used = min(workers, len(todo)) * threads if ray_address is None else len(todo) * sweep.cpus_per_run
    progress = Progress(sweep, todo, output, max(cores_used, 1), stream)
    print(
        f"[sweep] {sweep.name}: {len(sweep.runs)} runs, {len(todo)} to do, in {output}"
        + ("" if ray_address else f" ({workers} worker{'s' if workers > 1 else ''} x {threads} torch threads)"),
        file=stream,
        flush=True,
    )
    if todo:
        progress.update(force=True)
        if ray_address is not None:
            results.update(run_with_ray(sweep, todo, output, ray_address, progress, workers=workers))
        else:
            results.update(run_local(todo, output, min(workers, len(todo)), threads, progress))
    seconds = time.perf_counter() - start
    outcome = SweepOutcome(output, results, seconds)
    _write_status(sweep, outcome)
    for label in outcome.failed:
        error_file = output / label / ERROR_FILE
        print(f"[sweep] FAILED {label}: {results[label].get('error', '')} (traceback: {error_file})", file=stream)
    for label in outcome.elsewhere:
        print(f"[sweep] {label}: {results[label].get('reason', 'done by another sweep')}", file=stream)
    print(
        f"[sweep] {len(outcome.trained)} trained, {len(sweep.runs) - len(todo)} already finished, "
        + (f"{len(outcome.elsewhere)} finished or held by another sweep, " if outcome.elsewhere else "")
        + f"{len(outcome.failed)} failed in {format_duration(seconds)}",
        file=stream,
        flush=True,
    )
    if report:
        outcome.report = write_report(sweep, output, stream=stream)
    return outcome


def _write_status(sweep: SweepConfig, outcome: SweepOutcome) -> None:
    payload = {
        "name": sweep.name,
        "source": sweep.source,
        "seconds": outcome.seconds,
        "runs": {label: outcome.results.get(label, {}) for label in (run.label for run in sweep.runs)},
    }
    (outcome.output / STATUS_FILE).write_text(json.dumps(payload, indent=2))
