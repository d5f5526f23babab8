"""Command line: ``sb3-meta train`` and ``sb3-meta evaluate``."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.logger import configure

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.plotting import (
    load_curriculum_csv,
    plot_curriculum,
    plot_negative_adaptation,
    plot_task_curve,
    plot_task_heatmap,
    save_curriculum_csv,
)
from sb3_meta.common.results import AdaptationResults, task_grid
from sb3_meta.envs.task_space import get_task_env
from sb3_meta.evaluation import evaluate_adaptation
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.uniform import Uniform

DEFAULT_ENV = "sb3_meta/Navigation2D-v0"
SAMPLERS: dict[str, type[TaskSampler]] = {"uniform": Uniform, "meta-adr": MetaADR}
PLOT_KINDS = ["heatmap", "curve", "negative-adaptation", "curriculum"]


def _parse_grid(text: str) -> tuple[float, float, float]:
    try:
        low, high, step = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--grid must be LOW:HIGH:STEP (e.g. -2:2:0.5), got {text!r}") from None
    return low, high, step


def _parse_json_dict(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"max_episode_steps\": 50}}': {error}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-meta", description="Meta-RL with learned task curricula for SB3.")
    parser.add_argument("--version", action="version", version=f"sb3-meta {sb3_meta.__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="meta-train MAML-TRPO; writes a run folder")
    train.add_argument("--env", default=DEFAULT_ENV, help=f"task env id (default {DEFAULT_ENV})")
    train.add_argument("--env-kwargs", type=_parse_json_dict, default={}, help="JSON object of env constructor kwargs")
    train.add_argument("--sampler", choices=sorted(SAMPLERS), default="uniform", help="training-task sampler")
    train.add_argument("--sampler-kwargs", type=_parse_json_dict, default={}, help="JSON object of sampler kwargs")
    train.add_argument("--iterations", type=int, default=100, help="meta-iterations (the reference trains 500)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--run-dir", type=pathlib.Path, default=None, help="output folder (default runs/<env>-<sampler>-seed<seed>-<time>)"
    )
    train.add_argument("--meta-batch-size", type=int, default=20)
    train.add_argument("--fast-batch-size", type=int, default=20)
    train.add_argument("--fast-lr", type=float, default=0.1)
    train.add_argument("--num-inner-steps", type=int, default=1)
    train.add_argument("--first-order", action="store_true", help="first-order MAML")
    train.add_argument("--target-kl", type=float, default=0.01)
    train.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    train.add_argument("--device", default="cpu")
    train.add_argument("--tensorboard", action="store_true", help="also write tensorboard logs to the run folder")
    train.add_argument("--no-progress-bar", action="store_true")
    train.add_argument("--verbose", type=int, default=1)

    evaluate = commands.add_parser("evaluate", help="adapt a trained model on a task grid, before and after the inner loop")
    evaluate.add_argument("run", type=pathlib.Path, help="run folder (with model.zip) or a model .zip")
    evaluate.add_argument("--grid", type=_parse_grid, default=(-2.0, 2.0, 0.5), help="LOW:HIGH:STEP per task dimension")
    evaluate.add_argument("--episodes", type=int, default=20)
    evaluate.add_argument("--steps", type=int, default=1, help="inner steps")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--env", default=None, help="task env id (default: the run's)")
    evaluate.add_argument("--env-kwargs", type=_parse_json_dict, default=None)
    evaluate.add_argument("--output", type=pathlib.Path, default=None, help="results path stem (default RUN/evaluation)")

    plot = commands.add_parser("plot", help="draw figures from evaluation results or a run's curriculum")
    plot.add_argument("results", nargs="+", type=pathlib.Path, help="results .csv/.json files (or run folders for curriculum)")
    plot.add_argument("--kind", choices=PLOT_KINDS, default="heatmap")
    plot.add_argument("--output", type=pathlib.Path, default=None, help="figure path, .png or .pdf (default beside the input)")
    plot.add_argument("--titles", nargs="+", default=None, help="one panel title / legend label per results file")
    plot.add_argument(
        "--value", default="post_mean", choices=["post_mean", "pre_mean", "adaptation_gain"], help="heatmap value"
    )
    plot.add_argument("--vmin", type=float, default=None, help="heatmap colour-scale minimum (lower values share its colour)")
    plot.add_argument("--vmax", type=float, default=None, help="heatmap colour-scale maximum")
    return parser


def train(args: argparse.Namespace) -> pathlib.Path:
    """Meta-train and save ``model.zip``, ``progress.csv`` and ``config.json`` in the run folder."""
    if args.threads:
        th.set_num_threads(args.threads)
    run_dir = (
        args.run_dir
        or pathlib.Path("runs") / f"{args.env.split('/')[-1]}-{args.sampler}-seed{args.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    maml_kwargs = {
        "meta_batch_size": args.meta_batch_size,
        "fast_batch_size": args.fast_batch_size,
        "fast_lr": args.fast_lr,
        "num_inner_steps": args.num_inner_steps,
        "first_order": args.first_order,
        "target_kl": args.target_kl,
    }
    config = {
        "env": args.env,
        "env_kwargs": args.env_kwargs,
        "sampler": args.sampler,
        "sampler_kwargs": {},
        "maml_kwargs": maml_kwargs,
        "seed": args.seed,
        "iterations": args.iterations,
        "version": sb3_meta.__version__,
    }
    (run_dir / "config.json").write_text(json.dumps(config, indent=2))
    env = gym.make(args.env, **args.env_kwargs)
    model = sb3_meta.MAML(
        "MlpPolicy",
        env,
        sampler=SAMPLERS[args.sampler](**args.sampler_kwargs),
        seed=args.seed,
        device=args.device,
        verbose=args.verbose,
        **maml_kwargs,
    )
    formats = ["stdout", "csv"] if args.verbose else ["csv"]
    if args.tensorboard:
        formats.append("tensorboard")
    model.set_logger(configure(str(run_dir), formats))
    horizon = model._require_vec_env().horizon
    budget = args.iterations * args.meta_batch_size * args.fast_batch_size * horizon * (args.num_inner_steps + 1)
    model.learn(budget, callback=StopTrainingOnMaxIterations(args.iterations), progress_bar=not args.no_progress_bar)
    model.save(run_dir / "model.zip")
    if getattr(model.sampler, "history", None):
        save_curriculum_csv(model, run_dir / "curriculum.csv")
        plot_curriculum(model, path=run_dir / "curriculum.png")
    print(f"Saved the model and its progress.csv to {run_dir}")
    return run_dir


def evaluate(args: argparse.Namespace) -> pathlib.Path:
    """Adapt on a task grid and write ``evaluation.csv`` / ``evaluation.json``."""
    model_path = args.run / "model.zip" if args.run.is_dir() else args.run
    config_path = model_path.parent / "config.json"
    config = json.loads(config_path.read_text()) if config_path.exists() else {}
    env_id = args.env or config.get("env", DEFAULT_ENV)
    env_kwargs = args.env_kwargs if args.env_kwargs is not None else config.get("env_kwargs", {})
    env = gym.make(env_id, **env_kwargs)
    model = sb3_meta.MAML.load(model_path, env=env, device="cpu")
    low, high, step = args.grid
    tasks = task_grid(low, high, step, dim=int(np.prod(get_task_env(env).task_space.shape)))
    results = evaluate_adaptation(model, env, tasks, n_episodes=args.episodes, num_steps=args.steps, seed=args.seed)
    stem = args.output or model_path.parent / "evaluation"
    results.save(pathlib.Path(f"{stem}.csv"))
    results.save(pathlib.Path(f"{stem}.json"))
    if results.tasks.shape[1] == 2:
        plot_task_heatmap(results, titles=[model_path.parent.name], path=pathlib.Path(f"{stem}_heatmap.png"))
        print(f"Wrote {stem}_heatmap.png")
    elif results.tasks.shape[1] == 1:
        plot_task_curve(results, path=pathlib.Path(f"{stem}_curve.png"))
        print(f"Wrote {stem}_curve.png")
    print(f"{len(results)} tasks, {args.episodes} episodes, {args.steps} inner step(s)")
    for key, value in results.summary().items():
        print(f"  {key:24s} {value:9.2f}")
    print(f"Wrote {stem}.csv and {stem}.json")
    return pathlib.Path(f"{stem}.csv")


def _results_label(path: pathlib.Path) -> str:
    """Panel title for a results path: a run's evaluation file is named "evaluation", so its run folder says more."""
    if path.is_dir() or path.stem == "evaluation":
        return path.name if path.is_dir() else path.parent.name
    return path.stem


