"""Command line: ``sb3-meta train``, ``evaluate``, ``plot``, ``video``, ``envs`` and ``sweep``."""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common import logger as sb3_logger

import sb3_meta
from sb3_meta.common.plotting import (
    load_curriculum_csv,
    plot_curriculum,
    plot_negative_adaptation,
    plot_task_curve,
    plot_task_heatmap,
)
from sb3_meta.common.results import AdaptationResults, task_grid
from sb3_meta.envs.registration import METAWORLD_INSTALL, METAWORLD_TASK_ENVS
from sb3_meta.envs.task_space import get_task_env
from sb3_meta.envs.vec_task_env import find_horizon
from sb3_meta.evaluation import evaluate_adaptation
from sb3_meta.evaluation.video import HeadlessRenderingError, record_adaptation
from sb3_meta.experiments.config import ALGORITHMS, ConfigError, RunConfig, load_run_config, make_checked_env
from sb3_meta.experiments.runner import train_run
from sb3_meta.experiments.sweep_cli import add_sweep_command, run_sweep_command
from sb3_meta.presets import find_preset, sampler_factories, sampler_kwargs_for
from sb3_meta.utils.checks import check_count, check_finite_number
from sb3_meta.utils.deprecation import warn_renamed

DEFAULT_ENV = "sb3_meta/Navigation2D-v0"
#: task envs that need no extra
BUILT_IN_ENVS = ("sb3_meta/Navigation2D-v0",)
PLOT_KINDS = ["heatmap", "curve", "negative-adaptation", "curriculum"]


def _parse_grid(text: str) -> tuple[float, float, float]:
    try:
        low, high, step = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--grid must be LOW:HIGH:STEP (e.g. -2:2:0.5), got {text!r}") from None
    if not (np.isfinite([low, high, step]).all() and step > 0 and high >= low):
        raise argparse.ArgumentTypeError(f"--grid needs finite LOW <= HIGH and STEP > 0 (e.g. -2:2:0.5), got {text!r}")
    return low, high, step


