"""Under-load benchmark: seconds per Navigation2D meta-iteration of the design card's usage,
``MAML("MlpPolicy", "sb3_meta/Navigation2D-v0", sampler=MetaADR())`` (README's main job: second order, 20 tasks x
20 episodes x 100 steps), with ``threads=1``, ``threads=2`` and the default (``threads="auto"``, torch at its own
default of one thread per core, as in a fresh interpreter), on a quiet machine and with one core kept busy by a CPU
burner this script starts and stops itself (a second Python process spinning in a loop).

Bars: with one core busy, the default takes at most 1.3x the 1-thread iteration under the same load (issue 30;
issue 19 asked 1.2x of ``sb3-meta train --threads auto``, which runs the same code); quiet, it keeps at least 90%
of the 2-thread speed.

    python benchmarks/under_load.py --iterations 5
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import time

import torch as th
from bench_utils import busy_and_stolen, command_line, cpu_times, machine_line, median_range, print_table
from stable_baselines3.common.callbacks import BaseCallback

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.utils.system import available_cores

SETTINGS = ("threads=1", "threads=2", "default (auto)")


class IterationClock(BaseCallback):
    """Wall time of each meta-iteration, from one rollout start to the next, and torch's threads in each."""

    def __init__(self) -> None:
        super().__init__()
        self.starts: list[float] = []
        self.threads: list[int] = []

    def _on_rollout_start(self) -> None:
        self.starts.append(time.perf_counter())

    def _on_rollout_end(self) -> None:
        # After every callback's rollout start (the algorithm's own AdaptiveThreads runs last) and the collection.
        self.threads.append(th.get_num_threads())

    def _on_training_end(self) -> None:
        self.starts.append(time.perf_counter())

    def _on_step(self) -> bool:
        return True

    def seconds(self) -> list[float]:
        return [b - a for a, b in zip(self.starts, self.starts[1:])]


def measure(setting: str, iterations: int, warmup: int, seed: int) -> tuple[list[float], list[int]]:
    """:return: seconds of each measured iteration and the torch threads each ran with"""
    th.set_num_threads(available_cores())  # torch's own default in a fresh interpreter
    kwargs = {} if setting.startswith("default") else {"threads": int(setting.split("=")[1])}
    clock = IterationClock()
    model = sb3_meta.MAML("MlpPolicy", "sb3_meta/Navigation2D-v0", sampler=sb3_meta.MetaADR(), seed=seed, **kwargs)
    model.learn(10**9, callback=[clock, StopTrainingOnMaxIterations(warmup + iterations)])
    # The stop cancels one more iteration after the last: only the completed ones count.
    return clock.seconds()[warmup : warmup + iterations], clock.threads[warmup : warmup + iterations]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write the raw numbers to this JSON file")
    args = parser.parse_args()
    times_before = cpu_times()
    results: dict[str, dict[str, tuple[list[float], list[int]]]] = {}
    for load in ("quiet", "one core busy"):
        burner = None
        if load != "quiet":
            burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            time.sleep(1.0)
        try:
            results[load] = {setting: measure(setting, args.iterations, args.warmup, args.seed) for setting in SETTINGS}
        finally:
            if burner is not None:
                burner.kill()
                burner.wait()
        print(f"{load}: done", flush=True)
    times_after = cpu_times()
    median = {load: {s: statistics.median(r[s][0]) for s in SETTINGS} for load, r in results.items()}
    rows = []
    for load, measured in results.items():
        row = [load]
        for setting in SETTINGS:
            seconds, threads = measured[setting]
            row.append(f"{median_range(seconds, '{:.2f}')} [{'/'.join(str(t) for t in sorted(set(threads)))}]")
        rows.append(row)
    default, one, two = SETTINGS[2], SETTINGS[0], SETTINGS[1]
    busy_ratio = median["one core busy"][default] / median["one core busy"][one]
    quiet_speed = median["quiet"][two] / median["quiet"][default]
    print()
    print(machine_line().replace(f"torch threads {th.get_num_threads()}", "torch threads per column"))
    print(command_line())
    print(f"burner: one Python process spinning; {busy_and_stolen(times_before, times_after)}")
    print(f"seconds per meta-iteration, median (min-max) of {args.iterations} after {args.warmup} warm-up; [threads used]")
    print()
    print_table(["load", *SETTINGS], rows)
    print()
    print(f"one core busy: default / 1 thread = {busy_ratio:.2f} (bar <= 1.3: {'met' if busy_ratio <= 1.3 else 'NOT met'})")
    quiet_verdict = "met" if quiet_speed >= 0.9 else "NOT met"
    print(f"quiet: default speed / 2-thread speed = {quiet_speed:.2f} (bar >= 0.9: {quiet_verdict})")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"command": command_line(), "results": results}, indent=1))


if __name__ == "__main__":
    main()
