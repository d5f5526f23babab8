"""Publish a sweep that runs across sessions: its finished runs' results into ``benchmarks/results/<sweep>/sweep/``,
the report beside them, and its running state (checkpoints included) kept in ``benchmarks/in-progress/<sweep>/``.

A sweep that outlives a session (``paper-mujoco``) runs with ``--output benchmarks/in-progress/<sweep>``; its
running state is committed there, so the next session resumes it with the same command. This script copies every
finished run's results (config, progress, evaluation, learning curves, curriculum, summary: no model, checkpoint,
lock or figure) into the results folder, writes the report there (``sb3-meta sweep <sweep> --report``, its figures
stored as 256-colour PNGs by ``compress_figures.py``), renders README's and the docs' verdict tables from the
reports again (``render_verdicts.py``, so that they stay in step with the report), and, once every run has finished,
empties the in-progress folder.

    python benchmarks/publish_sweep.py paper-mujoco
"""

from __future__ import annotations

import argparse
import io
import pathlib
import shutil

import render_verdicts
from compress_figures import compress_figures

from sb3_meta.experiments.report import write_report
from sb3_meta.experiments.run_folder import is_finished
from sb3_meta.experiments.sweep_config import load_sweep_config

ROOT = pathlib.Path(__file__).resolve().parent
#: what a published run keeps
KEPT = (
    "config.json",
    "progress.csv",
    "evaluation.json",
    "evaluation.csv",
    "learning_curves.csv",
    "curriculum.csv",
    "summary.json",
)


def publish(name: str, in_progress: pathlib.Path, results: pathlib.Path) -> tuple[int, int]:
    """:return: the finished runs published and the runs of the grid"""
    sweep = load_sweep_config(name)
    finished = 0
    for run in sweep.runs:
        source = in_progress / run.relative_dir
        if not is_finished(source):
            continue
        finished += 1
        target = results / "sweep" / run.relative_dir
        target.mkdir(parents=True, exist_ok=True)
        for file in KEPT:
            if (source / file).exists():
                shutil.copy2(source / file, target / file)
    if finished:
        write_report(sweep, results / "sweep", stream=io.StringIO())
        report = results / "sweep" / "report"
        if (results / "report").exists():
            shutil.rmtree(results / "report")
        shutil.move(str(report), str(results / "report"))
        compress_figures(results / "report")
    if finished == len(sweep.runs) and in_progress.exists():
        shutil.rmtree(in_progress)
    return finished, len(sweep.runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep", help="the package experiment's name, e.g. paper-mujoco")
    args = parser.parse_args()
    finished, total = publish(args.sweep, ROOT / "in-progress" / args.sweep, ROOT / "results" / args.sweep)
    print(f"{args.sweep}: {finished} of {total} runs finished and published in benchmarks/results/{args.sweep}/")
    render_verdicts.main([])


if __name__ == "__main__":
    main()
