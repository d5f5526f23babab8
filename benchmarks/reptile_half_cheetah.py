"""Reptile-PPO on HalfCheetah-Velocity against a PPO policy trained on the whole task distribution (issue 33, item 4).

For each seed, three policies of the same architecture are adapted the same way, with ``--updates`` of PPO's own
updates per task (Reptile's ``adapt``, the inner learner's settings), and evaluated before and after on the speeds
0, 0.25, ..., 2 (the training box), on fresh episodes (evaluation seed 1000):

- ``Reptile-PPO``: Reptile's meta-policy after ``--iterations`` meta-iterations (uniform tasks);
- ``PPO, all tasks``: SB3's PPO trained by its own ``learn`` for as many env steps as that Reptile run took, on the
  same env with a new uniform task at every episode, with the inner learner's settings;
- ``random``: the untrained policy of the seed (Reptile's initialisation).

Prints the table (mean over seeds with its 95% interval, differences with the bootstrap interval of the reports)
and writes it with the per-seed values to ``--out`` (``half_cheetah_velocity_step<meta step size>.txt`` / ``.json``).

    python benchmarks/reptile_half_cheetah.py --seeds 0 1 2 --iterations 100
"""

from __future__ import annotations

import json
import pathlib
import time
from typing import Any

import gymnasium as gym
import numpy as np
from bench_utils import RESULTS, command_line, machine_line, make_parser, parse, table_lines
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_meta import Reptile, StopTrainingOnMaxIterations, evaluate_adaptation, task_grid
from sb3_meta.common.statistics import difference_interval, mean_interval
from sb3_meta.common.statistics import verdict as interval_verdict
from sb3_meta.envs.task_space import get_task_env, set_task

ENV = "sb3_meta/HalfCheetahVelocity-v0"
INNER_KWARGS = {"n_steps": 200, "batch_size": 250, "n_epochs": 4}
N_INNER_ENVS = 5
METHODS = ("Reptile-PPO", "PPO, all tasks", "random")


class NewTaskEachEpisode(gym.Wrapper):
    """Draw a new task uniformly from the env's box at every reset: training on the whole task distribution."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._tasks = np.random.default_rng(seed)
        space = get_task_env(self.env).task_space
        set_task(self.env, self._tasks.uniform(space.low, space.high))
        return self.env.reset(seed=seed, options=options)


def reptile(seed: int, updates: int, meta_step_size: float = 0.1) -> Reptile:
    return Reptile(
        "MlpPolicy",
        ENV,
        inner_algorithm=PPO,
        inner_kwargs=INNER_KWARGS,
        n_inner_updates=updates,
        n_inner_envs=N_INNER_ENVS,
        meta_batch_size=10,
        n_episodes=5,
        meta_step_size=meta_step_size,
        seed=seed,
        threads=None,
        device="cpu",
    )


def pretrained_ppo(seed: int, timesteps: int) -> PPO:
    """:return: PPO trained on a new uniform task every episode for ``timesteps`` env steps"""
    vec_env = DummyVecEnv([lambda: NewTaskEachEpisode(gym.make(ENV)) for _ in range(N_INNER_ENVS)])
    model = PPO("MlpPolicy", vec_env, seed=seed, device="cpu", **INNER_KWARGS)
    return model.learn(timesteps)


def evaluate(model: Reptile, updates: int, tasks: np.ndarray, n_episodes: int) -> dict[str, float]:
    results = evaluate_adaptation(model, None, tasks, n_episodes=n_episodes, n_steps=updates, seed=1000)
    return {"pre": float(results.pre_mean.mean()), "post": float(results.post_mean.mean())}


def main() -> None:
    parser = make_parser(__doc__, threads=1)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, default=100, help="Reptile's meta-iterations")
    parser.add_argument("--updates", type=int, default=2, help="PPO updates per task, in training and evaluation")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per task and phase")
    parser.add_argument("--meta-step-size", type=float, default=0.1, help="Reptile's epsilon, held fixed")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "reptile")
    args = parse(parser)
    tasks = task_grid(0.0, 2.0, 0.25, dim=1)
    per_seed: dict[str, list[dict[str, float]]] = {method: [] for method in METHODS}
    steps: list[int] = []
    for seed in args.seeds:
        start = time.perf_counter()
        untrained = reptile(seed, args.updates)
        per_seed["random"].append(evaluate(untrained, args.updates, tasks, args.episodes))
        model = reptile(seed, args.updates, args.meta_step_size)
        model.learn(args.iterations * model.max_timesteps_per_iteration, callback=StopTrainingOnMaxIterations(args.iterations))
        per_seed["Reptile-PPO"].append(evaluate(model, args.updates, tasks, args.episodes))
        steps.append(model.num_timesteps)
        ppo = pretrained_ppo(seed, model.num_timesteps)
        baseline = reptile(seed, args.updates)
        baseline.policy.load_state_dict(ppo.policy.state_dict())
        per_seed["PPO, all tasks"].append(evaluate(baseline, args.updates, tasks, args.episodes))
        print(f"seed {seed}: {model.num_timesteps:,} env steps, {time.perf_counter() - start:.0f} s", flush=True)

    lines = [
        f"# {ENV}: Reptile-PPO ({args.iterations} meta-iterations of 10 tasks, meta step size {args.meta_step_size:g}, "
        f"{args.updates} PPO updates of "
        f"{INNER_KWARGS['n_steps']} x {N_INNER_ENVS} steps per task) against PPO trained on every task for the same "
        f"env steps (median {int(np.median(steps)):,}); all adapted with {args.updates} PPO updates per speed on "
        f"0, 0.25, ..., 2, {args.episodes} episodes per speed and phase; mean over {len(args.seeds)} seeds [95% interval].",
        machine_line(),
        command_line(),
    ]
    headers = ["method", "pre-adaptation", "post-adaptation", "post - pre"]
    rows = []
    for method in METHODS:
        pre = [value["pre"] for value in per_seed[method]]
        post = [value["post"] for value in per_seed[method]]
        gains = [b - a for a, b in zip(pre, post)]  # paired: the same seed's policy before and after
        rows.append([method, str(mean_interval(pre)), str(mean_interval(post)), str(mean_interval(gains))])
    post_of = {method: [value["post"] for value in per_seed[method]] for method in METHODS}
    comparisons = []
    for method, baseline_name in (("Reptile-PPO", "PPO, all tasks"), ("Reptile-PPO", "random"), ("PPO, all tasks", "random")):
        difference = difference_interval(post_of[method], post_of[baseline_name])
        comparisons.append([f"{method} - {baseline_name}", str(difference), interval_verdict(difference)])
    lines += [
        *table_lines(headers, rows),
        "",
        *table_lines(["post-adaptation difference", "mean [95% interval]", "verdict"], comparisons),
    ]
    print("\n".join(lines))
    args.out.mkdir(parents=True, exist_ok=True)
    stem = f"half_cheetah_velocity_step{args.meta_step_size:g}"
    (args.out / f"{stem}.txt").write_text("\n".join(lines) + "\n")
    with open(args.out / f"{stem}.json", "w") as file:
        json.dump({"seeds": args.seeds, "env_steps": steps, "per_seed": per_seed, "command": command_line()}, file, indent=2)


if __name__ == "__main__":
    main()
