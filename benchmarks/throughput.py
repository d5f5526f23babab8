"""Throughput benchmark: MAML's sampling steps per second with worker processes, against the raw single-process
``env.step`` rate of the same env measured in the same run, on the reference batch sizes (40 tasks x 20 episodes
x 100 steps, pre- and post-adaptation: 160k steps per meta-iteration).

Columns: ``raw`` is one env's ``env.step`` rate in this process (random actions, reset when an episode ends), for
the task env (``task``) and for the gymnasium env it is built on (``base``: Ant-v5, HalfCheetah-v5, Humanoid-v5,
the same physics; the same actions); the faster of the two is the raw rate the bars compare with. ``sampling`` is
MAML's collection rate (env steps, policy forward and bookkeeping, all sub-envs of one vectorised step at once);
``x raw`` divides it by the raw rate (bar: >= 1.7 with 2 workers on 2 cores); ``iteration`` is one whole
meta-iteration (sampling, inner steps, TRPO step) and ``/ ideal`` divides it by the time its steps would take at
the raw rate on every core (bar: <= 1.25). The first iteration also starts the workers; it is left out of the
medians and its extra time is the ``start-up`` column.

    python benchmarks/throughput.py --workers 2 --iterations 3
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import time

import gymnasium as gym
import torch as th
from bench_utils import busy_and_stolen, command_line, cpu_times, machine_line, median_range, print_table
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.envs.subproc_task_vec_env import available_cores
from sb3_meta.presets import preset_for

ENVS = ["sb3_meta/AntVelocity-v0", "sb3_meta/HalfCheetahVelocity-v0", "sb3_meta/HumanoidDirection-v0"]
#: the gymnasium env each task env steps (the same model and frame skip)
BASE_ENVS = {
    "sb3_meta/AntVelocity-v0": "Ant-v5",
    "sb3_meta/AntDirection-v0": "Ant-v5",
    "sb3_meta/AntNavigation-v0": "Ant-v5",
    "sb3_meta/HalfCheetahVelocity-v0": "HalfCheetah-v5",
    "sb3_meta/HalfCheetahDirection-v0": "HalfCheetah-v5",
    "sb3_meta/HumanoidDirection-v0": "Humanoid-v5",
}


def raw_step_rate(env_id: str, n_steps: int, repeats: int, seed: int, actions_of: str | None = None) -> list[float]:
    """
    :param actions_of: draw the random actions from this env's action space (default: ``env_id``'s)
    :return: ``env.step`` calls per second of one env in this process, one value per repeat
    """
    env = gym.make(env_id)
    space = gym.make(actions_of).action_space if actions_of else env.action_space
    space.seed(seed)
    actions = [space.sample() for _ in range(n_steps)]
    rates = []
    for repeat in range(repeats):
        env.reset(seed=seed + repeat)
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(n_steps / (time.perf_counter() - start))
    env.close()
    return rates


class IterationTimer(BaseCallback):
    """Records each meta-iteration's wall time, timesteps and phase timings."""

    def __init__(self) -> None:
        super().__init__()
        self.marks: list[tuple[float, int, int, dict[str, float]]] = []

    def _mark(self) -> None:
        model = self.model
        self.marks.append((time.perf_counter(), model.num_iterations, model.num_timesteps, dict(model.last_timings)))

    def _on_rollout_start(self) -> None:
        self._mark()

    def _on_training_end(self) -> None:
        self._mark()

    def _on_step(self) -> bool:
        return True

    def iterations(self) -> list[dict[str, float]]:
        out = []
        for (start, done_before, steps_before, _), (end, done_after, steps_after, timings) in zip(self.marks, self.marks[1:]):
            if done_after == done_before + 1:  # not the iteration that the stop callback cancelled
                out.append({"total": end - start, "steps": steps_after - steps_before, **timings})
        return out


