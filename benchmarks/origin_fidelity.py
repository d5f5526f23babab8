"""Adaptation at the origin (the start state) on the paper's 81-goal grid, per seed, after N meta-iterations.

Trains one MAML-TRPO model per seed with the reference hyperparameters (uniform sampler), or loads saved
models, then evaluates it as ``sb3-meta evaluate`` does (``task_grid(-2, 2, 0.5)``, one inner step on 20
episodes, 20 fresh episodes, evaluation seed 0) and prints the origin's pre/post-adaptation returns and the
in-box means without the origin. One grid evaluation gives one draw at the origin, and that draw is noisy
(an inner step on 20 episodes, half of which may end at step 2), so the grid is also evaluated with the
evaluation seeds ``0 .. --eval-seeds - 1``: the mean and min-max of the origin's post-adaptation return over
those evaluations show what one evaluation can give.

    python benchmarks/origin_fidelity.py --seeds 1 2 3 --iterations 100 --threads 1
    python benchmarks/origin_fidelity.py --models run1/model.zip run2/model.zip   # evaluate saved models
"""

from __future__ import annotations

import pathlib
import statistics
import time

import numpy as np
from bench_utils import command_line, machine_line, make_parser, navigation_maml, parse, print_table, run_iterations

import sb3_meta

ENV_ID = "sb3_meta/Navigation2D-v0"


def origin_figures(model: sb3_meta.MAML, eval_seeds: int) -> dict[str, float]:
    """:return: the origin and in-box figures at evaluation seed 0, and the origin's over ``eval_seeds`` seeds."""
    grid = sb3_meta.task_grid(-2, 2, 0.5)
    origin = np.all(grid == 0.0, axis=1)
    evaluations = [
        sb3_meta.evaluate_adaptation(model, ENV_ID, grid, n_episodes=20, n_steps=1, seed=seed) for seed in range(eval_seeds)
    ]
    results = evaluations[0]
    in_box = results.in_distribution & ~origin
    draws_pre = np.array([r.pre_mean[origin][0] for r in evaluations])
    draws_post = np.array([r.post_mean[origin][0] for r in evaluations])
    return {
        "origin_pre": float(results.pre_mean[origin][0]),
        "origin_post": float(results.post_mean[origin][0]),
        "in_box_pre": float(results.pre_mean[in_box].mean()),
        "in_box_post": float(results.post_mean[in_box].mean()),
        "draws_pre": float(draws_pre.mean()),
        "draws_post": float(draws_post.mean()),
        "draws_post_min": float(draws_post.min()),
        "draws_post_max": float(draws_post.max()),
    }


def main() -> None:
    parser = make_parser(__doc__, threads=1)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--models", type=pathlib.Path, nargs="*", default=None, help="evaluate these saved models instead")
    parser.add_argument("--eval-seeds", type=int, default=20, help="grid evaluations (seeds 0, 1, ...) for the spread")
    parser.add_argument("--save-dir", type=pathlib.Path, default=None, help="save the trained models here")
    args = parse(parser)

    rows, records = [], []
    labels = [str(p) for p in args.models] if args.models else [f"seed {s}" for s in args.seeds]
    for index, label in enumerate(labels):
        start = time.perf_counter()
        if args.models:
            model = sb3_meta.MAML.load(args.models[index], env=ENV_ID, device="cpu")
        else:
            model = navigation_maml(args.seeds[index])
            run_iterations(model, args.iterations)
            if args.save_dir is not None:
                model.save(args.save_dir / f"origin_seed{args.seeds[index]}.zip")
        figures = origin_figures(model, args.eval_seeds)
        records.append(figures)
        rows.append(
            [
                label,
                f"{figures['origin_pre']:.1f}",
                f"{figures['origin_post']:.1f}",
                f"{figures['draws_pre']:.1f}",
                f"{figures['draws_post']:.1f} ({figures['draws_post_min']:.1f} to {figures['draws_post_max']:.1f})",
                f"{figures['in_box_pre']:.1f}",
                f"{figures['in_box_post']:.1f}",
            ]
        )
        seconds = time.perf_counter() - start
        print(f"{label}: origin pre {figures['origin_pre']:.1f} post {figures['origin_post']:.1f} ({seconds:.0f} s)")

    if len(records) > 1:
        summary = ["median (min-max)"]
        for key in ("origin_pre", "origin_post", "draws_pre", "draws_post", "in_box_pre", "in_box_post"):
            values = [r[key] for r in records]
            summary.append(f"{statistics.median(values):.1f} ({min(values):.1f} to {max(values):.1f})")
        rows.append(summary)
    print()
    source = "saved models" if args.models else f"{args.iterations} iterations, uniform sampler"
    print(f"MAML-TRPO on {ENV_ID} ({source}); grid task_grid(-2, 2, 0.5), 1 inner step, 20 episodes, eval seed 0")
    print(machine_line())
    print(command_line())
    print_table(
        [
            "model",
            "origin pre",
            "origin post",
            f"origin pre, eval seeds 0-{args.eval_seeds - 1}",
            f"origin post, eval seeds 0-{args.eval_seeds - 1} (min to max)",
            "in-box pre w/o origin",
            "in-box post w/o origin",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
