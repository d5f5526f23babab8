"""Speed benchmark: seconds per MAML-TRPO meta-iteration on Navigation2D, default configuration
(20 tasks x 20 episodes x 100 steps, 10 CG iterations + line search), with a phase breakdown; second order
(exact), first order, and second order with the Meta-ADR sampler (its overhead is the "curriculum" column plus
its share of sampling).

    python benchmarks/speed_iteration.py --iterations 20 --threads 2
"""

from __future__ import annotations

import json
import pathlib
import time

from bench_utils import RESULTS, command_line, machine_line, make_parser, median_range, navigation_maml, parse, print_table

import sb3_meta


def measure(first_order: bool, sampler: str, iterations: int, warmup: int, seed: int) -> dict[str, list[float]]:
    task_sampler = sb3_meta.MetaADR() if sampler == "meta-adr" else sb3_meta.Uniform()
    model = navigation_maml(seed, sampler=task_sampler, first_order=first_order)
    phases: dict[str, list[float]] = {
        name: []
        for name in ("sampling", "adaptation", "post_advantages", "sampling+adaptation", "curriculum", "trpo_step", "total")
    }
    for index in range(warmup + iterations):
        start = time.perf_counter()
        model.learn(total_timesteps=1, reset_num_timesteps=False)
        total = time.perf_counter() - start
        if index < warmup:
            continue
        timings = model.last_timings
        phases["sampling"].append(timings["sampling"])
        phases["adaptation"].append(timings["adaptation"])
        phases["post_advantages"].append(timings["post_advantages"])
        phases["sampling+adaptation"].append(timings["sampling"] + timings["adaptation"] + timings["post_advantages"])
        phases["curriculum"].append(timings["curriculum"])
        phases["trpo_step"].append(timings["trpo_step"])
        phases["total"].append(total)
    return phases


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument(
        "--configs",
        nargs="+",
        default=["second-order", "first-order", "second-order+meta-adr"],
        choices=["second-order", "first-order", "second-order+meta-adr", "first-order+meta-adr"],
    )
    parser.add_argument("--output", type=pathlib.Path, default=RESULTS / "speed_iteration.json")
    args = parse(parser)
    results = {}
    rows = []
    columns = ("sampling", "adaptation", "post_advantages", "sampling+adaptation", "curriculum", "trpo_step", "total")
    for name in args.configs:
        order, _, sampler = name.partition("+")
        phases = measure(order == "first-order", sampler or "uniform", args.iterations, args.warmup, args.seed)
        results[name] = phases
        rows.append([name, *(median_range(phases[k]) for k in columns)])
    print(f"MAML-TRPO meta-iteration on sb3_meta/Navigation2D-v0, seconds: median (min-max) of {args.iterations} iterations")
    print(machine_line())
    print(command_line())
    headers = [
        "config",
        "sampling",
        "inner adaptation",
        "post-adaptation advantages",
        "sampling+adaptation",
        "curriculum update",
        "TRPO step",
        "whole iteration",
    ]
    print_table(headers, rows)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
