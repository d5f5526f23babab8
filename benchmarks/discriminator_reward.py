"""Is Meta-ADR's reward informative? MAML-TRPO + MetaADR on Navigation2D, per meta-iteration diagnostics.

Each run (configuration x training box x seed) trains MAML with the reference settings of
``sb3_meta/experiments/configs/navigation-meta-adr.yaml`` (meta-batch 20, fast batch 20, fast-lr 0.1, one inner step,
target KL 0.01) and records per iteration: the discriminator's held-out accuracy (on the iteration's pre/post
transitions before it trains on them), the spread of the per-task rewards, and, from
:class:`~sb3_meta.evaluation.CurriculumDiagnosticsCallback`, the rank correlation of a task's reward with its
post-adaptation return and with its post - pre gain on fresh episodes (the task re-adapted on fresh data). A run
writes ``--out/<config>_box<box>_seed<seed>.json``; a run whose JSON exists is skipped (resume). Then the table (per
configuration and box, means over seeds of the per-run means over iterations after the warm-up, 95% bootstrap
intervals over seeds) and the figure (``--figure``). The reward spread is in the units of each reward form (the mean
logit's spread is about twice the paper form's while ``D`` is near 0.5): compare it over iterations within a form (a
collapse towards 0 is saturation); the rank correlations compare across forms.

Configurations: ``paper`` (``MetaADR()``: the paper's reward ``log(mean D) - log 0.5``), ``logit`` (the mean logit),
``smooth0.2`` (label smoothing 0.2), ``updates2`` (2 discriminator updates per iteration instead of 10),
``reset10`` (a new discriminator every 10 iterations), ``adr-defaults`` (``MetaADR.adr_defaults()``: the ADR code's
particles, the paper's reward).

    python benchmarks/discriminator_reward.py --iterations 100 --seeds 0 1 2 --workers 2
    python benchmarks/discriminator_reward.py --iterations 3 --seeds 0 --configs paper logit   # smoke run
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from bench_utils import (
    NAVIGATION,
    busy_and_stolen,
    command_line,
    cpu_times,
    machine_line,
    make_parser,
    median_range,
    navigation_maml,
    parse,
    print_table,
)
from stable_baselines3.common.logger import KVWriter, Logger

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.statistics import mean_interval
from sb3_meta.evaluation import CurriculumDiagnosticsCallback
from sb3_meta.utils.files import write_text_atomic

ENV_ID = NAVIGATION
#: the MAML settings of sb3_meta/experiments/configs/navigation-meta-adr.yaml
MAML_KWARGS = {"meta_batch_size": 20, "fast_batch_size": 20, "fast_lr": 0.1, "n_inner_steps": 1, "target_kl": 0.01}
CONFIGS: dict[str, Callable[[], sb3_meta.MetaADR]] = {
    "paper": lambda: sb3_meta.MetaADR(),
    "logit": lambda: sb3_meta.MetaADR(reward_form="mean_logit"),
    "smooth0.2": lambda: sb3_meta.MetaADR(label_smoothing=0.2),
    "updates2": lambda: sb3_meta.MetaADR(discriminator_updates=2),
    "reset10": lambda: sb3_meta.MetaADR(discriminator_reset_every=10),
    "adr-defaults": lambda: sb3_meta.MetaADR.adr_defaults(),
}
#: the logged curriculum statistics a run keeps per iteration
LOGGED = ("discriminator_accuracy", "discriminator_loss", "reward_mean", "reward_spread", "reward_min", "reward_max")
#: held-out accuracy from which the discriminator counts as saturated
SATURATED = 0.95


class DumpRecorder(KVWriter):
    """Keeps every logger dump (one per meta-iteration) in :attr:`dumps`."""

    def __init__(self) -> None:
        self.dumps: list[dict[str, Any]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.dumps.append(dict(key_values))

    def close(self) -> None:
        pass


def run_path(out: pathlib.Path, config: str, box: float, seed: int) -> pathlib.Path:
    return out / f"{config}_box{box}_seed{seed}.json"


def train(config: str, box: float, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train one run and write its JSON: one row per meta-iteration, the diagnostics' records, the settings."""
    th.set_num_threads(args.threads)  # again here: a spawned worker process starts with torch's default
    env = gym.make(ENV_ID, task_low=-box, task_high=box)
    model = navigation_maml(seed, env, sampler=CONFIGS[config](), **MAML_KWARGS)
    recorder = DumpRecorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    diagnostics = CurriculumDiagnosticsCallback(n_episodes=args.n_episodes, every=args.every, seed=seed)
    start = time.perf_counter()
    model.learn(
        args.iterations * model.max_timesteps_per_iteration,
        callback=[StopTrainingOnMaxIterations(args.iterations), diagnostics],
    )
    seconds = time.perf_counter() - start
    by_iteration = {record["iteration"]: record for record in diagnostics.records}
    rows = []
    for iteration, dump in enumerate(recorder.dumps):
        record = by_iteration.get(iteration, {})
        rows.append(
            {
                "iteration": iteration,
                **{name: dump[f"curriculum/{name}"] for name in LOGGED},
                "pre_adaptation_return": dump["rollout/pre_adaptation_return"],
                "post_adaptation_return": dump["rollout/post_adaptation_return"],
                "rank_corr_post": record.get("rank_corr_post"),
                "rank_corr_gain": record.get("rank_corr_gain"),
            }
        )
    result = {
        "config": config,
        "box": box,
        "seed": seed,
        "iterations": args.iterations,
        "n_episodes": args.n_episodes,
        "every": args.every,
        "threads": args.threads,
        "maml_kwargs": MAML_KWARGS,
        "seconds": seconds,
        "rows": rows,
        "records": diagnostics.records,
    }
    # Written last and atomically: a run with a JSON is complete, which is what resuming relies on.
    write_text_atomic(run_path(args.out, config, box, seed), json.dumps(result))
    print(f"{config} box +-{box} seed {seed}: {seconds:.0f} s", flush=True)
    return result


