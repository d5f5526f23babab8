"""What compiled code would gain on the 10x bar of issue 18: a prototype, not part of the package.

``fused_curvature/kernels.cpp`` computes ``S v`` and ``F u`` for a two-hidden-layer MLP mean, as
``sb3_meta.maml.mlp_curvature`` does, in one C++ call over all tasks and blocks: the hidden layers' products go
to BLAS (MKL's ``sgemm_`` inside torch) and every element-wise pass, narrow product and accumulation runs in loops
over a block while it is in cache, tasks split over torch's threads. This script builds it with torch's C++
extension builder (a C++ compiler and ``pip install ninja`` needed; about 40 s the first time), checks that its
products equal the package's, then alternates, in one process, the package's products with the prototype's
patched in: one ``H v``, and whole meta-iterations. ``--compile`` adds the package's ``H v`` under
``torch.compile`` (inductor's C++ code for the element-wise work, the same matrix products; about 50 s to compile):
one ``H v`` only, since each iteration's product closes over new tensors and would compile again.

    python benchmarks/fused_curvature_prototype.py --threads 2 --rounds 8 [--compile]
"""

from __future__ import annotations

import contextlib
import pathlib
import statistics
import time
from collections.abc import Callable, Iterator

import torch as th
from bench_utils import command_line, machine_line, make_parser, median_range, navigation_maml, parse, print_table

import sb3_meta
import sb3_meta.maml.outer_step as outer_step
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.common.type_aliases import Params
from sb3_meta.maml import mlp_curvature

SOURCE = pathlib.Path(__file__).resolve().parent / "fused_curvature" / "kernels.cpp"


def build():
    from torch.utils.cpp_extension import load

    flags = (
        ["-O3", "-fopenmp", "-mavx2", "-mfma"] if th.backends.cpu.get_cpu_capability() != "DEFAULT" else ["-O3", "-fopenmp"]
    )
    return load("sb3_meta_fused_curvature_prototype", [str(SOURCE)], extra_cflags=flags, extra_ldflags=["-fopenmp"])


def _augmented(tangent: Params, layer: mlp_curvature.LinearNames) -> th.Tensor:
    return mlp_curvature._augmented(tangent[layer.weight], tangent[layer.bias]).contiguous()


def _named(layers: list[mlp_curvature.LinearNames], grads: list[th.Tensor]) -> Params:
    out: Params = {}
    for layer, both in zip(layers, grads):
        out[layer.weight], out[layer.bias] = both[..., :-1], both[..., -1]
    return out


def _layer_blocks(caches: list[mlp_curvature.MLPCache]) -> list[list[th.Tensor]]:
    inputs = [[c.layer_inputs[k].contiguous() for c in caches] for k in range(3)]
    return inputs + [[c.d1[k].contiguous() for c in caches] for k in range(2)]


def fused_products(kernels) -> tuple[Callable, Callable]:
    """:return: drop-in replacements of ``mlp_inner_loss_hessian_product`` and ``mlp_fisher_product``"""

    @th.no_grad()
    def inner_loss_hessian_product(plan, log_std_name, params, observations, actions, weights, caches=None):
        if caches is None:
            caches = mlp_curvature.mlp_nll_gradient(
                plan, log_std_name, params, observations, actions, weights, keep_curvature=True
            )[2]
        assert len(plan.layers) == 3, "the prototype handles two hidden layers"
        folded = observations.shape[-1] + 1 <= mlp_curvature.MAX_FOLDED_INPUTS
        inv_var = th.exp(-2 * params[log_std_name]).unsqueeze(1)
        blocks = mlp_curvature._cached_blocks(caches, actions, weights)
        x, h0, h1, d10, d11 = _layer_blocks(caches)
        qd20, qd21 = ([c.q_d2[k].contiguous() for c in caches] for k in range(2))
        g1, g2 = ([c.g[k].contiguous() for c in caches] for k in (1, 2))
        diffs = [(c.output - a).contiguous() for c, a, _ in blocks]
        w_inv_vars = [(w.unsqueeze(-1) * inv_var).contiguous() for _, _, w in blocks]
        w1, w2 = (caches[0].weights[k].detach().contiguous() for k in (1, 2))
        moments = sum(c.first_layer_moments() for c in caches) if folded else None

        @th.no_grad()
        def product(tangent: Params) -> Params:
            *grads, log_std = kernels.inner_loss_hessian_product(
                x, h0, h1, d10, d11, qd20, qd21, g1, g2, diffs, w_inv_vars, w1, w2,
                *(_augmented(tangent, p) for p in plan.layers), tangent[log_std_name].contiguous(), folded,
            )  # fmt: skip
            out = _named(plan.layers, grads)
            out[log_std_name] = log_std
            if folded:
                mlp_curvature.fold_first_layer(moments, plan, tangent, out)
            return out

        return product

    @th.no_grad()
    def fisher_product(plan, log_std_name, params, observations, step_weights, caches=None):
        if caches is None:
            caches = [mlp_curvature.MLPCache(plan, params, b) for b in observations.split(mlp_curvature.BLOCK_SIZE, dim=1)]
        inv_var = th.exp(-2 * params[log_std_name]).unsqueeze(1)
        blocks = _layer_blocks(caches)
        mean_weights = [
            (w.unsqueeze(-1) * inv_var).contiguous() for _, w in mlp_curvature._cached_blocks(caches, step_weights)
        ]
        log_std_weights = 2 * step_weights.sum(dim=1, keepdim=True)
        w1, w2 = (caches[0].weights[k].detach().contiguous() for k in (1, 2))

        @th.no_grad()
        def product(tangent: Params) -> Params:
            grads = kernels.fisher_product(*blocks, mean_weights, w1, w2, *(_augmented(tangent, p) for p in plan.layers))
            out = _named(plan.layers, grads)
            out[log_std_name] = log_std_weights * tangent[log_std_name]
            return out

        return product

    return inner_loss_hessian_product, fisher_product


