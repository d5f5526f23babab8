"""Learning benchmark: MAML-TRPO on AntVelocity with the reference settings (preset ``ant-velocity``: 40 tasks x 20
episodes x 100 steps, fast-lr 0.1, (64, 64) tanh, action scaling 10), sampled by worker processes, for as many
meta-iterations as fit in ``--minutes``.

Prints the training curve per iteration (mean return of the 40 freshly sampled tasks before and after the inner
step) and a final table on ``--eval-tasks`` fresh target velocities spread over the training box [0, 3], evaluated
before training and after it with :func:`sb3_meta.evaluate_adaptation` (20 episodes, one inner step). Saves the raw
numbers (JSON) and a PNG of the curve.

    python benchmarks/learning_ant_velocity.py --minutes 30 --workers 2 --seed 0
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import time

import gymnasium as gym
import matplotlib
import numpy as np
from bench_utils import RESULTS, command_line, machine_line, make_parser, parse, preset_maml, print_table
from stable_baselines3.common.callbacks import BaseCallback

import sb3_meta
from sb3_meta.presets import preset_for

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)

ENV_ID = "sb3_meta/AntVelocity-v0"
ROOT = pathlib.Path(__file__).resolve().parents[1]


class CurveRecorder(BaseCallback):
    """Records each completed meta-iteration's pre/post-adaptation return; stops when the time is up."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds
        self.curve: list[dict[str, float]] = []
        self._start = time.perf_counter()
        self._returns: tuple[float, float] | None = None
        self._time_up = False

    def _on_rollout_end(self) -> None:
        pre = self.locals["pre_episodes"].episode_returns().mean().item()
        self._returns = (pre, self.locals["post_episodes"].episode_returns().mean().item())

    def _on_rollout_start(self) -> None:
        self._record()
        # Start another iteration only if it should end within the budget (as long as the last one took).
        elapsed = time.perf_counter() - self._start
        last = self.curve[-1]["wall_s"] - (self.curve[-2]["wall_s"] if len(self.curve) > 1 else 0.0) if self.curve else 0.0
        self._time_up = elapsed + last > self.seconds

    def _on_training_end(self) -> None:
        self._record()

    def _record(self) -> None:
        # Called when the next iteration starts: the previous one (if it completed) is over, TRPO step included.
        if self._returns is None or self.model.n_iterations == len(self.curve):
            return
        row = {
            "iteration": self.model.n_iterations,
            "wall_s": time.perf_counter() - self._start,
            "timesteps": self.model.num_timesteps,
            "pre": self._returns[0],
            "post": self._returns[1],
        }
        self.curve.append(row)
        print(
            f"iteration {row['iteration']:3d}  {row['wall_s']:7.0f} s  pre {row['pre']:8.2f}  post {row['post']:8.2f}",
            flush=True,
        )

    def _on_step(self) -> bool:
        # False at an iteration's first step cancels it (MAML rolls it back) and ends learn.
        return not self._time_up


def evaluate(model: sb3_meta.MAML, env_kwargs: dict, tasks: np.ndarray, seed: int) -> sb3_meta.AdaptationResults:
    return sb3_meta.evaluate_adaptation(model, gym.make(ENV_ID, **env_kwargs), tasks, n_episodes=20, n_steps=1, seed=seed)


def main() -> None:
    parser = make_parser(__doc__, threads=1, threads_help="torch threads of the main process", seed=0)
    parser.add_argument("--minutes", type=float, default=30.0, help="training wall time")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--eval-tasks", type=int, default=10)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "learning_ant_velocity.json")
    parser.add_argument("--png", type=pathlib.Path, default=ROOT / "docs/images/learning_ant_velocity.png")
    args = parse(parser)
    preset = preset_for(ENV_ID)
    model = preset_maml(ENV_ID, args.seed, n_workers=args.workers)
    # Fresh velocities: a grid over the training box, offset so that no task sits on the box edges.
    task_space = gym.make(ENV_ID, **preset["env_kwargs"]).unwrapped.task_space
    low, high = task_space.low[0], task_space.high[0]
    tasks = (low + (np.arange(args.eval_tasks) + 0.5) * (high - low) / args.eval_tasks)[:, None]
    load_before = os.getloadavg()
    before = evaluate(model, preset["env_kwargs"], tasks, seed=10_000 + args.seed)
    recorder = CurveRecorder(args.minutes * 60)
    start = time.perf_counter()
    model.learn(10**12, callback=recorder)
    train_wall = time.perf_counter() - start
    after = evaluate(model, preset["env_kwargs"], tasks, seed=10_000 + args.seed)
    load_after = os.getloadavg()

    print()
    print(machine_line() + f", {args.workers} workers")
    print(command_line())
    print(
        f"{ENV_ID}: {model.n_iterations} meta-iterations, {model.num_timesteps} env steps in {train_wall:.0f} s "
        f"({train_wall / max(1, model.n_iterations):.1f} s per iteration); load average before "
        f"{load_before[0]:.2f}, after {load_after[0]:.2f} (5-min {load_after[1]:.2f})"
    )
    print(f"evaluation: {args.eval_tasks} fresh target velocities, 20 episodes, one inner step, seed {10_000 + args.seed}")
    rows = [
        [f"{task:.2f}", f"{b_pre:.1f}", f"{b_post:.1f}", f"{a_pre:.1f}", f"{a_post:.1f}"]
        for task, b_pre, b_post, a_pre, a_post in zip(
            tasks[:, 0], before.pre_mean, before.post_mean, after.pre_mean, after.post_mean
        )
    ]
    rows.append(
        [
            "mean",
            f"{before.pre_mean.mean():.1f}",
            f"{before.post_mean.mean():.1f}",
            f"{after.pre_mean.mean():.1f}",
            f"{after.post_mean.mean():.1f}",
        ]
    )
    print_table(["velocity", "untrained pre", "untrained post", "trained pre", "trained post"], rows)

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "command": command_line(),
                "commit": commit,
                "machine": machine_line(),
                "load": {"before": load_before, "after": load_after},
                "train_wall_s": train_wall,
                "iterations": model.n_iterations,
                "timesteps": model.num_timesteps,
                "curve": recorder.curve,
                "eval_tasks": tasks[:, 0].tolist(),
                "untrained": {"pre": before.pre_mean.tolist(), "post": before.post_mean.tolist()},
                "trained": {"pre": after.pre_mean.tolist(), "post": after.post_mean.tolist()},
            },
            indent=1,
        )
    )
    figure, axis = plt.subplots(figsize=(6, 3.5))
    iterations = [row["iteration"] for row in recorder.curve]
    axis.plot(iterations, [row["pre"] for row in recorder.curve], label="pre-adaptation")
    axis.plot(iterations, [row["post"] for row in recorder.curve], label="post-adaptation (one inner step)")
    axis.set_xlabel("meta-iteration")
    axis.set_ylabel("mean return (40 sampled tasks)")
    axis.set_title(f"AntVelocity, seed {args.seed}, {args.workers} workers, {train_wall / 60:.0f} min")
    axis.legend()
    figure.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.png, dpi=120)
    print(f"wrote {args.out} and {args.png}")


if __name__ == "__main__":
    main()