def run_summary(rows: list[dict[str, Any]], warmup: int) -> dict[str, float]:
    """
    :param rows: a run's per-iteration rows
    :param warmup: iterations left out at the start
    :return: the run's means over the iterations after the warm-up (``nan`` where an iteration has no value)
    """
    kept = rows[warmup:]

    def mean(name: str) -> float:
        values = np.array([np.nan if r[name] is None else r[name] for r in kept], dtype=np.float64)
        return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")

    accuracy = np.array([r["discriminator_accuracy"] for r in kept], dtype=np.float64)
    return {
        "accuracy": mean("discriminator_accuracy"),
        "saturated_share": float((accuracy >= SATURATED).mean()) if len(accuracy) else float("nan"),
        "reward_spread": mean("reward_spread"),
        "rank_corr_post": mean("rank_corr_post"),
        "rank_corr_gain": mean("rank_corr_gain"),
        "post_adaptation_return": mean("post_adaptation_return"),
    }


def interval_cell(values: list[float]) -> str:
    """:return: ``mean [low, high]`` over seeds (95% bootstrap), finite values only; ``-`` if there are none"""
    finite = [v for v in values if np.isfinite(v)]
    if not finite:
        return "-"
    interval = mean_interval(finite)
    if np.isnan(interval.low):
        return f"{interval.estimate:.3g} (1 seed)"
    return f"{interval.estimate:.3g} [{interval.low:.3g}, {interval.high:.3g}]"


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """:return: the mean of each value and the ``window - 1`` before it, ``nan`` values left out"""
    out = np.full(len(values), np.nan)
    for index in range(len(values)):
        chunk = values[max(0, index - window + 1) : index + 1]
        if np.isfinite(chunk).any():
            out[index] = np.nanmean(chunk)
    return out


