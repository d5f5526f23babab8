"""The outer step computes the same step as an earlier version of the code: both take one TRPO step from the same
float64 data (one Navigation2D iteration's episodes, 20 tasks x 20 episodes), and the relative difference of the
two updates is printed. Float64 makes the comparison exact up to rounding: in float32 the update is sensitive to
the order of summation at about 1e-4 (the conjugate gradient on a system damped by 1e-5 amplifies rounding), and
training amplifies that further (see docs/performance.md).

The earlier version is a checkout of this repository at a commit whose ``MAML`` still had the outer step as
methods (``_trpo_step``, before issue 18), e.g. ``git worktree add /tmp/before b8ad78f``:

    python benchmarks/outer_step_equivalence.py --before /tmp/before --inner-steps 1 2
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import pathlib
import sys

import torch as th

import sb3_meta
from sb3_meta.common.episodes import EpisodeBatch, collect_episodes
from sb3_meta.envs import make_task_vec_env, vec_task_env
from sb3_meta.maml.inner_loop import InnerStep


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


def compare(before: pathlib.Path, inner_steps: int, seed: int) -> tuple[float, int, int]:
    """:return: the relative difference of the two float64 updates, and the line-search steps of each"""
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
    model = Before("MlpPolicy", "sb3_meta/Navigation2D-v0", seed=seed, device="cpu", n_inner_steps=inner_steps)
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    steps, adapted = model.adapt_to_tasks(tasks, model.fast_batch_size, inner_steps)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, model.fast_batch_size, model.rng.generator)
    model.policy.double()
    post = _double(post)
    adapted = {k: v.double() for k, v in adapted.items()}
    steps = [InnerStep(_double(s.batch), s.advantages.double(), {k: v.double() for k, v in s.params.items()}) for s in steps]
    advantages = model.compute_advantages(post)
    theta = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
    new = model.outer_step(steps, adapted, post, advantages)
    old_stats = model._trpo_step(
        [old_maml.InnerStep(s.batch, s.advantages, s.params) for s in steps], adapted, post, advantages
    )
    old = model.policy.state_dict()
    old_update = th.cat([(old[k] - theta[k]).flatten() for k in theta])
    new_update = th.cat([(new.parameters[k] - theta[k]).flatten() for k in theta])
    difference = float((new_update - old_update).norm() / old_update.norm())
    return difference, int(old_stats["train/line_search_steps"]), int(new.stats["train/line_search_steps"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=pathlib.Path, required=True, help="checkout of the earlier code")
    parser.add_argument("--inner-steps", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"One TRPO step in float64 from the same data, this tree vs {args.before} (1 torch thread)")
    print(f"command: python {' '.join(sys.argv)}")
    for inner_steps in args.inner_steps:
        difference, old_steps, new_steps = compare(args.before, inner_steps, args.seed)
        print(
            f"inner steps {inner_steps}: relative difference of the updates {difference:.2e}; "
            f"line-search steps {old_steps} (before) and {new_steps} (now)"
        )


if __name__ == "__main__":
    main()
