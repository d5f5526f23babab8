"""The cached passes the outer step reuses (the inner step's for ``S v``, the surrogate's for ``F u``) give the same
products as passes run afresh, and the sigmoid-based ``tanh`` equals torch's."""

import pytest
import torch as th

from sb3_meta.common.episodes import collect_episodes
from sb3_meta.maml.curvature import curvature_for
from sb3_meta.maml.inner_loop import InnerStep, repeat_over_tasks, take_inner_step
from sb3_meta.maml.mlp_curvature import mlp_inner_loss_hessian_product, mlp_nll_gradient, tanh
from sb3_meta.maml.outer_step import (
    PostAdaptationSurrogate,
    fisher_product,
    inner_jacobian_products,
)


@pytest.mark.parametrize("dtype, tolerance", [(th.float32, 3e-7), (th.float64, 1e-15)])
def test_tanh_equals_torch_tanh_with_and_without_a_graph(dtype, tolerance):
    z = th.cat([th.linspace(-30, 30, 2001, dtype=dtype), th.randn(1000, dtype=dtype, generator=th.Generator().manual_seed(0))])
    before = z.clone()
    with th.no_grad():
        th.testing.assert_close(tanh(z), th.tanh(z), rtol=0, atol=tolerance)
    th.testing.assert_close(z, before, rtol=0, atol=0)  # the in-place passes work on a copy, never on the input
    leaf = z.clone().requires_grad_(True)
    (gradient,) = th.autograd.grad(tanh(leaf).sum(), leaf)
    th.testing.assert_close(gradient, 1 - th.tanh(z) ** 2, rtol=0, atol=4 * tolerance)


def _iteration_data(model):
    """One small iteration's inner step (with and without its kept passes), adapted parameters and post episodes."""
    tasks = model.sampler.sample_tasks(3)
    params = repeat_over_tasks(model.policy.meta_parameters(), len(tasks))
    batch = collect_episodes(model.collection_env, model.policy_fn(None), tasks, 4, model.rng.generator)
    advantages = model.compute_advantages(batch)
    kept, adapted = take_inner_step(model.policy, params, batch, advantages, model.fast_lr, keep_curvature=True)
    plain, plain_adapted = take_inner_step(model.policy, params, batch, advantages, model.fast_lr)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, 4, model.rng.generator)
    return kept, plain, adapted, plain_adapted, post


def _tangent(params, seed):
    generator = th.Generator().manual_seed(seed)
    return {k: th.randn(v.shape, generator=generator, dtype=v.dtype) for k, v in params.items()}


def test_inner_step_keeps_its_passes_only_when_asked_and_they_give_the_same_hessian_product(model):
    kept, plain, adapted, plain_adapted, _ = _iteration_data(model)
    assert kept.caches is not None and plain.caches is None
    for name in adapted:
        th.testing.assert_close(adapted[name], plain_adapted[name], rtol=0, atol=0, msg=name)
    tangent = _tangent(kept.params, 1)
    reused = curvature_for(model.policy).inner_hessian_product(kept)(tangent)
    fresh = curvature_for(model.policy).inner_hessian_product(plain)(tangent)
    assert set(reused) == set(kept.params)
    for name in kept.params:
        assert reused[name].abs().max() > 0, name
        th.testing.assert_close(reused[name], fresh[name], rtol=1e-6, atol=1e-9, msg=name)


def test_fisher_product_from_the_surrogates_forward_pass_equals_a_fresh_one(model):
    _, _, adapted, _, post = _iteration_data(model)
    surrogate = PostAdaptationSurrogate(model.policy, adapted, post, model.compute_advantages(post))
    assert surrogate.caches is not None
    tangent = _tangent(adapted, 2)
    reused = fisher_product(model.policy, adapted, post, surrogate.caches)(tangent)
    fresh = fisher_product(model.policy, adapted, post)(tangent)
    for name in adapted:
        assert reused[name].abs().max() > 0, name
        th.testing.assert_close(reused[name], fresh[name], rtol=1e-6, atol=1e-9, msg=name)


def test_caches_that_do_not_fit_the_product_are_refused(model):
    kept, plain, *_ = _iteration_data(model)
    plan = model.policy.curvature_plan()
    samples = kept.loss_samples()
    caches_without_curvature = mlp_nll_gradient(plan, "log_std", plain.params, *samples)[2]
    with pytest.raises(ValueError, match="keep_curvature=True"):
        mlp_inner_loss_hessian_product(plan, "log_std", plain.params, *samples, caches=caches_without_curvature)
    doubled = [th.cat([tensor, tensor], dim=1) for tensor in samples]
    with pytest.raises(ValueError, match="caches do not cover"):
        mlp_inner_loss_hessian_product(plan, "log_std", plain.params, *doubled, caches=kept.caches)


def test_inner_update_without_a_graph_is_the_cached_step_and_first_order_in_the_parameters(model):
    kept, plain, adapted, *_ = _iteration_data(model)
    params = {k: v.clone().requires_grad_(True) for k, v in plain.params.items()}
    updated = model.inner_update(params, plain.batch, plain.advantages, create_graph=False)
    for name in adapted:
        th.testing.assert_close(updated[name].detach(), adapted[name], rtol=0, atol=0, msg=name)
    # The gradient is a constant: d theta' / d theta is the identity, as with autograd's step without create_graph.
    gradients = th.autograd.grad(sum(v.sum() for v in updated.values()), list(params.values()))
    assert all(th.equal(g, th.ones_like(g)) for g in gradients)


def test_two_kept_inner_steps_give_the_same_jacobian_products_as_steps_without_their_passes(model):
    tasks = model.sampler.sample_tasks(3)
    params = repeat_over_tasks(model.policy.meta_parameters(), len(tasks))
    kept_steps = []
    for step in range(2):
        policy_fn = model.policy_fn(params if step > 0 else None)
        batch = collect_episodes(model.collection_env, policy_fn, tasks, 4, model.rng.generator)
        kept, params = take_inner_step(model.policy, params, batch, model.compute_advantages(batch), model.fast_lr, True)
        kept_steps.append(kept)
    plain_steps = [InnerStep(step.batch, step.advantages, step.params) for step in kept_steps]
    assert all(step.caches is not None for step in kept_steps) and all(step.caches is None for step in plain_steps)
    # the second step starts where the first ended: its passes are at other parameters than the first's
    assert not th.equal(kept_steps[0].params["log_std"], kept_steps[1].params["log_std"])
    tangent = _tangent(kept_steps[0].params, 3)
    kept_products = inner_jacobian_products(model.policy, kept_steps, model.fast_lr, first_order=False)
    plain_products = inner_jacobian_products(model.policy, plain_steps, model.fast_lr, first_order=False)
    for kept_product, plain_product in ((kept_products.jvp, plain_products.jvp), (kept_products.vjp, plain_products.vjp)):
        reused, fresh = kept_product(tangent), plain_product(tangent)
        for name in tangent:
            assert not th.equal(reused[name], tangent[name]), name
            th.testing.assert_close(reused[name], fresh[name], rtol=1e-6, atol=1e-9, msg=name)
