"""Throughput benchmark: MAML's MuJoCo sampling on C threads (``mujoco.batch``) against gymnasium's single-core
``env.step``, the worker-process path and the physics alone, per family, in one run.

Each family is sampled as MAML samples one phase of a meta-iteration with its preset (40 tasks x 20 episodes x 100
steps = 80,000 steps, the preset's (64, 64) tanh policy, action scale 10): ``collect_episodes`` with the policy
forward, action noise, rewards, observations and bookkeeping, over

- ``process``: :class:`~sb3_meta.envs.SubprocTaskVecEnv`, 2 worker processes stepping their slices in batches
  (the path before the engine, still the one for other envs);
- ``engine 1t`` / ``engine 2t``: :class:`~sb3_meta.envs.mujoco.batch_vec_env.MujocoBatchTaskVecEnv` on 1 and 2
  threads (MAML's default for these families), the policy on one torch thread (``collect_episodes``' default);
- ``engine 2t, torch 2t``: the same engine with the policy on 2 torch threads (``policy_threads=2``): what the
  one-thread default saves.

Reference rates, in the same run: ``gymnasium 1 core`` is gymnasium's own env (Ant-v5, HalfCheetah-v5,
Humanoid-v5) stepped with ``env.step`` in this process (random actions, reset when an episode ends; measured
``--gym-repeats`` times before each repeat of the samplings, interleaved with them); ``physics`` is
``mujoco.batch`` alone, the rate of the engine's C physics calls in the same samplings
(``MujocoBatchTaskVecEnv.physics_seconds``), 1 and 2 threads: the limit. ``x gym`` divides a rate by gymnasium's;
the bar is on ``engine 2t``.

The serial part of a vectorised step is what the engine spends outside the C physics call (policy forward, numpy,
Python), measured with ``MujocoBatchTaskVecEnv.physics_seconds``. The prediction for ``k`` cores takes that serial
part as it is, divides the 1-thread physics time by ``k`` times the parallel efficiency measured from 1 to 2
threads, and adds the rest of a meta-iteration (the inner step, both batches' baseline fits and the TRPO step,
from one iteration measured here with the same torch threads, held fixed): a model, not a measurement.

    python benchmarks/throughput.py --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from bench_utils import (
    busy_and_stolen,
    command_line,
    cpu_times,
    machine_line,
    make_parser,
    median_range,
    parse,
    preset_maml,
    print_table,
)

from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.envs import SubprocTaskVecEnv, find_horizon
from sb3_meta.envs.mujoco.batch_vec_env import MujocoBatchTaskVecEnv
from sb3_meta.envs.subproc_task_vec_env import available_cores
from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.presets import preset_for

#: task env -> (gymnasium env with the same model and frame skip, bar on engine 2t / gymnasium 1 core)
FAMILIES: dict[str, tuple[str, float]] = {
    "sb3_meta/AntVelocity-v0": ("Ant-v5", 2.0),
    "sb3_meta/HalfCheetahVelocity-v0": ("HalfCheetah-v5", 2.4),
    "sb3_meta/HumanoidDirection-v0": ("Humanoid-v5", 1.3),
}
PREDICT_CORES = (16, 64)


def gymnasium_rate(env_id: str, n_steps: int, seed: int) -> float:
    """:return: ``env.step`` calls per second of one gymnasium env in this process"""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def time_collection(
    vec_env: TaskVecEnv, policy: Callable[[th.Tensor], Any], tasks: np.ndarray, n_episodes: int, seed: int, policy_threads: int
):
    """:return: (seconds, env steps, physics seconds or nan) of one collection"""
    physics_before = getattr(vec_env, "physics_seconds", float("nan"))
    generator = th.Generator().manual_seed(seed)
    start = time.perf_counter()
    batch = collect_episodes(vec_env, policy, tasks, n_episodes, generator, seed=seed, policy_threads=policy_threads)
    seconds = time.perf_counter() - start
    assert batch is not None
    physics = getattr(vec_env, "physics_seconds", float("nan")) - physics_before
    return seconds, int(batch.masks.sum()), physics


def rest_of_iteration(env_id: str, seed: int) -> dict[str, float]:
    """:return: one meta-iteration's phase timings (engine on 2 threads; the first iteration, with its set-up)"""
    model = preset_maml(env_id, seed, n_workers=2)
    model.learn(model.max_timesteps_per_iteration, callback=StopTrainingOnMaxIterations(1))
    return dict(model.last_timings)