def _parse_json_dict(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"max_episode_steps\": 50}}': {error}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _parse_threads(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 1, got {text!r}")
    return value


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default in ``--help`` where it has one (not for flags and options without a value)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False, argparse.SUPPRESS) or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class _RenamedFlag(argparse.Action):
    """
    The old spelling of a renamed option, hidden from ``--help``: it sets the new option's value, with a warning.

    :param new_flag: the option's new spelling
    """

    def __init__(self, option_strings: list[str], dest: str, new_flag: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.new_flag = new_flag

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None
    ) -> None:
        warn_renamed(option_string or self.option_strings[0], self.new_flag, f"{parser.prog} option")
        setattr(namespace, self.dest, values)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose mistakes take one line and point to ``--help`` (not argparse's whole usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see '{self.prog} --help'\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sb3-meta", description="Meta-RL with learned task curricula for SB3.")
    parser.add_argument("--version", action="version", version=f"sb3-meta {sb3_meta.__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    defaults = _HelpFormatter
    train = commands.add_parser(
        "train",
        help="meta-train MAML-TRPO; writes a run folder",
        description="Meta-train MAML-TRPO into a run folder (resumable: run the same command again to continue).",
        formatter_class=defaults,
    )
    train.add_argument("--config", type=pathlib.Path, default=None, help="a run config (.yaml/.json) instead of the run flags")
    train.add_argument("--env", default=None, help=f"task env id, or module:EnvId (default {DEFAULT_ENV})")
    train.add_argument("--env-kwargs", type=_parse_json_dict, default=None, help="JSON object of env constructor kwargs")
    train.add_argument("--sampler", choices=list(sampler_factories()), default=None, help="training-task sampler (uniform)")
    train.add_argument("--sampler-kwargs", type=_parse_json_dict, default=None, help="JSON object of sampler kwargs")
    train.add_argument("--iterations", type=int, default=None, help="meta-iterations (100; the reference trains 500)")
    train.add_argument("--algorithm", choices=["maml", "reptile"], default=None, help="the meta-learner (maml)")
    train.add_argument(
        "--reptile-kwargs",
        type=_parse_json_dict,
        default=None,
        help='JSON object of Reptile\'s arguments, e.g. {"inner_algorithm": "ppo", "n_inner_updates": 2}',
    )
    train.add_argument("--seed", type=int, default=None, help="seed (0)")
    for flag, kind, text in (
        ("--meta-batch-size", int, "tasks per iteration"),
        ("--fast-batch-size", int, "episodes per task and phase"),
        ("--fast-lr", float, "inner-loop learning rate"),
        ("--n-inner-steps", int, "inner steps"),
        ("--target-kl", float, "TRPO max KL"),
        ("--workers", int, "cores sampling uses: C threads for the MuJoCo families, worker processes for other envs"),
    ):
        train.add_argument(flag, type=kind, default=None, help=f"{text} (default: the env family's preset)")
    train.add_argument(
        "--num-inner-steps", dest="n_inner_steps", type=int, default=None, action=_RenamedFlag, new_flag="--n-inner-steps"
    )
    train.add_argument("--first-order", action="store_true", default=None, help="first-order MAML")
    train.add_argument("--checkpoint-freq", type=int, default=None, help="meta-iterations between checkpoints (10)")
    train.add_argument(
        "--run-dir", type=pathlib.Path, default=None, help="output folder (default runs/<env>-<sampler>-seed<seed>-<time>)"
    )
    train.add_argument(
        "--threads",
        type=_parse_threads,
        default="auto",
        help="torch threads, or 'auto': before each meta-iteration, the cores other processes left free (at least 1)",
    )
    train.add_argument("--device", default="cpu", help="torch device")
    train.add_argument("--tensorboard", action="store_true", help="also write tensorboard logs to the run folder")
    train.add_argument("--no-progress-bar", action="store_true", help="hide the progress bar")
    train.add_argument("--print-freq", type=int, default=10, help="iterations between progress lines")
    train.add_argument(
        "--verbose", "-v", type=int, default=1, help="0 quiet, 1 a line every --print-freq iterations, 2 SB3's table too"
    )

    evaluate = commands.add_parser(
        "evaluate", help="adapt a trained model on a task grid, before and after the inner loop", formatter_class=defaults
    )
    evaluate.add_argument("run", type=pathlib.Path, help="run folder (with model.zip) or a model .zip")
    evaluate.add_argument("--grid", type=_parse_grid, default=(-2.0, 2.0, 0.5), help="LOW:HIGH:STEP per task dimension")
    evaluate.add_argument("--episodes", type=int, default=20)
    evaluate.add_argument("--steps", type=int, default=1, help="inner steps")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--env", default=None, help="task env id (default: the run's)")
    evaluate.add_argument("--env-kwargs", type=_parse_json_dict, default=None)
    evaluate.add_argument("--output", type=pathlib.Path, default=None, help="results path stem (default RUN/evaluation)")

    plot = commands.add_parser(
        "plot", help="draw figures from evaluation results or a run's curriculum", formatter_class=defaults
    )
    plot.add_argument("results", nargs="+", type=pathlib.Path, help="results .csv/.json files (or run folders for curriculum)")
    plot.add_argument("--kind", choices=PLOT_KINDS, default="heatmap")
    plot.add_argument("--output", type=pathlib.Path, default=None, help="figure path, .png or .pdf (default beside the input)")
    plot.add_argument("--titles", nargs="+", default=None, help="one panel title / legend label per results file")
    plot.add_argument(
        "--value", default="post_mean", choices=["post_mean", "pre_mean", "adaptation_gain"], help="heatmap value"
    )
    plot.add_argument("--vmin", type=float, default=None, help="heatmap colour-scale minimum (lower values share its colour)")
    plot.add_argument("--vmax", type=float, default=None, help="heatmap colour-scale maximum")
    video = commands.add_parser(
        "video",
        help="record a task's pre- and post-adaptation episodes as an MP4 (headless)",
        description="Record the pre-adaptation episode and the post-adaptation episode(s) of one task as an MP4.",
        formatter_class=defaults,
    )
    video.add_argument("run", type=pathlib.Path, help="run folder (with model.zip) or a model .zip")
    video.add_argument("--task", type=float, nargs="+", required=True, help="the task, e.g. --task 0.3 -0.2")
    video.add_argument("--output", type=pathlib.Path, required=True, help="the .mp4 file to write")
    video.add_argument("--post-episodes", type=int, default=1, help="post-adaptation episodes to show")
    video.add_argument("--steps", type=int, default=None, help="inner steps (default: the model's)")
    video.add_argument("--size", type=int, nargs=2, default=(480, 480), metavar=("WIDTH", "HEIGHT"))
    video.add_argument("--fps", type=int, default=30)
    video.add_argument("--seed", type=int, default=0)
    commands.add_parser(
        "envs",
        help="list the registered task families: task space, horizon, observation and action sizes, preset, extra",
        formatter_class=defaults,
    )
    add_sweep_command(commands)
    return parser


#: run-config keys that are also ``train`` flags of the same name
_RUN_FLAGS = (
    "env",
    "env_kwargs",
    "sampler",
    "sampler_kwargs",
    "iterations",
    "seed",
    "checkpoint_freq",
    "algorithm",
    "reptile_kwargs",
)
#: the MAML flags that Reptile takes too
_SHARED_FLAGS = ("meta_batch_size", "workers")
_MAML_FLAGS = {
    "meta_batch_size": "meta_batch_size",
    "fast_batch_size": "fast_batch_size",
    "fast_lr": "fast_lr",
    "n_inner_steps": "n_inner_steps",
    "target_kl": "target_kl",
    "first_order": "first_order",
    "workers": "n_workers",
}


#: per command, the flags whose values Python functions check under their own names: checked here first, so that a
#: mistake names the flag (and, before anything is made, leaves nothing on disk); flag -> (attribute, check)
_CHECKED_FLAGS: dict[str, dict[str, tuple[str, Callable[[str, Any], Any]]]] = {
    "train": {
        "--meta-batch-size": ("meta_batch_size", check_count),
        "--fast-batch-size": ("fast_batch_size", check_count),
        "--n-inner-steps": ("n_inner_steps", partial(check_count, least=0)),
        "--workers": ("workers", check_count),
        "--fast-lr": ("fast_lr", partial(check_finite_number, above=0)),
        "--target-kl": ("target_kl", partial(check_finite_number, above=0)),
        "--print-freq": ("print_freq", check_count),
    },
    "evaluate": {
        "--episodes": ("episodes", check_count),
        "--steps": ("steps", partial(check_count, least=0)),
    },
    "video": {
        "--post-episodes": ("post_episodes", check_count),
        "--steps": ("steps", partial(check_count, least=0)),
        "--fps": ("fps", check_count),
        "--size": ("size", lambda flag, value: [check_count(flag, side, least=16) for side in value]),
    },
}


def check_flags(args: argparse.Namespace) -> None:
    """:raises ValueError: naming the flag, for a value of :data:`_CHECKED_FLAGS` out of its range (unset ones pass)"""
    for flag, (attribute, check) in _CHECKED_FLAGS.get(args.command, {}).items():
        value = getattr(args, attribute, None)
        if value is not None:
            check(flag, value)


def run_config_from_args(args: argparse.Namespace) -> RunConfig:
    """:return: the run config of ``sb3-meta train``: the ``--config`` file, or the run flags over the defaults."""
    given = {flag for flag in [*_RUN_FLAGS, *_MAML_FLAGS] if getattr(args, flag) is not None}
    if args.config is not None:
        if given:
            flags = ", ".join(f"--{flag.replace('_', '-')}" for flag in sorted(given))
            raise ValueError(f"give the run settings in {args.config} or as flags, not both ({flags})")
        return load_run_config(args.config)
    data: dict[str, Any] = {key: getattr(args, key) for key in _RUN_FLAGS if getattr(args, key) is not None}
    if "sampler" in data:
        # The family's defaults where the sampler needs values per env (BoundaryADR's thresholds).
        data["sampler_kwargs"] = sampler_kwargs_for(
            data.get("env", DEFAULT_ENV), data["sampler"], data.get("sampler_kwargs", {})
        )
    maml_kwargs = {key: getattr(args, flag) for flag, key in _MAML_FLAGS.items() if getattr(args, flag) is not None}
    if data.get("algorithm") == "reptile":
        own = sorted(flag for flag in _MAML_FLAGS if flag not in _SHARED_FLAGS and getattr(args, flag) is not None)
        if own:
            raise ValueError(f"--{own[0].replace('_', '-')} is a MAML setting: give Reptile's in --reptile-kwargs")
        data["reptile_kwargs"] = {**data.get("reptile_kwargs", {}), **maml_kwargs}
    else:
        data["maml_kwargs"] = maml_kwargs
    try:
        return RunConfig.from_dict(data, source="flags")
    except ConfigError as error:
        flag = {"maml_kwargs": "MAML settings"}.get(error.key, f"--{error.key.split('.')[0].replace('_', '-')}")
        raise ValueError(f"{flag}: {error.message}") from None


def train(args: argparse.Namespace) -> pathlib.Path:
    """Meta-train one run into its folder (resuming it if the folder holds a checkpoint); print a summary."""
    if args.threads != "auto":
        th.set_num_threads(args.threads)
    config = run_config_from_args(args)
    run_dir = args.run_dir or pathlib.Path("runs") / (
        f"{config.env.split('/')[-1].split(':')[-1]}-{config.sampler}-seed{config.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    if args.tensorboard and sb3_logger.SummaryWriter is None:
        raise ValueError('--tensorboard needs tensorboard, which is not installed: pip install "sb3-meta[tensorboard]"')
    args.run_dir = run_dir  # for the command that continues the run after Ctrl-C
    if args.verbose:
        print(f"Run folder: {run_dir}", flush=True)
    summary = train_run(
        config,
        run_dir,
        # In a log file a bar's animation is noise: the periodic lines of --verbose 1 report progress there.
        progress_bar=not args.no_progress_bar and sys.stdout.isatty(),
        verbose=args.verbose,
        print_freq=args.print_freq,
        tensorboard=args.tensorboard,
        device=args.device,
        adaptive_threads=args.threads == "auto",
    )
    if args.verbose:
        _print_summary(summary, run_dir)
    return run_dir


def _print_summary(summary: dict[str, Any], run_dir: pathlib.Path) -> None:
    if summary.get("skipped"):
        print(f"{run_dir} already holds this finished run; nothing to do.")
    returns = [
        f"{phase}-adaptation return {summary[f'{phase}_adaptation_return']:.2f}"
        for phase in ("post", "pre")
        if f"{phase}_adaptation_return" in summary
    ]
    print(f"Trained {summary['iterations']} meta-iterations; last iteration: {', '.join(returns)}.")
    for key, value in summary.get("evaluation", {}).items():
        print(f"  evaluation {key:22s} {value:9.2f}")
    print(f"Wrote to {run_dir}: {', '.join(summary['files'])}")


def evaluate(args: argparse.Namespace) -> pathlib.Path:
    """Adapt on a task grid and write ``evaluation.csv`` / ``evaluation.json``."""
    model_path = args.run / "model.zip" if args.run.is_dir() else args.run
    config_path = model_path.parent / "config.json"
    try:
        config = json.loads(config_path.read_text()) if config_path.exists() else {}
    except json.JSONDecodeError as error:
        raise ValueError(f"{config_path} is not valid JSON ({error}): restore it, or pass --env.") from None
    env_id = args.env or config.get("env", DEFAULT_ENV)
    env_kwargs = args.env_kwargs if args.env_kwargs is not None else config.get("env_kwargs", {})
    env = make_checked_env("--env" if args.env else str(config_path), env_id, env_kwargs)
    algorithm = config.get("algorithm", "maml")
    if algorithm not in ALGORITHMS:
        raise ValueError(f"{config_path} names an unknown algorithm {algorithm!r} (known: {', '.join(ALGORITHMS)})")
    model = ALGORITHMS[algorithm].load(model_path, env=env, device="cpu")
    low, high, step = args.grid
    tasks = task_grid(low, high, step, dim=int(np.prod(get_task_env(env).task_space.shape)))
    results = evaluate_adaptation(model, env, tasks, n_episodes=args.episodes, n_steps=args.steps, seed=args.seed)
    stem = args.output or model_path.parent / "evaluation"
    written = [pathlib.Path(f"{stem}.csv"), pathlib.Path(f"{stem}.json")]
    for path in written:
        try:
            results.save(path)
        except OSError as error:
            raise ValueError(f"Cannot write {path} ({error.strerror}): give an --output you can write to.") from None
    if results.tasks.shape[1] == 2:
        written.append(pathlib.Path(f"{stem}_heatmap.png"))
        plot_task_heatmap(results, titles=[model_path.parent.name], path=written[-1])
    elif results.tasks.shape[1] == 1:
        written.append(pathlib.Path(f"{stem}_curve.png"))
        plot_task_curve(results, path=written[-1])
    print(f"{len(results)} tasks, {args.episodes} episodes, {args.steps} inner step(s)")
    for key, value in results.summary().items():
        print(f"  {key:24s} {value:9.2f}")
    print(f"Wrote {', '.join(str(path) for path in written)}")
    return pathlib.Path(f"{stem}.csv")


def _results_label(path: pathlib.Path) -> str:
    """Panel title for a results path: a run's evaluation file is named "evaluation", so its run folder says more."""
    if path.is_dir() or path.stem == "evaluation":
        return path.name if path.is_dir() else path.parent.name
    return path.stem


def plot(args: argparse.Namespace) -> pathlib.Path:
    """Draw one figure from results files (or, for ``--kind curriculum``, run folders / curriculum.csv files)."""
    if args.vmin is not None and args.vmax is not None and args.vmin > args.vmax:
        raise ValueError(f"--vmin must be at most --vmax, got --vmin {args.vmin:g} and --vmax {args.vmax:g}")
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


def describe_task_envs() -> list[dict[str, str]]:
    """:return: one row per registered sb3-meta task env: id, task space, horizon, sizes, preset and extra"""
    rows = []
    for env_id in sorted(name for name in gym.registry if name.startswith("sb3_meta/")):
        spec = gym.registry[env_id]
        if env_id in METAWORLD_TASK_ENVS:
            extra, install = "metaworld", METAWORLD_INSTALL
        else:
            extra = "-" if env_id in BUILT_IN_ENVS else "mujoco"
            install = f'pip install "sb3-meta[{extra}]"'
        preset = find_preset(env_id)
        row = {"id": env_id, "horizon": str(spec.max_episode_steps or "-"), "preset": preset.name if preset else "-"}
        try:
            env = gym.make(env_id)
        except gym.error.DependencyNotInstalled:
            row.update(task="-", observation="-", action="-", extra=f"{extra} (missing: {install})")
        else:
            space = get_task_env(env).task_space
            low, high = np.unique(space.low), np.unique(space.high)
            box = (
                f"[{low[0]:g}, {high[0]:g}]"
                if len(low) == len(high) == 1
                else f"[{space.low.tolist()}, {space.high.tolist()}]"
            )
            row.update(
                horizon=str(find_horizon(env)),
                task=f"{space.shape} in {box}",
                observation=str(int(np.prod(env.observation_space.shape or ()))),
                action=str(int(np.prod(env.action_space.shape or ()))),
                extra=extra,
            )
            env.close()
        rows.append(row)
    return rows


def video(args: argparse.Namespace) -> pathlib.Path:
    """Record a task's adaptation as an MP4 (:func:`~sb3_meta.evaluation.video.record_adaptation`)."""
    if args.output.suffix.lower() != ".mp4":
        raise ValueError(f"--output must name an .mp4 file, got {str(args.output)!r}")
    model_path = args.run / "model.zip" if args.run.is_dir() else args.run
    model = sb3_meta.MAML.load(model_path, device="cpu")
    recorded = record_adaptation(
        model,
        args.task,
        args.output,
        n_post_episodes=args.post_episodes,
        n_steps=args.steps,
        seed=args.seed,
        size=tuple(args.size),
        fps=args.fps,
    )
    returns = ", ".join(f"{phase} {value:.1f}" for phase, value in recorded.returns.items())
    print(f"Wrote {recorded.path}: {recorded.n_frames} frames of {recorded.size[0]}x{recorded.size[1]} at {recorded.fps} fps")
    print(f"Returns: {returns}")
    return recorded.path


def envs(args: argparse.Namespace) -> None:
    """Print :func:`describe_task_envs` as a table."""
    rows = describe_task_envs()
    columns = [
        ("id", "env id"),
        ("task", "task (shape in box)"),
        ("horizon", "horizon"),
        ("observation", "obs"),
        ("action", "act"),
        ("preset", "preset"),
        ("extra", "extra"),
    ]
    widths = {key: max(len(title), *(len(row[key]) for row in rows)) for key, title in columns}
    print("  ".join(title.ljust(widths[key]) for key, title in columns).rstrip())
    for row in rows:
        print("  ".join(row[key].ljust(widths[key]) for key, _ in columns).rstrip())


def _resume_command(argv: list[str], run_dir: pathlib.Path) -> str:
    """:return: the ``sb3-meta train`` command line that continues the run in ``run_dir`` (``argv`` with its folder)"""
    names_folder = any(token == "--run-dir" or token.startswith("--run-dir=") for token in argv)
    return shlex.join(["sb3-meta", *argv, *([] if names_folder else ["--run-dir", str(run_dir)])])


def main(argv: Sequence[str] | None = None) -> int:
    with warnings.catch_warnings():
        if not sys.warnoptions:
            # Python shows a DeprecationWarning only from __main__: show a renamed option's or config key's.
            warnings.filterwarnings("default", message="sb3-meta renamed", category=DeprecationWarning)
        return _main(list(sys.argv[1:] if argv is None else argv))


def _main(argv: list[str]) -> int:
    # argparse reads "--grid -2:2:0.5" as two options; glue the value to its flag.
    for index, token in enumerate(argv[:-1]):
        if token == "--grid":
            argv[index : index + 2] = [f"--grid={argv[index + 1]}"]
            break
    args = build_parser().parse_args(argv)
    if args.command == "sweep":
        return run_sweep_command(args)
    try:
        check_flags(args)
        {"train": train, "evaluate": evaluate, "plot": plot, "envs": envs, "video": video}[args.command](args)
    except (ValueError, ImportError, HeadlessRenderingError) as error:
        print(f"sb3-meta {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.command == "train" and args.run_dir is not None:
            print(
                "sb3-meta train: interrupted; continue (from its last checkpoint, if one was written) with:\n"
                f"  {_resume_command(argv, args.run_dir)}",
                file=sys.stderr,
            )
        else:
            print(f"sb3-meta {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
