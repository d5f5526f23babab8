"""What the linear feature baseline costs per fit, by task family, and in which of its parts.

MAML refits the baseline (:func:`sb3_meta.common.baselines.linear_baseline_values`) on every batch of episodes,
twice per meta-iteration (pre- and post-adaptation). Its features are ``2 * obs_dim + 4`` wide, so its normal
equations grow with the square and their solve with the cube of the observation's size. This times, on one batch
of each family's preset shape (tasks x episodes x horizon, every step real) with random observations of the
family's width, in float64 as the fit runs: the features, ``X^T X`` and ``X^T y``, LAPACK's ``gelsd`` solve that
the fit uses (:func:`sb3_meta.common.baselines.least_squares`), and the whole ``linear_baseline_values``. A
Cholesky solve of the same systems is timed beside them for scale; the package does not use it, since it has no
minimum-norm answer when the regularised system is numerically singular. Median (min-max) of ``--runs``.

``--real`` also collects one batch per family as MAML's first meta-iteration does (the preset, seed 0) and prints
its share of real steps and the computed eigenvalues of its regularised systems (median over tasks of the smallest
and the largest): a negative smallest one means the system is not positive definite in float64.

    python benchmarks/baseline_fit.py --threads 1 [--real]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th
from bench_utils import command_line, machine_line, median_range, print_table

import sb3_meta
from sb3_meta.common.baselines import baseline_features, least_squares, linear_baseline_values
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.envs.vec_task_env import find_horizon
from sb3_meta.presets import PRESETS

FAMILIES = ("navigation-2d", "half-cheetah-velocity", "ant-velocity", "humanoid-direction")


def _seconds(function: Callable[[], object], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def time_family(name: str, runs: int, generator: th.Generator) -> tuple[list[str], dict[str, list[float]]]:
    """:return: the family's description (name, batch shape, feature count) and each part's timings"""
    preset = PRESETS[name]
    env = gym.make(preset.env_id, **preset.env_kwargs)
    obs_dim = int(np.prod(env.observation_space.shape))
    horizon = find_horizon(env)
    env.close()
    n_tasks, n_episodes = preset.maml["meta_batch_size"], preset.maml["fast_batch_size"]
    observations = th.randn(n_tasks, n_episodes, horizon, obs_dim, generator=generator)
    rewards = th.randn(n_tasks, n_episodes, horizon, generator=generator)
    masks = th.ones(n_tasks, n_episodes, horizon)
    x = baseline_features(observations, masks).flatten(1, 2).double()
    y = rewards.flatten(1, 2).double().unsqueeze(-1)
    xtx, xty = x.transpose(1, 2) @ x, x.transpose(1, 2) @ y
    system = xtx + 1e-5 * th.eye(xtx.shape[-1], dtype=xtx.dtype)
    timings = {
        "features": _seconds(lambda: baseline_features(observations, masks), runs),
        "X^T X, X^T y": _seconds(lambda: (x.transpose(1, 2) @ x, x.transpose(1, 2) @ y), runs),
        "gelsd": _seconds(lambda: least_squares(system, xty), runs),
        "whole fit and values": _seconds(lambda: linear_baseline_values(observations, rewards, masks, 0.99), runs),
        "Cholesky (not used)": _seconds(lambda: th.cholesky_solve(xty, th.linalg.cholesky(system)), runs),
    }
    return [name, f"{n_tasks} x {n_episodes} x {horizon}", str(x.shape[-1])], timings


def real_batch_row(name: str) -> list[str]:
    """:return: the family's first batch: share of real steps, and the regularised systems' extreme eigenvalues"""
    preset = PRESETS[name]
    model = sb3_meta.MAML("MlpPolicy", gym.make(preset.env_id, **preset.env_kwargs), seed=0, **preset.maml_kwargs())
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    batch = collect_episodes(model.collection_env, model.policy_fn(), tasks, model.fast_batch_size, model.rng.generator)
    assert batch is not None
    x = baseline_features(batch.observations, batch.masks).flatten(1, 2).double()
    system = x.transpose(1, 2) @ x + 1e-5 * th.eye(x.shape[-1], dtype=th.float64)
    eigenvalues = th.linalg.eigvalsh(system)
    return [
        name,
        f"{float(batch.masks.mean()):.0%}",
        f"{float(eigenvalues[:, 0].median()):.3g}",
        f"{float(eigenvalues[:, -1].median()):.3g}",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--families", nargs="+", default=list(FAMILIES), choices=sorted(PRESETS))
    parser.add_argument("--real", action="store_true", help="also check each family's first real batch")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    generator = th.Generator().manual_seed(0)
    rows, parts = [], []
    for name in args.families:
        description, timings = time_family(name, args.runs, generator)
        rows.append([*description, *(median_range(t) for t in timings.values())])
        parts = list(timings)
    print("The linear baseline's refit on one batch, seconds: median (min-max) of", args.runs)
    print(machine_line())
    print(command_line())
    print_table(["family", "batch", "width", *parts], rows)
    if args.real:
        print()
        print("one batch of each family's first meta-iteration (preset, seed 0): X^T X + 1e-5 I per task")
        real_rows = [real_batch_row(name) for name in args.families]
        print_table(["family", "real steps", "smallest eigenvalue (median)", "largest eigenvalue (median)"], real_rows)


if __name__ == "__main__":
    main()