def plot(args: argparse.Namespace) -> pathlib.Path:
    """Draw one figure from results files (or, for ``--kind curriculum``, run folders / curriculum.csv files)."""
    first = args.results[0]
    output = args.output or (first if first.is_dir() else first.parent) / f"{args.kind}.png"
    if args.kind == "curriculum":
        paths = [p / "curriculum.csv" if p.is_dir() else p for p in args.results]
        history = [tasks for path in paths for tasks in load_curriculum_csv(path)]
        plot_curriculum(history, path=output)
    else:
        runs = [AdaptationResults.load(p / "evaluation.json" if p.is_dir() else p) for p in args.results]
        labels = args.titles or [_results_label(p) for p in args.results]
        if len(labels) != len(runs):
            raise ValueError(f"--titles got {len(labels)} titles for {len(runs)} results files; give one per file.")
        if args.kind == "heatmap":
            plot_task_heatmap(runs, value=args.value, titles=labels, vmin=args.vmin, vmax=args.vmax, path=output)
        elif args.kind == "curve":
            plot_task_curve(runs, labels=labels, path=output)
        else:
            plot_negative_adaptation(runs, labels=labels, path=output)
    print(f"Wrote {output}")
    return output


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # argparse reads "--grid -2:2:0.5" as two options; glue the value to its flag.
    for index, token in enumerate(argv[:-1]):
        if token == "--grid":
            argv[index : index + 2] = [f"--grid={argv[index + 1]}"]
            break
    args = build_parser().parse_args(argv)
    try:
        {"train": train, "evaluate": evaluate, "plot": plot}[args.command](args)
    except ValueError as error:
        print(f"sb3-meta {args.command}: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
