"""Seconds per meta-iteration of Reptile-PPO against MAML-TRPO on Navigation2D at equal environment steps.

MAML at the reference settings collects 20 tasks x 20 episodes x 100 steps in each of its two phases: 80,000 steps
an iteration. Reptile here takes 20 tasks, 10 episodes a task with the meta-parameters and 10 with the adapted ones
(40,000 steps) and one PPO update of 2,000 steps per task (40,000 more): the same 80,000. The inner learners run
one after the other, in this process. Median (min-max) of
``--iterations`` after one warm-up, each phase's share from the algorithms' own ``time/*`` keys.

    python benchmarks/reptile_iteration.py --threads 2 --iterations 5
"""

from __future__ import annotations

import statistics
import time

from bench_utils import NAVIGATION, command_line, machine_line, make_parser, median_range, navigation_maml, parse, print_table

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations

#: Reptile's settings at MAML's 80,000 steps an iteration (one PPO update of 2,000 steps per task: on one env, or
#: 200 steps on each of 10 copies, whose policy forwards SB3 batches)
REPTILE = {"inner_algorithm": "ppo", "n_inner_updates": 1, "meta_batch_size": 20, "n_episodes": 10}
INNER = {
    "Reptile-PPO (k = 1, 1 env)": {"inner_kwargs": {"n_steps": 2000, "batch_size": 500, "n_epochs": 4}, "n_inner_envs": 1},
    "Reptile-PPO (k = 1, 10 envs)": {"inner_kwargs": {"n_steps": 200, "batch_size": 500, "n_epochs": 4}, "n_inner_envs": 10},
}


def time_iterations(model: sb3_meta.MAML | sb3_meta.Reptile, iterations: int) -> tuple[list[float], int, dict[str, float]]:
    """:return: seconds of each iteration after one warm-up, steps per iteration, and the phases' median seconds"""
    seconds, phases = [], []
    steps = 0
    for index in range(iterations + 1):
        before = model.num_timesteps
        start = time.perf_counter()
        model.learn(10**9, callback=StopTrainingOnMaxIterations(1), reset_num_timesteps=index == 0)
        if index > 0:
            seconds.append(time.perf_counter() - start)
            phases.append(dict(model.last_timings))
            steps = model.num_timesteps - before
    names = phases[0]
    return seconds, steps, {name: statistics.median(phase[name] for phase in phases) for name in names}


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--iterations", type=int, default=5)
    args = parse(parser)
    rows = []
    models: dict[str, sb3_meta.MAML | sb3_meta.Reptile] = {"MAML-TRPO (reference settings)": navigation_maml(args.seed)}
    for name, inner in INNER.items():
        models[name] = sb3_meta.Reptile("MlpPolicy", NAVIGATION, seed=args.seed, threads=None, **REPTILE, **inner)
    for name, model in models.items():
        seconds, steps, phases = time_iterations(model, args.iterations)
        split = ", ".join(f"{phase} {value:.2f}" for phase, value in phases.items())
        rows.append([name, median_range(seconds, "{:.2f}"), f"{steps:,}", f"{steps / statistics.median(seconds):,.0f}", split])
    print(machine_line())
    print(command_line())
    print(f"seconds per meta-iteration, median (min-max) of {args.iterations} after one warm-up")
    print_table(["algorithm", "s / iteration", "env steps / iteration", "steps / s", "phases, median s"], rows)


if __name__ == "__main__":
    main()
