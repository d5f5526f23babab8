"""Per-step cost of the sb3-meta task envs against the raw gymnasium / gymnasium-robotics env they build on.

Each row times ``env.step`` of one env in this process as sb3-meta's choice of vectorised env does
(:func:`~sb3_meta.envs.vec_env_choice.measure_step_seconds`: on a copy, random actions drawn beforehand, resets
not timed) over ``--steps`` steps, ``--runs`` times, alternating raw and task env; it prints steps per second as median
(min-max) and the task env's rate as a fraction of the raw one. For the task envs that step in batches
(``step_batch``), ``batched`` is the rate per sub-env of ``--copies`` copies stepped together by
``BatchStepTaskVecEnv`` (as in each sampling worker), the same number of steps in all.

    OMP_NUM_THREADS=1 python benchmarks/env_step_rate.py --steps 5000 --runs 5
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from bench_utils import command_line, machine_line, make_parser, median_range, parse, print_table

import sb3_meta  # noqa: F401 (registers the envs)
from sb3_meta.envs import BatchStepTaskVecEnv, find_horizon
from sb3_meta.envs.vec_env_choice import measure_step_seconds
from sb3_meta.envs.vec_task_env import steps_in_batches

PAIRS = [
    ("HalfCheetah-v5", "sb3_meta/HalfCheetahVelocity-v0"),
    ("Ant-v5", "sb3_meta/AntVelocity-v0"),
    ("Ant-v5", "sb3_meta/AntNavigation-v0"),
    ("Humanoid-v5", "sb3_meta/HumanoidDirection-v0"),
    ("PointMaze_UMaze-v3", "sb3_meta/PointMaze-v0"),
    ("AntMaze_UMaze-v5", "sb3_meta/AntMaze-v0"),
]


def steps_per_second(env: gym.Env, n_steps: int) -> float:
    """:return: ``env.step`` calls per second of one timing of ``n_steps`` steps (resets excluded)"""
    seconds = measure_step_seconds(env, n_steps=n_steps, repeats=1)
    if seconds == 0.0:
        raise SystemExit(f"{env} cannot be copied, which measure_step_seconds needs")
    return 1.0 / seconds


def batched_steps_per_second(env: gym.Env, copies: int, n_steps: int, seed: int) -> float:
    """:return: sub-env steps per second of ``copies`` copies stepped together (resets excluded from the timing)"""
    vec_env = BatchStepTaskVecEnv(env, find_horizon(env))
    rng = np.random.default_rng(seed)
    tasks = np.array([vec_env.task_space.sample() for _ in range(copies)])
    low, high = env.action_space.low, env.action_space.high
    elapsed, done_steps = 0.0, 0
    while done_steps < n_steps:
        vec_env.reset(tasks, seed=seed + done_steps)
        for _ in range(vec_env.horizon):
            actions = rng.uniform(low, high, size=(copies, *env.action_space.shape)).astype(env.action_space.dtype)
            active = int((~vec_env._done).sum())
            start = time.perf_counter()
            _, _, terminated, truncated = vec_env.step(actions)
            elapsed += time.perf_counter() - start
            done_steps += active
            if vec_env._done.all() or done_steps >= n_steps:
                break
    return done_steps / elapsed


def main() -> None:
    parser = make_parser(__doc__, threads=None)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--copies", type=int, default=100, help="sub-envs stepped together in the batched column")
    args = parse(parser)
    if "PointMaze_UMaze-v3" not in gym.registry:
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    rows = []
    for raw_id, task_id in PAIRS:
        # The unwrapped envs: gym.make's checker and order wrappers cost the same for both.
        raw, task = gym.make(raw_id).unwrapped, gym.make(task_id).unwrapped
        batched = steps_in_batches(gym.make(task_id))
        raw_rates, task_rates, batched_rates = [], [], []
        for run in range(args.runs):
            raw_rates.append(steps_per_second(raw, args.steps))
            task_rates.append(steps_per_second(task, args.steps))
            if batched:
                batched_rates.append(batched_steps_per_second(gym.make(task_id), args.copies, args.steps, run))
        ratios = [t / r for t, r in zip(task_rates, raw_rates)]
        batched_ratios = [b / r for b, r in zip(batched_rates, raw_rates)]
        rows.append(
            [
                task_id,
                raw_id,
                median_range(raw_rates, "{:.0f}"),
                median_range(task_rates, "{:.0f}"),
                median_range(ratios),
                median_range(batched_rates, "{:.0f}") if batched else "-",
                median_range(batched_ratios) if batched else "-",
            ]
        )
    print(machine_line())
    print(command_line())
    print_table(
        ["task env", "raw env", "raw steps/s", "task env steps/s", "task / raw", "batched steps/s", "batched / raw"], rows
    )


if __name__ == "__main__":
    main()
