"""What the Meta-ADR curriculum does in MAML: Navigation2D runs with a given training box, one per call.

A run trains MAML-TRPO (reference batch sizes unless told otherwise) for ``--iterations`` meta-iterations with
the CSV logger (``progress.csv``, including ``curriculum/*``), evaluates the policy on a 9 x 9 grid of goals over
the training box at checkpoints (one inner step on 20 episodes, then 20 fresh episodes), and at the end on the
81 goals of ``{-2, -1.5, ..., 2}^2``. It saves the proposals of every iteration and a summary JSON. At each
checkpoint it compares the tasks proposed in the 10 iterations after it with the grid: the grid-interpolated
post-adaptation return and pre/post gain of the proposed tasks, against the grid's own means (negative
``post_bias``: proposals lean toward tasks the agent solves worst after adaptation).

    python benchmarks/curriculum_navigation.py --sampler meta-adr --box 2.0 --seed 0 --threads 1
    python benchmarks/curriculum_navigation.py --aggregate      # table and figures from runs/curriculum/*
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import time

import gymnasium as gym
import numpy as np
from bench_utils import NAVIGATION, RESULTS, command_line, machine_line, make_parser, navigation_maml, parse, print_table
from stable_baselines3.common.logger import configure

import sb3_meta
from sb3_meta.common.results import task_grid
from sb3_meta.common.statistics import difference_interval, mean_interval, probability_of_improvement, verdict

SAMPLERS = {
    "uniform": lambda: sb3_meta.Uniform(),
    "meta-adr": lambda: sb3_meta.MetaADR(),
    "meta-adr-adr-defaults": lambda: sb3_meta.MetaADR.adr_defaults(),
}
ENV_ID = NAVIGATION


def grid_lookup(grid: np.ndarray, values: np.ndarray, tasks: np.ndarray) -> np.ndarray:
    """:return: the value of the grid goal nearest to each task."""
    nearest = np.argmin(((tasks[:, None, :] - grid[None]) ** 2).sum(-1), axis=1)
    return values[nearest]


def train(args: argparse.Namespace) -> None:
    run_dir = args.runs / f"{args.sampler}_box{args.box}_seed{args.seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    env = gym.make(ENV_ID, task_low=-args.box, task_high=args.box)
    model = navigation_maml(
        args.seed,
        env,
        sampler=SAMPLERS[args.sampler](),
        meta_batch_size=args.meta_batch_size,
        fast_batch_size=args.fast_batch_size,
    )
    model.set_logger(configure(str(run_dir), ["csv"]))
    box_grid = task_grid(-args.box, args.box, args.box / 4)
    checkpoints: list[dict] = []
    start = time.perf_counter()
    for iteration in range(1, args.iterations + 1):
        model.learn(total_timesteps=1, reset_num_timesteps=False)
        if iteration in args.checkpoints:
            results = sb3_meta.evaluate_adaptation(model, env, box_grid, n_episodes=20, n_steps=1, seed=500 + iteration)
            checkpoints.append({"iteration": iteration, "pre": results.pre_mean.tolist(), "post": results.post_mean.tolist()})
    seconds = time.perf_counter() - start
    history = [np.asarray(h) for h in getattr(model.sampler, "history", [])]
    final = sb3_meta.evaluate_adaptation(model, env, task_grid(-2, 2, 0.5), n_episodes=20, n_steps=1, seed=1000)
    in_box = final.in_distribution
    summary = {
        "sampler": args.sampler,
        "box": args.box,
        "seed": args.seed,
        "iterations": args.iterations,
        "meta_batch_size": args.meta_batch_size,
        "fast_batch_size": args.fast_batch_size,
        "seconds": seconds,
        "grid_post_in_box": float(final.post_mean[in_box].mean()),
        "grid_post_out_of_box": float(final.post_mean[~in_box].mean()) if (~in_box).any() else None,
        "grid_post_all": float(final.post_mean.mean()),
        "grid_pre_all": float(final.pre_mean.mean()),
        "final_grid": {"tasks": final.tasks.tolist(), "pre": final.pre_mean.tolist(), "post": final.post_mean.tolist()},
        "box_grid": box_grid.tolist(),
        "checkpoints": checkpoints,
    }
    if history:
        np.save(run_dir / "history.npy", np.stack(history))
        for checkpoint in checkpoints:
            after = history[checkpoint["iteration"] : checkpoint["iteration"] + 10]
            if not after:
                continue
            proposed = np.concatenate(after)
            post, pre = np.array(checkpoint["post"]), np.array(checkpoint["pre"])
            checkpoint["post_bias"] = float(grid_lookup(box_grid, post, proposed).mean() - post.mean())
            checkpoint["gain_bias"] = float(grid_lookup(box_grid, post - pre, proposed).mean() - (post - pre).mean())
            # Rank correlation over grid goals between how often they were proposed and their post return / gain.
            counts = np.bincount(np.argmin(((proposed[:, None] - box_grid[None]) ** 2).sum(-1), 1), minlength=len(box_grid))
            checkpoint["count_post_corr"] = _spearman(counts, post)
            checkpoint["count_gain_corr"] = _spearman(counts, post - pre)
    (run_dir / "summary.json").write_text(json.dumps(summary))
    print(
        f"{run_dir.name}: {seconds:.0f} s, grid post in-box {summary['grid_post_in_box']:.2f}, "
        f"all {summary['grid_post_all']:.2f}",
        flush=True,
    )


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ranks = [np.argsort(np.argsort(x)).astype(float) for x in (a, b)]
    if ranks[0].std() == 0 or ranks[1].std() == 0:
        return float("nan")
    return float(np.corrcoef(ranks[0], ranks[1])[0, 1])


def interval_table(table: dict[str, dict]) -> None:
    """Print, per box and sampler, the grid returns' mean with its 95% bootstrap interval over seeds, the probability
    of improvement over uniform and the interval of the difference with its verdict (from the per-seed values that
    ``--aggregate`` keeps in its JSON)."""
    rows = []
    for name, entry in table.items():
        box, sampler = name.split("/")
        baseline = table.get(f"{box}/uniform", {})
        for key in ("grid_post_in_box", "grid_post_out_of_box", "grid_post_all"):
            if key not in entry:
                continue
            values = entry[key]["values"]
            cells = [
                box.removeprefix("box+-").replace("box", "+-"),
                sampler,
                key.removeprefix("grid_post_"),
                str(mean_interval(values)),
            ]
            theirs = baseline.get(key, {}).get("values")
            if sampler != "uniform" and theirs:
                difference = difference_interval(values, theirs)
                cells += [f"{probability_of_improvement(values, theirs):.2f}", str(difference), verdict(difference)]
            else:
                cells += ["-", "-", "-"]
            rows.append(cells)
    print("95% bootstrap intervals over seeds; verdict 'better' needs the difference's interval above zero")
    print("(with 3 seeds a side the percentile bootstrap has few distinct resamples: its intervals are too narrow)")
    print_table(["box", "sampler", "goals", "mean [95% CI]", "P(> uniform)", "difference [95% CI]", "verdict"], rows)


def aggregate(args: argparse.Namespace) -> None:
    import pandas as pd
    from matplotlib.figure import Figure

    from sb3_meta.common.plotting import plot_curriculum

    summaries = [json.loads(p.read_text()) for p in sorted(args.runs.glob("*/summary.json"))]
    rows, table = [], {}
    for box in sorted({s["box"] for s in summaries}):
        for sampler in SAMPLERS:
            runs = [s for s in summaries if s["box"] == box and s["sampler"] == sampler]
            if not runs:
                continue
            entry: dict = {"seeds": [r["seed"] for r in runs]}
            cells = [f"+-{box}", sampler, ",".join(str(r["seed"]) for r in runs)]
            for key in ("grid_post_in_box", "grid_post_out_of_box", "grid_post_all"):
                values = [r[key] for r in runs if r[key] is not None]
                if values:
                    mean, spread = statistics.mean(values), statistics.stdev(values) if len(values) > 1 else 0.0
                    entry[key] = {"mean": mean, "std": spread, "values": values}
                    cells.append(f"{mean:.2f} +- {spread:.2f}")
                else:
                    cells.append("-")
            for key in ("post_bias", "gain_bias", "count_post_corr", "count_gain_corr"):
                values = [c[key] for r in runs for c in r["checkpoints"] if key in c and np.isfinite(c[key])]
                entry[key] = statistics.mean(values) if values else None
                cells.append(f"{entry[key]:+.2f}" if values else "-")
            table[f"box{box}/{sampler}"] = entry
            rows.append(cells)
    headers = ["box", "sampler", "seeds", "post in box", "post outside", "post all 81"]
    headers += ["post bias", "gain bias", "corr(count, post)", "corr(count, gain)"]
    print(f"MAML-TRPO on {ENV_ID}, grid evaluation of the final policy on the 81 goals {{-2, ..., 2}}^2")
    print(machine_line())
    print(command_line())
    print_table(headers, rows)
    interval_table(table)
    args.output.write_text(json.dumps(table, indent=2))

    # Curriculum figures: proposals over a run (seed 0) and the logged curriculum statistics (mean over seeds).
    boxes = sorted({s["box"] for s in summaries})
    figure = Figure(figsize=(5.0 * len(boxes) * 2, 8.5))
    axes = figure.subplots(2, 2 * len(boxes), squeeze=False)
    for column, box in enumerate(boxes):
        for offset, sampler in enumerate(("meta-adr", "meta-adr-adr-defaults")):
            run = args.runs / f"{sampler}_box{box}_seed0"
            ax = axes[0, 2 * column + offset]
            if (run / "history.npy").exists():
                history = list(np.load(run / "history.npy"))
                plot_curriculum(history, task_space=gym.spaces.Box(-box, box, (2,)), ax=ax)
            ax.set_title(f"{sampler}, box +-{box}, seed 0", fontsize=9)
        ax = axes[1, 2 * column]
        ax2 = axes[1, 2 * column + 1]
        for sampler, style in (("meta-adr", "-"), ("meta-adr-adr-defaults", "--")):
            done = [p.parent for p in args.runs.glob(f"{sampler}_box{box}_seed*/summary.json")]
            frames = [pd.read_csv(run / "progress.csv") for run in done]
            if not frames:
                continue
            accuracy = np.nanmean([f["curriculum/discriminator_accuracy"].to_numpy()[: args.iterations] for f in frames], 0)
            reward = np.nanmean([f["curriculum/reward_mean"].to_numpy()[: args.iterations] for f in frames], 0)
            ax.plot(accuracy, style, label=f"{sampler}")
            ax2.plot(reward, style, label=f"{sampler}")
        ax.set_title(f"discriminator accuracy, box +-{box}", fontsize=9)
        ax2.set_title(f"mean particle reward, box +-{box}", fontsize=9)
        for a in (ax, ax2):
            a.set_xlabel("meta-iteration")
            a.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(args.figure, dpi=80)


def main() -> None:
    parser = make_parser(__doc__, threads=1, seed=0)
    parser.add_argument("--sampler", choices=sorted(SAMPLERS), default="meta-adr")
    parser.add_argument("--box", type=float, default=0.5, help="training goals U[-box, box]^2")
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--checkpoints", type=int, nargs="+", default=[10, 40, 70])
    parser.add_argument("--meta-batch-size", type=int, default=20)
    parser.add_argument("--fast-batch-size", type=int, default=20)
    parser.add_argument("--runs", type=pathlib.Path, default=pathlib.Path("runs/curriculum"))
    parser.add_argument("--aggregate", action="store_true")
    parser.add_argument("--intervals", action="store_true", help="only the interval table, from --output's JSON")
    parser.add_argument("--output", type=pathlib.Path, default=RESULTS / "curriculum_navigation.json")
    parser.add_argument("--figure", type=pathlib.Path, default=pathlib.Path("docs/images/curriculum_navigation.png"))
    args = parse(parser)
    if args.intervals:
        interval_table(json.loads(args.output.read_text()))
        return
    if args.aggregate:
        aggregate(args)
    else:
        train(args)


if __name__ == "__main__":
    main()
