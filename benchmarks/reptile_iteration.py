"""Seconds per meta-iteration of Reptile-PPO against MAML-TRPO on Navigation2D at equal environment steps.

MAML at the reference settings collects 20 tasks x 20 episodes x 100 steps in each of its two phases: 80,000 steps
an iteration. Reptile here takes 20 tasks, 10 episodes a task with the meta-parameters and 10 with the adapted ones
(40,000 steps) and one PPO update of 2,000 steps per task (40,000 more): the same 80,000. Reptile's inner learners
run one after the other in this process (n_workers=1) or side by side in two worker processes (n_workers=2), on one
torch thread each either way; ``--threads`` is the torch threads of everything else (all of MAML's iteration).
One ``learn`` call per model: ``--iterations`` timed after one warm-up iteration (for n_workers=2 it includes
starting the workers), median (min-max), each phase's share from the algorithms' own ``time/*`` keys.

    python benchmarks/reptile_iteration.py --threads 2 --iterations 5
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from bench_utils import NAVIGATION, command_line, machine_line, make_parser, median_range, navigation_maml, parse, print_table
from stable_baselines3.common.callbacks import BaseCallback

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.threads import CpuShare

Model = sb3_meta.MAML | sb3_meta.Reptile

#: Reptile's settings at MAML's 80,000 steps an iteration (one PPO update of 2,000 steps per task: on one env, or
#: 200 steps on each of 10 copies, whose policy forwards SB3 batches)
REPTILE = {"inner_algorithm": "ppo", "n_inner_updates": 1, "meta_batch_size": 20, "n_episodes": 10}
ONE_ENV = {"inner_kwargs": {"n_steps": 2000, "batch_size": 500, "n_epochs": 4}, "n_inner_envs": 1}
TEN_ENVS = {"inner_kwargs": {"n_steps": 200, "batch_size": 500, "n_epochs": 4}, "n_inner_envs": 10}
INNER: dict[str, dict[str, Any]] = {
    "Reptile-PPO (k = 1, 1 env)": {**ONE_ENV, "n_workers": 1},
    "Reptile-PPO (k = 1, 1 env, 2 workers)": {**ONE_ENV, "n_workers": 2},
    "Reptile-PPO (k = 1, 10 envs)": {**TEN_ENVS, "n_workers": 1},
    "Reptile-PPO (k = 1, 10 envs, 2 workers)": {**TEN_ENVS, "n_workers": 2},
}


class IterationClock(BaseCallback):
    """
    The time and step count at each iteration's start, and the phases of the iteration before it. The last start is
    that of the iteration :class:`StopTrainingOnMaxIterations` cancels at its first step: the end of the last one.
    """

    def __init__(self) -> None:
        super().__init__()
        self.marks: list[tuple[float, int]] = []
        self.phases: list[dict[str, float]] = []

    def _on_rollout_start(self) -> None:
        if self.marks:
            self.phases.append(dict(self.model.last_timings))
        self.marks.append((time.perf_counter(), self.model.num_timesteps))

    def _on_step(self) -> bool:
        return True


def time_iterations(model: Model, iterations: int) -> tuple[list[float], float, int, dict[str, float]]:
    """
    :return: seconds of each iteration after the warm-up one, the warm-up's seconds, the median steps per
        iteration, and the phases' median seconds
    """
    clock = IterationClock()
    model.learn(10**9, callback=[StopTrainingOnMaxIterations(iterations + 1), clock])
    seconds = [end[0] - start[0] for start, end in zip(clock.marks, clock.marks[1:])]
    steps = [end[1] - start[1] for start, end in zip(clock.marks, clock.marks[1:])]
    timed = clock.phases[1:]
    phases = {name: statistics.median(phase[name] for phase in timed) for name in timed[0]}
    return seconds[1:], seconds[0], int(statistics.median(steps[1:])), phases


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--iterations", type=int, default=5)
    args = parse(parser)
    # Two workers need both cores: say how much of them other processes took just before the timings.
    share = CpuShare()
    time.sleep(3.0)
    others = share.measure()
    rows = []
    models: dict[str, Model] = {"MAML-TRPO (reference settings)": navigation_maml(args.seed)}
    for name, inner in INNER.items():
        models[name] = sb3_meta.Reptile("MlpPolicy", NAVIGATION, seed=args.seed, threads=None, **REPTILE, **inner)
    for name, model in models.items():
        seconds, warm_up, steps, phases = time_iterations(model, args.iterations)
        split = ", ".join(f"{phase} {value:.2f}" for phase, value in phases.items())
        median = statistics.median(seconds)
        rows.append([name, median_range(seconds, "{:.2f}"), f"{warm_up:.2f}", f"{steps:,}", f"{steps / median:,.0f}", split])
    print(machine_line())
    print(command_line())
    load = "not measured" if others is None else f"{others:.2f} cores busy in the 3 s before the timings"
    print(f"other processes: {load}")
    print(f"seconds per meta-iteration, median (min-max) of {args.iterations} after one warm-up iteration")
    headers = ["algorithm", "s / iteration", "warm-up s", "env steps / iteration", "steps / s", "phases, median s"]
    print_table(headers, rows)


if __name__ == "__main__":
    main()