@contextlib.contextmanager
def patched(products: tuple[Callable, Callable] | None) -> Iterator[None]:
    """Use the prototype's products in the outer step (``None``: the package's own)."""
    saved = outer_step.mlp_inner_loss_hessian_product, outer_step.mlp_fisher_product
    if products is not None:
        outer_step.mlp_inner_loss_hessian_product, outer_step.mlp_fisher_product = products
    try:
        yield
    finally:
        outer_step.mlp_inner_loss_hessian_product, outer_step.mlp_fisher_product = saved


def hessian_vector_product(model: sb3_meta.MAML) -> Callable[[], Callable[[th.Tensor], th.Tensor]]:
    """:return: a builder of one iteration's ``v -> H v`` (from the outer step's products as patched when called)"""
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    inner, adapted = model.adapt_to_tasks(tasks, model.fast_batch_size, model.n_inner_steps)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, model.fast_batch_size, model.rng.generator)

    def build() -> Callable[[th.Tensor], th.Tensor]:
        jacobians = outer_step.inner_jacobian_products(model.policy, inner, model.fast_lr, model.first_order)
        fisher = outer_step.fisher_product(model.policy, adapted, post)
        return outer_step.meta_hessian_vector_product(jacobians, fisher, adapted, model.cg_damping)

    return build


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--rounds", type=int, default=8, help="alternations of the two versions")
    parser.add_argument("--compile", action="store_true", help="also time the package's H v under torch.compile")
    args = parse(parser)
    products = fused_products(build())
    model = navigation_maml(args.seed)
    model.learn(1)
    vector = th.randn(sum(p.numel() for p in model.policy.meta_parameters().values()), generator=th.Generator().manual_seed(0))
    build_product = hessian_vector_product(model)
    results: dict[str, list[th.Tensor]] = {}
    hv_ms: dict[str, list[float]] = {"package": [], "prototype": []}
    versions: list[tuple[str, Callable[[], Callable[[th.Tensor], th.Tensor]], tuple | None]] = [
        ("package", build_product, None),
        ("prototype", build_product, products),
    ]
    compile_s = None
    if args.compile:
        start = time.perf_counter()
        compiled = th.compile(build_product(), dynamic=False)
        compiled(vector)
        compile_s = time.perf_counter() - start
        versions.append(("package, torch.compile", lambda: compiled, None))
        hv_ms["package, torch.compile"] = []
    for _ in range(args.rounds):
        for name, build_version, patch in versions:
            with patched(patch):
                product = build_version()
                runs = []
                for _ in range(7):
                    start = time.perf_counter()
                    results[name] = product(vector)
                    runs.append(time.perf_counter() - start)
            hv_ms[name].append(1e3 * statistics.median(runs))
    difference = float((results["prototype"] - results["package"]).norm() / results["package"].norm())
    iteration_s: dict[str, list[float]] = {"package": [], "prototype": []}
    trpo_s: dict[str, list[float]] = {"package": [], "prototype": []}
    for _ in range(args.rounds):
        for name, patch in (("package", None), ("prototype", products)):
            with patched(patch):
                start = time.perf_counter()
                model.learn(1, reset_num_timesteps=False)
                iteration_s[name].append(time.perf_counter() - start)
                trpo_s[name].append(model.last_timings["trpo_step"])
    print("The package's curvature products against the fused C++ prototype's, alternating in one process, on")
    print(f"sb3_meta/Navigation2D-v0; median (min-max) over {args.rounds} rounds (one H v: the median of 7 per round)")
    print(machine_line())
    print(command_line())
    print(f"one H v, relative difference between the two (float32): {difference:.1e}")
    if compile_s is not None:
        package = results["package"]
        compiled_difference = float((results["package, torch.compile"] - package).norm() / package.norm())
        print(f"torch.compile: {compile_s:.0f} s to compile one H v; relative difference {compiled_difference:.1e}")
    rows = [
        [
            name,
            median_range(hv_ms[name], "{:.1f}"),
            median_range(trpo_s[name]) if name in trpo_s else "-",
            median_range(iteration_s[name]) if name in iteration_s else "-",
        ]
        for name in hv_ms
    ]
    print_table(["products", "one H v, ms", "TRPO step, s", "whole iteration, s"], rows)


if __name__ == "__main__":
    main()
