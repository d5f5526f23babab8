"""How close a Navigation2D meta-iteration runs to this machine's matrix-multiplication speed: the matrix FLOPs of
one iteration (counted by torch's FlopCounterMode), the seconds per iteration, the rate they give per core, and
the rate of a lone ``torch.bmm`` of the hidden layer's shape (20 tasks x N samples x 100 x 100) for comparison.
It tells whether the outer step is bound by arithmetic (rates close) or by memory and element-wise work.

    python benchmarks/outer_step_flops.py --iterations 10 --threads 2
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import torch as th
from bench_utils import command_line, machine_line, median_range, print_table
from speed_iteration import measure
from torch.utils.flop_counter import FlopCounterMode

import sb3_meta


def bmm_rates(threads: int, samples: int, repeats: int = 30) -> list[float]:
    """:return: GFLOP/s per core of ``repeats`` timed [20, samples, 100] x [20, 100, 100] products."""
    left, right = th.randn(20, samples, 100), th.randn(20, 100, 100)
    flops = 2 * 20 * samples * 100 * 100
    for _ in range(3):
        th.bmm(left, right)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        th.bmm(left, right)
        rates.append(flops / (time.perf_counter() - start) / 1e9 / threads)
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=pathlib.Path, default=None, help="JSON file (default: results/)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    model = sb3_meta.MAML("MlpPolicy", "sb3_meta/Navigation2D-v0", seed=args.seed, device="cpu")
    model.learn(total_timesteps=1, reset_num_timesteps=False)  # warm-up
    with FlopCounterMode(display=False) as counter:
        model.learn(total_timesteps=1, reset_num_timesteps=False)
    gflop = counter.get_total_flops() / 1e9
    phases = measure(first_order=False, sampler="uniform", iterations=args.iterations, warmup=1, seed=args.seed)
    seconds, trpo = phases["total"], phases["trpo_step"]
    rates = [gflop / s / args.threads for s in seconds]
    bmm_small, bmm_large = bmm_rates(args.threads, 256), bmm_rates(args.threads, 2000)
    print(f"Matrix FLOPs of a MAML-TRPO meta-iteration on sb3_meta/Navigation2D-v0: median (min-max) of {args.iterations}")
    print(machine_line())
    print(command_line())
    print_table(
        ["quantity", "value"],
        [
            ["matrix GFLOP per iteration (FlopCounterMode)", f"{gflop:.1f}"],
            ["seconds per iteration", median_range(seconds)],
            ["TRPO step, seconds", median_range(trpo)],
            ["iteration's matrix GFLOP/s per core", median_range(rates, "{:.1f}")],
            ["lone bmm [20, 256, 100] x [20, 100, 100], GFLOP/s per core", median_range(bmm_small, "{:.1f}")],
            ["lone bmm [20, 2000, 100] x [20, 100, 100], GFLOP/s per core", median_range(bmm_large, "{:.1f}")],
        ],
    )
    output = args.output or pathlib.Path(__file__).parent / "results" / f"outer_step_flops_{args.threads}.json"
    output.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": machine_line(), "command": command_line(), "gflop_per_iteration": gflop, "seconds": seconds}
    payload.update(trpo_step_seconds=trpo, gflops_per_core=rates, bmm_256_gflops=bmm_small, bmm_2000_gflops=bmm_large)
    output.write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
