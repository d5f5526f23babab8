"""Sampling rate of the Meta-World families: one env stepping in one process (Meta-World's own env, and sb3-meta's
family around it) against the vectorised envs MAML collects with, ``n_workers=1`` (the sub-envs stepped one by one in
this process) and ``n_workers=2`` (two worker processes, what ``n_workers=None`` picks on 2 cores for a MuJoCo env).
Meta-World's reward code is Python, so a step costs about a millisecond and worker processes are the only way to use
more than one core. Env steps per second with random actions, median (min-max) of ``--repeats`` timings; the workers'
start is not timed. The cores' load during the timings is printed too.

    python benchmarks/metaworld_throughput.py --envs reach-v3 push-v3 --sub-envs 16 --steps 100 --repeats 3
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import gymnasium as gym
import numpy as np
from bench_utils import busy_and_stolen, command_line, cpu_times, machine_line, make_parser, median_range, parse, print_table

import sb3_meta  # noqa: F401 (registers the families)
from sb3_meta.envs import SequentialTaskVecEnv, SubprocTaskVecEnv, TaskVecEnv


def single_env_rate(env: gym.Env, n_steps: int, rng: np.random.Generator) -> float:
    """:return: steps per second of ``env.step`` in this process (resets not timed)"""
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (n_steps, *env.action_space.shape))
    elapsed = 0.0
    for action in actions:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - start
        if terminated or truncated:
            env.reset()
    return n_steps / elapsed


def vec_env_rate(vec_env: TaskVecEnv, tasks: np.ndarray, n_steps: int, rng: np.random.Generator) -> float:
    """:return: sub-env steps per second of ``vec_env.step`` over ``len(tasks)`` sub-envs (the reset not timed)"""
    vec_env.reset(tasks, seed=0)
    actions = rng.uniform(-1, 1, (n_steps, len(tasks), *vec_env.action_space.shape))
    start = time.perf_counter()
    for action in actions:
        vec_env.step(action)
    return n_steps * len(tasks) / (time.perf_counter() - start)


def timings(rate: Callable[[], float], repeats: int) -> list[float]:
    """:return: ``repeats`` calls of ``rate``"""
    return [rate() for _ in range(repeats)]


def main() -> None:
    parser = make_parser(__doc__, threads=1, threads_help="torch threads (nothing here runs torch)")
    parser.add_argument("--envs", nargs="+", default=["reach-v3", "push-v3"], help="Meta-World names")
    parser.add_argument("--sub-envs", type=int, default=16, help="sub-envs of the vectorised envs")
    parser.add_argument("--steps", type=int, default=100, help="steps per timing (per sub-env for the vectorised envs)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parse(parser)
    rng = np.random.default_rng(0)
    rows = []
    before = cpu_times()
    for name in args.envs:
        # A horizon above the steps: no timed step runs into a reset.
        env = gym.make(f"sb3_meta/MetaWorld-{name}", max_episode_steps=max(500, args.steps + 1))
        space = env.unwrapped.task_space
        tasks = rng.uniform(space.low, space.high, (args.sub_envs, *space.shape))
        raw = env.unwrapped.metaworld_env
        horizon = max(500, args.steps + 1)
        ways: list[tuple[str, int, list[float]]] = [
            ("Meta-World's env.step, one process", 1, timings(partial(single_env_rate, raw, args.steps, rng), args.repeats)),
            ("the family's env.step, one process", 1, timings(partial(single_env_rate, env, args.steps, rng), args.repeats)),
        ]
        for label, vec_env in (
            ("n_workers=1 (in process)", SequentialTaskVecEnv(env, horizon)),
            ("n_workers=2 (processes)", SubprocTaskVecEnv(env, horizon, n_workers=2)),
        ):
            vec_env.reset(tasks, seed=0)  # starts the workers: not timed
            ways.append((label, args.sub_envs, timings(partial(vec_env_rate, vec_env, tasks, args.steps, rng), args.repeats)))
            vec_env.close()
        env.close()
        single = float(np.median(ways[1][2]))
        for way, n_envs, rates in ways:
            rows.append([name, way, str(n_envs), median_range(rates, "{:.0f}"), f"{np.median(rates) / single:.2f}x"])
    print(machine_line())
    print(command_line())
    print(busy_and_stolen(before, cpu_times()))
    print_table(["env", "stepping", "sub-envs", "steps/s", "vs the family's env.step"], rows)


if __name__ == "__main__":
    main()