def measure_family(env_id: str, args: argparse.Namespace) -> dict[str, Any]:
    base_id, bar = FAMILIES[env_id]
    preset = preset_for(env_id)
    env = gym.make(env_id, **preset["env_kwargs"])
    model = preset_maml(env_id, args.seed)
    policy = model.policy

    def policy_fn(observations: th.Tensor) -> Any:
        return policy(observations)

    n_tasks, n_episodes = model.meta_batch_size, model.fast_batch_size
    space = env.unwrapped.task_space
    space.seed(args.seed)
    tasks = np.array([space.sample() for _ in range(n_tasks)])
    horizon = find_horizon(env)
    paths: dict[str, TaskVecEnv] = {
        "process": SubprocTaskVecEnv(env, horizon, n_workers=2),
        "engine 1t": MujocoBatchTaskVecEnv(env, horizon, n_threads=1),
        "engine 2t": MujocoBatchTaskVecEnv(env, horizon, n_threads=2),
        "engine 2t, torch 2t": MujocoBatchTaskVecEnv(env, horizon, n_threads=2),
    }
    policy_threads = {name: 2 if name == "engine 2t, torch 2t" else 1 for name in paths}
    for name, vec_env in paths.items():
        time_collection(vec_env, policy_fn, tasks, n_episodes, args.seed, policy_threads[name])  # start-up: workers
    # Interleaved, so that a slower minute of the machine slows every column of a repeat alike.
    gym_rates: list[float] = []
    samplings: dict[str, list[tuple[float, int, float]]] = {name: [] for name in paths}
    for repeat in range(args.repeats):
        gym_rates += [
            gymnasium_rate(base_id, args.gym_steps, args.seed + repeat * args.gym_repeats + r) for r in range(args.gym_repeats)
        ]
        for name, vec_env in paths.items():
            samplings[name].append(
                time_collection(vec_env, policy_fn, tasks, n_episodes, args.seed + repeat, policy_threads[name])
            )
    for vec_env in paths.values():
        vec_env.close()
    # The limit: the same simulations' steps per second of the C physics calls alone.
    physics = {n: [steps / physics for _, steps, physics in samplings[f"engine {n}t"]] for n in (1, 2)}
    timings = rest_of_iteration(env_id, args.seed)
    return {
        "base_env": base_id,
        "bar": bar,
        "gym_rates": gym_rates,
        "samplings": samplings,
        "physics_rates": physics,
        "iteration_timings": timings,
        "vectorised_steps": horizon,
    }


def prediction(result: dict[str, Any], cores: int) -> float:
    """:return: predicted seconds of a meta-iteration on ``cores`` cores (see the module docstring)"""
    one, two = result["samplings"]["engine 1t"], result["samplings"]["engine 2t"]
    serial = statistics.median(seconds - physics for seconds, _, physics in two)
    physics_1 = statistics.median(physics for _, _, physics in one)
    physics_2 = statistics.median(physics for _, _, physics in two)
    efficiency = physics_1 / (2 * physics_2)
    collection = serial + physics_1 / (cores * efficiency)
    return 2 * collection + outside_sampling(result["iteration_timings"])


def outside_sampling(timings: dict[str, float]) -> float:
    """:return: the seconds of a meta-iteration's phases other than collecting episodes (``MAML.last_timings``)"""
    return sum(seconds for phase, seconds in timings.items() if phase != "sampling")