def maml_iterations(env_id: str, workers: int, iterations: int, seed: int) -> tuple[list[dict[str, float]], float]:
    """:return: per-iteration measurements and the wall time of the ``learn`` call"""
    preset = preset_for(env_id)  # the reference settings: 40 tasks x 20 episodes, (64, 64) tanh, action scaling
    env = gym.make(env_id, **preset["env_kwargs"])
    model = sb3_meta.MAML(
        "MlpPolicy", env, sampler=preset["sampler"], n_workers=workers, seed=seed, device="cpu", **preset["maml_kwargs"]
    )
    timer = IterationTimer()
    start = time.perf_counter()
    stop = StopTrainingOnMaxIterations(iterations)
    model.learn(iterations * model.max_timesteps_per_iteration, callback=CallbackList([timer, stop]))
    return timer.iterations(), time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=ENVS)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=3, help="meta-iterations per env (the first is left out)")
    parser.add_argument("--raw-steps", type=int, default=3000)
    parser.add_argument("--raw-repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the main process")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write the raw numbers to this JSON file")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    cores = available_cores()
    load_before = os.getloadavg()
    times_before = cpu_times()
    rows, results = [], {}
    for env_id in args.envs:
        base_id = BASE_ENVS.get(env_id)

        def raw_rates(base_id: str | None = base_id, env_id: str = env_id) -> tuple[list[float], list[float]]:
            task = raw_step_rate(env_id, args.raw_steps, args.raw_repeats, args.seed)
            base = raw_step_rate(base_id, args.raw_steps, args.raw_repeats, args.seed, env_id) if base_id else []
            return task, base

        task_before, base_before = raw_rates()
        measured, wall = maml_iterations(env_id, args.workers, args.iterations, args.seed)
        task_after, base_after = raw_rates()
        raw_task, raw_base = task_before + task_after, base_before + base_after
        raw = max(statistics.median(raw_task), statistics.median(raw_base) if raw_base else 0.0)
        steady = measured[1:] or measured
        sampling = [m["steps"] / m["sampling"] for m in steady]
        ideal = [m["steps"] / (raw * min(cores, args.workers)) for m in steady]
        ratio = [m["total"] / i for m, i in zip(steady, ideal)]
        startup = measured[0]["total"] - statistics.median(m["total"] for m in steady) if len(measured) > 1 else float("nan")
        rows.append(
            [
                env_id.split("/")[-1],
                median_range(raw_task, "{:.0f}"),
                f"{base_id}: " + median_range(raw_base, "{:.0f}") if raw_base else "-",
                median_range(sampling, "{:.0f}"),
                median_range([s / raw for s in sampling], "{:.2f}"),
                median_range([m["steps"] for m in steady], "{:.0f}"),
                median_range([m["total"] for m in steady], "{:.1f}"),
                median_range([m["trpo_step"] + m["adaptation"] for m in steady], "{:.1f}"),
                median_range(ratio, "{:.2f}"),
                f"{startup:.1f}",
            ]
        )
        results[env_id] = {
            "raw_rates": raw_task,
            "base_env": base_id,
            "base_raw_rates": raw_base,
            "iterations": measured,
            "learn_wall_s": wall,
        }
        print(f"{env_id}: done ({wall:.0f} s)", flush=True)
    load_after = os.getloadavg()
    times_after = cpu_times()
    print()
    print(machine_line() + f", {cores} usable cores, {args.workers} workers")
    print(command_line())
    print(
        f"load average (1, 5, 15 min): before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
        f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; {busy_and_stolen(times_before, times_after)}"
    )
    print(
        f"iterations per env: {args.iterations} (medians over the last {max(1, args.iterations - 1)}), "
        f"raw rates: {2 * args.raw_repeats} x {args.raw_steps} steps, before and after; x raw and / ideal use the faster"
    )
    print_table(
        [
            "env",
            "raw task env.step/s",
            "raw base env.step/s",
            "sampling steps/s",
            "x raw",
            "steps/iter",
            "iteration s",
            "inner+TRPO s",
            "/ ideal",
            "start-up s",
        ],
        rows,
    )
    if args.out is not None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps(
                {
                    "command": command_line(),
                    "commit": commit,
                    "load": [load_before, load_after],
                    "cpu": busy_and_stolen(times_before, times_after),
                    "results": results,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
