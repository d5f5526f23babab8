"""Under-load benchmark: seconds per Navigation2D meta-iteration (README's main job: second order, 20 tasks x 20
episodes x 100 steps) with 1 torch thread, 2 threads and ``AdaptiveThreads`` (``sb3-meta train``'s default), on a
quiet machine and with one core kept busy by a CPU burner this script starts and stops itself (a second Python
process spinning in a loop).

Bars (issue 19): with one core busy, the adaptive choice takes at most 1.2x the 1-thread iteration under the same
load; quiet, it keeps at least 90% of the 2-thread speed.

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

SETTINGS = ("1 thread", "2 threads", "auto")


class IterationClock(BaseCallback):
    """Wall time of each meta-iteration, from one rollout start to the next."""

    def __init__(self) -> None:
        super().__init__()
        self.starts: list[float] = []

    def _on_rollout_start(self) -> None:
        self.starts.append(time.perf_counter())

    def _on_training_end(self) -> None:
        self.starts.append(time.perf_counter())

    def _on_step(self) -> bool:
        return True

    def seconds(self) -> list[float]:
        return [b - a for a, b in zip(self.starts, self.starts[1:])]


def measure(setting: str, iterations: int, warmup: int, seed: int) -> tuple[list[float], list[int]]:
    """:return: seconds of each measured iteration and the torch threads each ran with"""
    callbacks: list[BaseCallback] = [StopTrainingOnMaxIterations(warmup + iterations)]
    adaptive = None
    if setting == "auto":
        adaptive = sb3_meta.AdaptiveThreads()
        callbacks.append(adaptive)
        th.set_num_threads(2)
    else:
        th.set_num_threads(int(setting.split()[0]))
    clock = IterationClock()
    model = sb3_meta.MAML("MlpPolicy", "sb3_meta/Navigation2D-v0", seed=seed, device="cpu")
    model.learn(10**9, callback=[clock, *callbacks])
    threads = adaptive.history if adaptive is not None else [th.get_num_threads()] * (warmup + iterations)
    # The stop cancels one more iteration after the last: only the completed ones count.
    return clock.seconds()[warmup : warmup + iterations], threads[warmup : warmup + iterations]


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
    busy_ratio = median["one core busy"]["auto"] / median["one core busy"]["1 thread"]
    quiet_speed = median["quiet"]["2 threads"] / median["quiet"]["auto"]
    print()
    print(machine_line().replace(f"torch threads {th.get_num_threads()}", "torch threads per column"))
    print(command_line())
    print(f"burner: one Python process spinning; {busy_and_stolen(times_before, times_after)}")
    print(f"seconds per meta-iteration, median (min-max) of {args.iterations} after {args.warmup} warm-up; [threads used]")
    print()
    print_table(["load", *SETTINGS], rows)
    print()
    print(f"one core busy: auto / 1 thread = {busy_ratio:.2f} (bar <= 1.2: {'met' if busy_ratio <= 1.2 else 'NOT met'})")
    print(f"quiet: auto speed / 2-thread speed = {quiet_speed:.2f} (bar >= 0.9: {'met' if quiet_speed >= 0.9 else 'NOT met'})")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"command": command_line(), "results": results}, indent=1))


if __name__ == "__main__":
    main()
