"""The outer step computes the same step as an earlier version of the code: both take one TRPO step from the same
float64 data (one Navigation2D iteration's episodes, 20 tasks x 20 episodes, per seed), and the relative
differences of their meta-gradients, of one Hessian-vector product and of the updates are printed, beside the
updates' difference when only the order of summation changes (this tree with half its block size). The gradient
and the products are equal to float64 rounding; the update goes through 10 conjugate-gradient iterations on a
system damped by 1e-5, which amplify rounding by a data-dependent factor, so its difference is to be read against
the summation-order column (float32 training amplifies it further: see docs/performance.md).

The earlier version is a checkout of this repository at a commit whose ``MAML`` still had the outer step as
methods (``_trpo_step``, before issue 18), e.g. ``git worktree add /tmp/before b8ad78f``:

    python benchmarks/outer_step_equivalence.py --before /tmp/before --inner-steps 1 2 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import pathlib
import sys

import torch as th
from bench_utils import print_table

import sb3_meta
from sb3_meta.common import mlp_curvature
from sb3_meta.common.episodes import EpisodeBatch, collect_episodes
from sb3_meta.common.policy_gradient import gaussian_log_prob, surrogate_loss
from sb3_meta.common.trpo import flatten_params
from sb3_meta.envs import make_task_vec_env, vec_task_env
from sb3_meta.maml.inner_loop import InnerStep
from sb3_meta.maml.outer_step import (
    PostAdaptationSurrogate,
    fisher_product,
    inner_jacobian_products,
    meta_hessian_vector_product,
)


def _load(name: str, path: pathlib.Path):
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _double(batch: EpisodeBatch) -> EpisodeBatch:
    fields = ("observations", "actions", "rewards", "next_observations", "masks")
    return dataclasses.replace(batch, **{f: getattr(batch, f).double() for f in fields})


def _relative(a: th.Tensor, b: th.Tensor) -> float:
    return float((a - b).norm() / b.norm())


def _update(parameters: dict[str, th.Tensor], theta: dict[str, th.Tensor]) -> th.Tensor:
    return th.cat([(parameters[k] - theta[k]).flatten() for k in theta])


def compare(before: pathlib.Path, inner_steps: int, seed: int) -> dict[str, float]:
    """
    :return: relative differences (this tree vs ``before``, float64, the same data) of the meta-gradients, of one
        Hessian-vector product, and of the updates; the updates' difference when only the order of summation
        changes (this tree with half the block size: the CG's amplification of rounding); line-search steps
    """
    # The earlier maml.py imports make_task_vec_env from where it lived then; its outer step does not use it.
    vec_task_env.make_task_vec_env = make_task_vec_env  # type: ignore[attr-defined]
    try:
        old_maml = _load("before_maml", before / "sb3_meta" / "maml" / "maml.py")
    finally:
        del vec_task_env.make_task_vec_env  # type: ignore[attr-defined]
    old_kernels = _load("before_mlp_curvature", before / "sb3_meta" / "common" / "mlp_curvature.py")
    old_maml.mlp_fisher_product = old_kernels.mlp_fisher_product
    old_maml.mlp_inner_loss_hessian_product = old_kernels.mlp_inner_loss_hessian_product

    class Before(sb3_meta.MAML):
        """Today's MAML with the earlier outer step's methods."""

    for name in ("_trpo_step", "_inner_hessian_product", "_fisher_product", "_inner_jacobian_products"):
        setattr(Before, name, getattr(old_maml.MAML, name))
    Before._make_hessian_vector_product = old_maml.MAML._make_hessian_vector_product
    Before._adapt_on = old_maml.MAML._adapt_on
    Before.inner_update = old_maml.MAML.inner_update  # autograd's inner step, as the line search took it then
    model = Before("MlpPolicy", "sb3_meta/Navigation2D-v0", seed=seed, device="cpu", n_inner_steps=inner_steps)
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    steps, adapted = model.adapt_to_tasks(tasks, model.fast_batch_size, inner_steps)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, model.fast_batch_size, model.rng.generator)
    policy = model.policy.double()
    post = _double(post)
    adapted = {k: v.double() for k, v in adapted.items()}
    steps = [InnerStep(_double(s.batch), s.advantages.double(), {k: v.double() for k, v in s.params.items()}) for s in steps]
    advantages = model.compute_advantages(post)
    theta = {k: v.detach().clone() for k, v in policy.state_dict().items()}
    vector = th.randn(sum(v.numel() for v in theta.values()), generator=th.Generator().manual_seed(seed), dtype=th.float64)

    new = model.outer_step(steps, adapted, post, advantages)
    surrogate = PostAdaptationSurrogate(policy, adapted, post, advantages)
    jacobians = inner_jacobian_products(policy, steps, model.fast_lr, first_order=False)
    new_gradient = flatten_params([jacobians.vjp(surrogate.gradient)[k].sum(dim=0) for k in theta])
    fisher = fisher_product(policy, adapted, post, surrogate.caches)
    new_product = meta_hessian_vector_product(jacobians, fisher, adapted, model.cg_damping)(vector)
    block_size = mlp_curvature.BLOCK_SIZE
    mlp_curvature.BLOCK_SIZE = block_size // 2
    try:
        reordered = model.outer_step(steps, adapted, post, advantages)
    finally:
        mlp_curvature.BLOCK_SIZE = block_size

    # The earlier step with the earlier kernels' plan too (their activation functions have another signature).
    policy.curvature_plan = lambda: old_kernels.mlp_plan(policy.mean_net, "mean_net")
    old_steps = [old_maml.InnerStep(s.batch, s.advantages, s.params) for s in steps]
    leaves = {k: v.detach().requires_grad_(True) for k, v in adapted.items()}
    mean, log_std = policy.distribution_params(leaves, post.observations, batched=True)
    log_probs = gaussian_log_prob(mean, log_std, post.actions)
    loss = surrogate_loss(log_probs, log_probs.detach(), advantages, post.masks).mean()
    old_jacobians = model._inner_jacobian_products(old_steps)
    old_meta_gradient = old_jacobians[1](dict(zip(leaves, th.autograd.grad(loss, list(leaves.values())))))
    old_gradient = flatten_params([old_meta_gradient[k].sum(dim=0) for k in theta])
    old_product = model._make_hessian_vector_product(old_steps, adapted, post, old_jacobians)(vector)
    old_stats = model._trpo_step(old_steps, adapted, post, advantages)
    old_update = _update(policy.state_dict(), theta)
    new_update = _update(new.parameters, theta)
    return {
        "meta-gradient": _relative(new_gradient, old_gradient),
        "H v": _relative(new_product, old_product),
        "update": _relative(new_update, old_update),
        "update, summation order only": _relative(_update(reordered.parameters, theta), new_update),
        "line-search steps (before)": old_stats["train/line_search_steps"],
        "line-search steps (now)": new.stats["train/line_search_steps"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=pathlib.Path, required=True, help="checkout of the earlier code")
    parser.add_argument("--inner-steps", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"One TRPO step in float64 from the same data, this tree vs {args.before} (1 torch thread)")
    print(f"command: python {' '.join(sys.argv)}")
    rows = []
    for inner_steps in args.inner_steps:
        for seed in args.seeds:
            result = compare(args.before, inner_steps, seed)
            rows.append([str(inner_steps), str(seed), *(f"{value:.2e}" for value in list(result.values())[:4])])
            rows[-1].append(f"{int(result['line-search steps (before)'])} / {int(result['line-search steps (now)'])}")
    headers = ["inner steps", "seed", "meta-gradient", "H v", "update", "update, summation order only"]
    print_table([*headers, "line-search steps before / now"], rows)


if __name__ == "__main__":
    main()
