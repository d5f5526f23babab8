"""Learning benchmark: MAML-TRPO on Navigation2D with the reference hyperparameters.

Trains one model per seed for ``--iterations`` meta-iterations (20 tasks x 20 episodes x 100 steps), then
evaluates the final policy on fresh tasks from the training distribution (one inner step on 20 episodes, then
20 fresh episodes) and prints pre/post-adaptation returns per seed and their mean and spread.

    python benchmarks/learning_navigation.py --seeds 0 1 2 --iterations 100 [--sampler meta-adr]
"""

from __future__ import annotations

import json
import pathlib
import statistics
import time

import numpy as np
from bench_utils import RESULTS, command_line, machine_line, make_parser, navigation_maml, parse, print_table, run_iterations

import sb3_meta


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--sampler", choices=["uniform", "meta-adr"], default="uniform")
    parser.add_argument("--sampler-kwargs", type=json.loads, default={}, help="JSON object of sampler kwargs")
    parser.add_argument("--eval-tasks", type=int, default=40)
    parser.add_argument("--output", type=pathlib.Path, default=None)
    args = parse(parser)
    args.output = args.output or RESULTS / f"learning_navigation_{args.sampler}.json"

    eval_tasks = np.random.default_rng(12345).uniform(-0.5, 0.5, size=(args.eval_tasks, 2))
    rows, records = [], []
    for seed in args.seeds:
        sampler = (sb3_meta.MetaADR if args.sampler == "meta-adr" else sb3_meta.Uniform)(**args.sampler_kwargs)
        model = navigation_maml(seed, sampler=sampler)
        start = time.perf_counter()
        run_iterations(model, args.iterations)
        seconds = time.perf_counter() - start
        results = sb3_meta.evaluate_adaptation(
            model, "sb3_meta/Navigation2D-v0", eval_tasks, n_episodes=20, n_steps=1, seed=1000 + seed
        )
        pre, post = float(results.pre_mean.mean()), float(results.post_mean.mean())
        records.append(
            {"seed": seed, "pre": pre, "post": post, "gain": post - pre, "seconds_per_iteration": seconds / args.iterations}
        )
        rows.append([str(seed), f"{pre:.2f}", f"{post:.2f}", f"{post - pre:.2f}", f"{seconds / args.iterations:.2f}"])
        print(f"seed {seed}: pre {pre:.2f} post {post:.2f} ({seconds:.0f} s)", flush=True)

    summary = ["mean +- std"]
    for key in ("pre", "post", "gain", "seconds_per_iteration"):
        values = [r[key] for r in records]
        spread = statistics.stdev(values) if len(values) > 1 else 0.0
        summary.append(f"{statistics.mean(values):.2f} +- {spread:.2f}")
    rows.append(summary)
    print()
    print(
        f"MAML-TRPO ({args.sampler} sampler {args.sampler_kwargs}) on sb3_meta/Navigation2D-v0, {args.iterations} iterations, "
        f"{args.eval_tasks} fresh tasks U[-0.5, 0.5]^2"
    )
    print(machine_line())
    print(command_line())
    print_table(["seed", "pre-adaptation", "post-adaptation", "gain", "s / iteration"], rows)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps(
            {
                "sampler": args.sampler,
                "sampler_kwargs": args.sampler_kwargs,
                "iterations": args.iterations,
                "records": records,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