def report(results: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """Print the table and draw the figure of the finished runs."""
    warmup = min(args.warmup, args.iterations // 2)
    summary_names = ("accuracy", "saturated_share", "reward_spread", "rank_corr_post", "rank_corr_gain")
    rows, table = [], {}
    for config in args.configs:
        for box in args.boxes:
            runs = [r for r in results if r["config"] == config and r["box"] == box]
            if not runs:
                continue
            summaries = [run_summary(r["rows"], warmup) for r in runs]
            per_iteration = [r["seconds"] / len(r["rows"]) for r in runs]
            cells = [config, f"+-{box}", ",".join(str(r["seed"]) for r in runs)]
            cells += [interval_cell([s[name] for s in summaries]) for name in summary_names]
            cells.append(median_range(per_iteration, "{:.1f}"))
            rows.append(cells)
            table[f"{config}/box{box}"] = {"seeds": [r["seed"] for r in runs], "per_seed": summaries}
    print(f"MAML-TRPO + MetaADR on {ENV_ID}, {MAML_KWARGS}, {args.iterations} iterations")
    print(
        f"per run: means over iterations {warmup}..{args.iterations - 1} (warm-up {warmup} left out); per cell: mean over "
        f"seeds [95% bootstrap interval]; diagnostics on {args.n_episodes} fresh episodes per task every {args.every} "
        "iteration(s), the task re-adapted on fresh data"
    )
    print(machine_line())
    print(f"runs in parallel: {args.workers}, torch threads per run: {args.threads}")
    print(command_line())
    headers = ["config", "box", "seeds", "held-out acc", f"share acc>={SATURATED}", "reward spread"]
    headers += ["corr(r, post)", "corr(r, gain)", "s/iteration (diagnostics incl.)"]
    print_table(headers, rows)
    write_text_atomic(args.out / "summary.json", json.dumps(table, indent=2))
    draw(results, args)


def draw(results: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """Per configuration (columns): accuracy, reward spread and rank correlations vs iteration, mean over seeds."""
    from matplotlib.figure import Figure

    configs = [c for c in args.configs if any(r["config"] == c for r in results)]
    figure = Figure(figsize=(3.6 * len(configs), 8.0))
    axes = figure.subplots(3, len(configs), squeeze=False, sharex=True)
    for column, config in enumerate(configs):
        for box, color in zip(args.boxes, ("tab:blue", "tab:orange", "tab:green", "tab:red")):
            runs = [r for r in results if r["config"] == config and r["box"] == box]
            if not runs:
                continue

            def series(name: str, runs: list[dict[str, Any]] = runs) -> np.ndarray:
                values = [[np.nan if row[name] is None else row[name] for row in run["rows"]] for run in runs]
                length = min(len(v) for v in values)
                stacked = np.array([v[:length] for v in values], dtype=np.float64)
                return np.array([np.nanmean(c) if np.isfinite(c).any() else np.nan for c in stacked.T])

            axes[0, column].plot(series("discriminator_accuracy"), color=color, label=f"+-{box}")
            axes[1, column].plot(series("reward_spread"), color=color, label=f"+-{box}")
            for name, style in (("rank_corr_post", "-"), ("rank_corr_gain", "--")):
                smoothed = moving_average(series(name), args.smooth)
                axes[2, column].plot(smoothed, style, color=color, label=f"+-{box}, {name.removeprefix('rank_corr_')}")
        axes[0, column].set_title(config, fontsize=10)
        axes[0, column].axhline(SATURATED, color="grey", lw=0.5)
        axes[2, column].axhline(0.0, color="grey", lw=0.5)
        axes[2, column].set_xlabel("meta-iteration")
    axes[0, 0].set_ylabel("held-out accuracy")
    axes[1, 0].set_ylabel("reward spread (std over tasks)")
    axes[2, 0].set_ylabel(f"rank corr. (mean of {args.smooth} it.)")
    for ax in axes.ravel():
        ax.legend(fontsize=6)
    figure.tight_layout()
    figure.savefig(args.figure, dpi=80)
    print(f"figure: {args.figure}")


def main() -> None:
    parser = make_parser(__doc__, threads=1, threads_help="torch threads per run")
    parser.add_argument("--configs", nargs="+", choices=list(CONFIGS), default=list(CONFIGS))
    parser.add_argument("--boxes", nargs="+", type=float, default=[0.5, 2.0], help="training goals U[-box, box]^2")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=10, help="iterations left out of the table (at most half)")
    parser.add_argument("--n-episodes", type=int, default=10, help="fresh episodes per task for the diagnostics")
    parser.add_argument("--every", type=int, default=1, help="meta-iterations between diagnostics")
    parser.add_argument("--smooth", type=int, default=10, help="moving-average window of the plotted correlations")
    parser.add_argument("--workers", type=int, default=1, help="runs in parallel processes")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/discriminator_reward"))
    parser.add_argument("--figure", type=pathlib.Path, default=None, help="default: --out/discriminator_reward.png")
    args = parse(parser)
    if args.iterations < 1 or args.workers < 1:
        parser.error("--iterations and --workers must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    args.figure = args.figure or args.out / "discriminator_reward.png"

    jobs = [(c, b, s) for c in args.configs for b in args.boxes for s in args.seeds]
    done = {job: run_path(args.out, *job) for job in jobs if run_path(args.out, *job).exists()}
    todo = [job for job in jobs if job not in done]
    print(f"{len(jobs)} runs: {len(done)} done, {len(todo)} to train", flush=True)
    before = cpu_times()
    if args.workers == 1:
        for job in todo:
            train(*job, args)
    else:
        # spawn: a forked child would inherit torch's thread pool state from the parent
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            for future in [pool.submit(train, *job, args) for job in todo]:
                future.result()
    if todo:
        print(busy_and_stolen(before, cpu_times()))
    results = [json.loads(run_path(args.out, *job).read_text()) for job in jobs]
    for result in results:
        if result["iterations"] != args.iterations:
            raise SystemExit(
                f"{run_path(args.out, result['config'], result['box'], result['seed'])} has "
                f"{result['iterations']} iterations, not {args.iterations}: use another --out"
            )
    report(results, args)


if __name__ == "__main__":
    main()
