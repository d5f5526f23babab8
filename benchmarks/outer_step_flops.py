"""How close a Navigation2D meta-iteration runs to this machine's matrix-multiplication speed: the matrix FLOPs of
one iteration (counted by torch's FlopCounterMode), the seconds per iteration, the rate they give per core, and
the rate of a lone ``torch.bmm`` of the hidden layer's shape (20 tasks x N samples x H x H, H the policy's hidden
width) for comparison, once on operands that stay in cache and once on operands cycled through more memory than
the last-level cache holds, as the TRPO step's cached activations are (about 10 MB per tensor). It tells
whether the outer step is bound by arithmetic, by memory traffic, or by other work.

    python benchmarks/outer_step_flops.py --iterations 10 --threads 2
"""

from __future__ import annotations

import json
import pathlib
import time
from collections.abc import Callable

import torch as th
from bench_utils import (
    command_line,
    flop_counter,
    machine_line,
    make_parser,
    median_range,
    navigation_maml,
    parse,
    print_table,
)
from speed_iteration import measure

import sb3_meta
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.maml.curvature import curvature_for
from sb3_meta.maml.inner_loop import repeat_over_tasks
from sb3_meta.maml.outer_step import (
    PostAdaptationSurrogate,
    fisher_product,
    inner_jacobian_products,
    meta_hessian_vector_product,
)
from sb3_meta.maml.trpo import flatten_params


def bmm_rates(threads: int, samples: int, hidden: int, cold: bool, repeats: int = 30) -> list[float]:
    """
    :param cold: cycle through left operands totalling 256 MB, so that each product reads its operand from memory
    :return: GFLOP/s per core of ``repeats`` timed [20, samples, hidden] x [20, hidden, hidden] products
    """
    n_left = max(1, (256 << 20) // (20 * samples * hidden * 4)) if cold else 1
    lefts, right = [th.randn(20, samples, hidden) for _ in range(n_left)], th.randn(20, hidden, hidden)
    flops = 2 * 20 * samples * hidden * hidden
    for left in lefts[:3]:
        th.bmm(left, right)
    rates = []
    for index in range(repeats):
        left = lefts[(index + 3) % n_left]
        start = time.perf_counter()
        th.bmm(left, right)
        rates.append(flops / (time.perf_counter() - start) / 1e9 / threads)
    return rates


def outer_step_phases(model: sb3_meta.MAML) -> dict[str, tuple[Callable[[], object], int | None]]:
    """
    The outer step's phases on one iteration's data (sampled here): the surrogate's gradient and the
    meta-gradient's ``J^T`` product, one Hessian-vector product of CG (``J v``, ``F u``, ``J^T w``; CG takes
    ``cg_max_steps`` of them), and one line-search evaluation (the inner step taken again, the surrogate and KL on
    the post-adaptation episodes).

    :return: phase name -> (a function running it once, its calls per iteration; ``None``: 1-2, the line search's)
    """
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    inner, adapted = model.adapt_to_tasks(tasks, model.fast_batch_size, model.n_inner_steps)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, model.fast_batch_size, model.rng.generator)
    advantages = model.compute_advantages(post)
    policy = model.policy
    jacobians = inner_jacobian_products(policy, inner, model.fast_lr, model.first_order)
    fisher = fisher_product(policy, adapted, post)
    product = meta_hessian_vector_product(jacobians, fisher, adapted, model.cg_damping)
    surrogate = PostAdaptationSurrogate(policy, adapted, post, advantages)
    readapt = curvature_for(policy).readaptation(inner, model.fast_lr)
    theta = policy.meta_parameters()
    vector = th.randn(sum(p.numel() for p in theta.values()), generator=th.Generator().manual_seed(0))
    tangent = {k: v.detach().expand_as(adapted[k]).contiguous() for k, v in theta.items()}
    candidate = repeat_over_tasks(theta, post.n_tasks)
    return {
        "surrogate gradient at the adapted parameters": (
            lambda: PostAdaptationSurrogate(policy, adapted, post, advantages),
            1,
        ),
        "meta-gradient J^T g": (lambda: flatten_params(list(jacobians.vjp(surrogate.gradient).values()), 1), 1),
        "CG: J v (one S product)": (lambda: jacobians.jvp(tangent), model.cg_max_steps),
        "CG: F u": (lambda: fisher(tangent), model.cg_max_steps),
        "CG: whole H v (J v, F u, J^T w)": (lambda: product(vector), model.cg_max_steps),
        "line search: one evaluation": (lambda: surrogate.loss_and_kl(readapt(candidate)), None),
    }


def phase_costs(model: sb3_meta.MAML, repeats: int = 5) -> list[list[str]]:
    """
    The phases of :func:`outer_step_phases`, each counted (matrix FLOPs) and timed alone.

    :return: table rows: phase, GFLOP, milliseconds (median of ``repeats``), GFLOP/s per core, calls per iteration
    """
    phases = outer_step_phases(model)
    threads = th.get_num_threads()
    rows = []
    for name, (function, calls) in phases.items():
        with flop_counter() as counter:
            function()
        seconds = []
        for _ in range(repeats):
            start = time.perf_counter()
            function()
            seconds.append(time.perf_counter() - start)
        gflop = counter.get_total_flops() / 1e9
        rate = [gflop / s / threads for s in seconds]
        rows.append(
            [
                name,
                f"{gflop:.2f}",
                median_range([1e3 * s for s in seconds], "{:.1f}"),
                median_range(rate, "{:.1f}"),
                "-" if calls is None else str(calls),
            ]
        )
    return rows


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--output", type=pathlib.Path, default=None, help="JSON file (default: results/)")
    args = parse(parser)
    model = navigation_maml(args.seed)
    model.learn(total_timesteps=1, reset_num_timesteps=False)  # warm-up
    with flop_counter() as counter:
        model.learn(total_timesteps=1, reset_num_timesteps=False)
    gflop = counter.get_total_flops() / 1e9
    phases = measure(first_order=False, sampler="uniform", iterations=args.iterations, warmup=1, seed=args.seed)
    seconds, trpo = phases["total"], phases["trpo_step"]
    rates = [gflop / s / args.threads for s in seconds]
    hidden = int(model.policy.net_arch[0])
    phase_rows = phase_costs(model)
    bmm = {
        (samples, cold): bmm_rates(args.threads, samples, hidden, cold) for samples in (256, 2000) for cold in (False, True)
    }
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
            *(
                [
                    f"lone bmm [20, {samples}, {hidden}] x [20, {hidden}, {hidden}], "
                    f"{'operand from memory' if cold else 'in cache'}, GFLOP/s per core",
                    median_range(rates, "{:.1f}"),
                ]
                for (samples, cold), rates in bmm.items()
            ),
        ],
    )
    print("\nThe outer step's phases, each alone on one iteration's data (line search: 1-2 evaluations per iteration):")
    print_table(["phase", "GFLOP", "ms", "GFLOP/s per core", "calls per iteration"], phase_rows)
    output = args.output or pathlib.Path(__file__).parent / "results" / f"outer_step_flops_{args.threads}.json"
    output.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": machine_line(), "command": command_line(), "gflop_per_iteration": gflop, "seconds": seconds}
    payload.update(trpo_step_seconds=trpo, gflops_per_core=rates, hidden=hidden, phases=phase_rows)
    payload.update({f"bmm_{samples}_{'memory' if cold else 'cache'}_gflops": v for (samples, cold), v in bmm.items()})
    output.write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
