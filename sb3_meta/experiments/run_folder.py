"""What a run folder's files say about its run: finished, started or new, and how far it got.

:func:`~sb3_meta.experiments.runner.train_run` writes :data:`FINISHED_FILE` last, so its presence is the one test of
a finished run, for the runner (skip), the sweeps (what to do) and the reports (what to aggregate).
"""

from __future__ import annotations

import pathlib

#: the file whose presence marks a finished run (written last by ``train_run``)
FINISHED_FILE = "summary.json"
#: traceback of a run's last failure in a sweep, in its folder
ERROR_FILE = "error.log"


def is_finished(run_dir: str | pathlib.Path) -> bool:
    """:return: whether the run in ``run_dir`` has finished (its ``summary.json`` exists)."""
    return (pathlib.Path(run_dir) / FINISHED_FILE).exists()


def run_state(run_dir: pathlib.Path) -> str:
    """:return: ``"finished"`` (has ``summary.json``), ``"started"`` (a folder without it) or ``"new"``."""
    if is_finished(run_dir):
        return "finished"
    return "started" if run_dir.exists() else "new"


def iterations_done(run_dir: pathlib.Path, iterations: int) -> int:
    """:return: meta-iterations a run of ``iterations`` has logged (for an ETA; approximate for a resumed run)."""
    if is_finished(run_dir):
        return iterations
    progress = run_dir / "progress.csv"
    if not progress.exists():
        return 0
    with open(progress, "rb") as handle:
        rows = sum(1 for _ in handle) - 1
    return min(max(rows, 0), iterations)
