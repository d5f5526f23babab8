"""Per-step cost of the sb3-meta task envs against the raw gymnasium / gymnasium-robotics env they build on.

Each row steps one env in this process with random actions (drawn beforehand; reset when an episode ends) for
``--steps`` steps, ``--runs`` times, alternating raw and task env; it prints steps per second as median
(min-max) and the task env's rate as a fraction of the raw one.

    OMP_NUM_THREADS=1 python benchmarks/env_step_rate.py --steps 5000 --runs 5
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from bench_utils import command_line, machine_line, median_range, print_table

import sb3_meta  # noqa: F401 (registers the envs)

PAIRS = [
    ("HalfCheetah-v5", "sb3_meta/HalfCheetahVelocity-v0"),
    ("Ant-v5", "sb3_meta/AntVelocity-v0"),
    ("Ant-v5", "sb3_meta/AntNavigation-v0"),
    ("Humanoid-v5", "sb3_meta/HumanoidDirection-v0"),
    ("PointMaze_UMaze-v3", "sb3_meta/PointMaze-v0"),
    ("AntMaze_UMaze-v5", "sb3_meta/AntMaze-v0"),
]


def steps_per_second(env: gym.Env, n_steps: int, seed: int) -> float:
    """:return: ``env.step`` calls per second (resets excluded from the timing)"""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, size=(n_steps, *env.action_space.shape)).astype(env.action_space.dtype)
    env.reset(seed=seed)
    elapsed = 0.0
    for action in actions:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - start
        if terminated or truncated:
            env.reset()
    return n_steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    if "PointMaze_UMaze-v3" not in gym.registry:
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    rows = []
    for raw_id, task_id in PAIRS:
        # The unwrapped envs: gym.make's checker and order wrappers cost the same for both.
        raw, task = gym.make(raw_id).unwrapped, gym.make(task_id).unwrapped
        raw_rates, task_rates = [], []
        for run in range(args.runs):
            raw_rates.append(steps_per_second(raw, args.steps, run))
            task_rates.append(steps_per_second(task, args.steps, run))
        ratios = [t / r for t, r in zip(task_rates, raw_rates)]
        rows.append(
            [task_id, raw_id, median_range(raw_rates, "{:.0f}"), median_range(task_rates, "{:.0f}"), median_range(ratios)]
        )
    print(machine_line())
    print(command_line())
    print_table(["task env", "raw env", "raw steps/s", "task env steps/s", "task / raw"], rows)


if __name__ == "__main__":
    main()
