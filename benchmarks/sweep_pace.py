"""The pace a sweep actually ran at: seconds per meta-iteration of its runs, from their own ``progress.csv``.

Each run logs ``time/time_elapsed`` (seconds since its ``learn`` started, whole seconds) every iteration; the
difference between consecutive rows is one iteration's wall time, with the runs sharing the machine as the sweep
ran them (``resources.cpus_per_run`` each). A resumed run restarts its clock, and a sweep paused by SIGSTOP (to time
a benchmark) shows the pause in one iteration, so the table gives the median and the quartiles, which such outliers
barely move. This is the figure ``sweep --list`` uses for a family once a sweep has measured it
(``sb3_meta.experiments.costs``).

    python benchmarks/sweep_pace.py benchmarks/results/paper-mujoco/sweep benchmarks/in-progress/paper-mujoco
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import statistics

from bench_utils import command_line, print_table


def iteration_seconds(progress: pathlib.Path) -> list[float]:
    """:return: each logged iteration's wall time, skipping the first row after every (re)start of the clock"""
    elapsed = [float(row["time/time_elapsed"]) for row in csv.DictReader(progress.open())]
    return [later - earlier for earlier, later in zip(elapsed, elapsed[1:]) if later >= earlier]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=pathlib.Path, help="sweep output folders (<distribution>/<sampler>/seed*)")
    args = parser.parse_args()
    runs: dict[pathlib.Path, pathlib.Path] = {}
    for folder in args.folders:
        for progress in sorted(folder.glob("*/*/seed*/progress.csv")):
            runs.setdefault(progress.parent.relative_to(folder), progress)  # a run published and in progress: once
    cells: dict[tuple[str, str, str], list[list[float]]] = {}
    for name, progress in runs.items():
        env = json.loads((progress.parent / "config.json").read_text())["env"]
        cells.setdefault((env, *name.parts[:2]), []).append(iteration_seconds(progress))
    for env in sorted({env for env, _, _ in cells}):
        cells[(env, "all", "all")] = [run for key, per_run in cells.items() if key[0] == env for run in per_run]
    rows = []
    for (env, distribution, sampler), per_run in sorted(cells.items()):
        seconds = [s for run in per_run for s in run]
        if len(seconds) < 2:
            continue
        q1, median, q3 = statistics.quantiles(seconds, n=4)
        rows.append([env, distribution, sampler, str(len(per_run)), str(len(seconds)), f"{median:.1f}", f"{q1:.1f}-{q3:.1f}"])
    print("Seconds per meta-iteration as the sweep ran (runs side by side), from the runs' progress.csv")
    print(command_line())
    print_table(["env", "distribution", "sampler", "runs", "iterations", "median s", "quartiles"], rows)


if __name__ == "__main__":
    main()