def main() -> None:
    parser = make_parser(
        __doc__, threads=1, threads_help="torch threads outside the samplings (gymnasium's env, inner and TRPO steps)", seed=0
    )
    parser.add_argument("--envs", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gym-steps", type=int, default=3000)
    parser.add_argument("--gym-repeats", type=int, default=3, help="gymnasium timings before each repeat of the samplings")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write the raw numbers to this JSON file")
    args = parse(parser)
    load_before, times_before = os.getloadavg(), cpu_times()
    results = {}
    for env_id in args.envs:
        start = time.perf_counter()
        results[env_id] = measure_family(env_id, args)
        th.set_num_threads(args.threads)
        print(f"{env_id}: done ({time.perf_counter() - start:.0f} s)", flush=True)
    load_after, times_after = os.getloadavg(), cpu_times()
    rows, serial_rows = [], []
    for env_id, result in results.items():
        gym_rate = statistics.median(result["gym_rates"])
        rates = {name: [steps / seconds for seconds, steps, _ in runs] for name, runs in result["samplings"].items()}
        engine_ratio = statistics.median(rates["engine 2t"]) / gym_rate
        physics_2 = statistics.median(result["physics_rates"][2])
        row = [env_id.split("/")[-1], median_range(result["gym_rates"], "{:.0f}")]
        for name in ("process", "engine 1t", "engine 2t", "engine 2t, torch 2t"):
            row.append(f"{median_range(rates[name], '{:.0f}')} = {statistics.median(rates[name]) / gym_rate:.2f}x")
        for n in (1, 2):
            rate = result["physics_rates"][n]
            row.append(f"{median_range(rate, '{:.0f}')} = {statistics.median(rate) / gym_rate:.2f}x")
        row.append(f"{statistics.median(rates['engine 2t']) / physics_2:.0%}")
        row.append(f"{engine_ratio:.2f}x >= {result['bar']}x: {'met' if engine_ratio >= result['bar'] else 'NOT met'}")
        rows.append(row)
        two = result["samplings"]["engine 2t"]
        steps = result["vectorised_steps"]
        serial_ms = [1000 * (seconds - physics) / steps for seconds, _, physics in two]
        timings = result["iteration_timings"]
        serial_rows.append(
            [
                env_id.split("/")[-1],
                median_range(serial_ms, "{:.1f}"),
                f"{statistics.median(1000 * physics / steps for _, _, physics in two):.1f}",
                f"{timings['sampling']:.1f} + {outside_sampling(timings):.1f}",
                *(f"{prediction(result, cores):.1f}" for cores in PREDICT_CORES),
            ]
        )
    print()
    print(
        machine_line() + f", {available_cores()} usable cores; torch threads {args.threads} (the policy in the "
        "samplings on 1, on 2 in 'engine 2t, torch 2t')"
    )
    print(command_line())
    print(
        f"load average (1, 5, 15 min): before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
        f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; {busy_and_stolen(times_before, times_after)}"
    )
    print(
        f"rates in env steps per second, median (min-max) of {args.repeats} samplings "
        f"(gymnasium: {args.repeats * args.gym_repeats} x"
    )
    print(f"{args.gym_steps} steps); a sampling = 40 tasks x 20 episodes x 100 steps with the preset's policy; physics: the")
    print("engine's C calls in those samplings")
    print()
    print_table(
        [
            "family",
            "gymnasium 1 core",
            "process (2 workers)",
            "engine 1t",
            "engine 2t",
            "engine 2t, torch 2t",
            "physics 1t",
            "physics 2t",
            "engine / physics 2t",
            "bar (engine 2t)",
        ],
        rows,
    )
    print()
    print("serial part of a vectorised step of 800 sub-envs (engine, 2 threads) and predicted meta-iteration times")
    print("(a model: serial part fixed, physics divided by cores x the 1->2 thread efficiency, the rest fixed)")
    print()
    print_table(
        [
            "family",
            "serial ms/step",
            "physics ms/step",
            "measured iteration s: sampling + rest",
            *(f"predicted s, {cores} cores" for cores in PREDICT_CORES),
        ],
        serial_rows,
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        serialisable = {
            env_id: {**result, "physics_rates": {str(k): v for k, v in result["physics_rates"].items()}}
            for env_id, result in results.items()
        }
        args.out.write_text(json.dumps({"command": command_line(), "results": serialisable}, indent=1))


if __name__ == "__main__":
    main()
