"""Where a whole MAML-TRPO meta-iteration on Navigation2D spends torch's time: torch's profiler over ``--iterations``
iterations of the default configuration (second order) after ``--warmup`` ones, operators by self time per
iteration, and the share of the matrix products (``bmm``, ``baddbmm``, ``mm``, ``addmm``).

    python benchmarks/iteration_profile.py --threads 2

With ``--replay``, instead of the profile: one iteration's matrix-product calls are recorded with their operands,
then whole iterations alternate with those calls replayed back to back, all of them and the hidden-layer ones
alone (``outer_step_ops.py --replay`` does the same for one outer-step phase): the least time an iteration could
take if everything else were fused into its matrix products, with MKL's kernels. It holds one iteration's operands
(about 3 GB for the default configuration).
"""

from __future__ import annotations

import time

from bench_utils import command_line, machine_line, make_parser, navigation_maml, parse, print_table, run_iterations
from outer_step_ops import replay_rows
from torch.profiler import ProfilerActivity, profile

import sb3_meta

MATRIX_PRODUCTS = {"aten::bmm", "aten::baddbmm_", "aten::baddbmm", "aten::mm", "aten::addmm", "aten::matmul"}


def print_replay(model: sb3_meta.MAML, iterations: int, wide: int) -> None:
    """Print whole iterations' seconds against one iteration's matrix products replayed (``--replay``)."""
    rows = replay_rows(lambda: model.learn(1, reset_num_timesteps=False), "whole iteration", iterations, wide, 1.0, "{:.3f}")
    print("A MAML-TRPO meta-iteration on sb3_meta/Navigation2D-v0 against one iteration's matrix products alone,")
    print(f"replayed back to back on their own operands; seconds, median (min-max) of {iterations}, alternating")
    print(machine_line())
    print(command_line())
    print_table(["what runs", "calls", "s"], rows)


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument("--replay", action="store_true", help="time the matrix products alone (see above)")
    parser.add_argument("--wide", type=int, default=32, help="with --replay: the hidden-layer products' least width")
    args = parse(parser)
    model = navigation_maml()
    run_iterations(model, args.warmup)
    if args.replay:
        print_replay(model, args.iterations, args.wide)
        return
    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        start = time.perf_counter()
        run_iterations(model, args.iterations)
        wall = (time.perf_counter() - start) / args.iterations
    events = sorted(profiler.key_averages(), key=lambda event: event.self_cpu_time_total, reverse=True)
    # self times are in microseconds, summed over the profiled iterations
    per_iteration = {event.key: event.self_cpu_time_total / 1e6 / args.iterations for event in events}
    calls = {event.key: event.count / args.iterations for event in events}
    torch_total = sum(per_iteration.values())
    matrix = sum(seconds for name, seconds in per_iteration.items() if name in MATRIX_PRODUCTS)
    print(machine_line())
    print(command_line())
    print(
        f"per iteration, under the profiler: wall {wall:.3f} s, torch operators' self time {torch_total:.3f} s, of which "
        f"matrix products {matrix:.3f} s ({100 * matrix / torch_total:.0f}%)"
    )
    rows = [
        [name, f"{1e3 * seconds:.1f}", f"{100 * seconds / torch_total:.1f}", f"{calls[name]:.0f}"]
        for name, seconds in list(per_iteration.items())[: args.top]
    ]
    print_table(["operator", "ms per iteration", "% of torch's time", "calls per iteration"], rows)


if __name__ == "__main__":
    main()
