"""Cost of a MuJoCo meta-iteration per task family, as the sweeps run it: two runs side by side (uniform and
Meta-ADR, seed 0), one torch thread and one physics thread each (``sb3-meta sweep --workers 2``), at the family's
preset, for the first ``--iterations`` meta-iterations. These are the seconds per iteration that
``sb3-meta sweep --list`` and :mod:`sb3_meta.experiments.costs` use. Pause other jobs while it runs.

Seconds per iteration are the differences of ``time/time_elapsed`` in the runs' ``progress.csv`` (the first
iteration counts from the start of ``learn``); steps per iteration from ``time/total_timesteps``.

    python benchmarks/mujoco_costs.py --iterations 3
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import yaml
from bench_utils import command_line, machine_line, median_range, print_table

FAMILIES = (
    "sb3_meta/AntVelocity-v0",
    "sb3_meta/AntNavigation-v0",
    "sb3_meta/AntDirection-v0",
    "sb3_meta/HumanoidDirection-v0",
    "sb3_meta/HalfCheetahVelocity-v0",
    "sb3_meta/HalfCheetahDirection-v0",
)


def measure(env: str, iterations: int, folder: pathlib.Path) -> tuple[list[float], list[float], float]:
    """:return: seconds of every iteration of both runs, their env steps, and the sweep's wall time"""
    name = env.split("/")[-1].removesuffix("-v0")
    config = {
        "name": f"cost-{name}",
        "base": {"env": env, "iterations": iterations, "checkpoint_freq": iterations},
        "distributions": [{"label": "preset", "env_kwargs": {}}],
        "samplers": ["uniform", "meta-adr"],
        "seeds": [0],
        "resources": {"cpus_per_run": 1},
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(config))
    output = folder / name
    start = time.perf_counter()
    command = [sys.executable, "-m", "sb3_meta.cli", "sweep", str(path), "--output", str(output), "--workers", "2"]
    subprocess.run([*command, "--no-report"], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    seconds, steps = [], []
    for progress in sorted(output.glob("*/*/seed0/progress.csv")):
        with progress.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
        elapsed = [0.0] + [float(row["time/time_elapsed"]) for row in rows]
        totals = [0.0] + [float(row["time/total_timesteps"]) for row in rows]
        seconds += [b - a for a, b in zip(elapsed, elapsed[1:])]
        steps += [b - a for a, b in zip(totals, totals[1:])]
    return seconds, steps, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--families", nargs="+", default=list(FAMILIES))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for env in args.families:
            seconds, steps, wall = measure(env, args.iterations, pathlib.Path(folder))
            rows.append(
                [env, median_range(seconds, "{:.1f}"), f"{statistics.median(steps):,.0f}", f"{wall:.0f}", str(len(seconds))]
            )
            print(f"{env}: done", flush=True)
    print()
    # The runs are the sweep's processes, one torch thread each; this process's own thread count says nothing.
    print(machine_line().split(", torch threads")[0] + ", torch threads 1 per run (2 runs side by side)")
    print(command_line())
    print(f"seconds per meta-iteration, median (min-max) over both runs' first {args.iterations} iterations")
    print_table(["env", "s / iteration", "env steps / iteration", "sweep wall s", "iterations"], rows)


if __name__ == "__main__":
    main()
