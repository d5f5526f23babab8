"""The maths against hand-computed values and independent references."""

import dataclasses
import math

import numpy as np
import pytest
import torch as th
from torch.distributions import Normal, kl_divergence

from sb3_meta.common.baselines import (
    baseline_features,
    fit_linear_baseline,
    least_squares,
    linear_baseline_values,
    ridge_fit,
    solve_normal_equations,
)
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.common.policy_gradient import episode_mean, gaussian_kl, gaussian_log_prob, reinforce_loss, surrogate_loss
from sb3_meta.common.returns import discounted_returns, generalized_advantages, normalize_advantages
from sb3_meta.maml.inner_loop import InnerStep, repeat_over_tasks, replay_inner_steps
from sb3_meta.maml.outer_step import fisher_product, inner_jacobian_products, meta_hessian_vector_product
from sb3_meta.maml.trpo import backtracking_line_search, flatten_params, unflatten_params


def test_discounted_returns_by_hand():
    rewards = th.tensor([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    masks = th.tensor([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0]])
    returns = discounted_returns(rewards, masks, gamma=0.5)
    th.testing.assert_close(returns, th.tensor([[2.75, 3.5, 3.0], [2.0, 2.0, 0.0]]))


def test_gae_by_hand_and_lambda_one_is_returns_minus_values():
    rewards = th.tensor([[1.0, 1.0]])
    values = th.tensor([[0.5, 0.2]])
    masks = th.ones(1, 2)
    th.testing.assert_close(generalized_advantages(rewards, values, masks, 0.9, 0.5), th.tensor([[1.04, 0.8]]))
    th.testing.assert_close(
        generalized_advantages(rewards, values, masks, 0.9, 1.0), discounted_returns(rewards, masks, 0.9) - values
    )


def test_normalize_advantages_per_task_ignores_padding():
    advantages = th.tensor([[[1.0, 2.0, 3.0, 50.0]], [[0.0, 0.0, 4.0, 4.0]]])
    masks = th.tensor([[[1.0, 1.0, 1.0, 0.0]], [[1.0, 1.0, 1.0, 1.0]]])
    out = normalize_advantages(advantages, masks, eps=0.0)
    th.testing.assert_close(out[0, 0], th.tensor([-1.0, 0.0, 1.0, 0.0]) / math.sqrt(2 / 3))
    th.testing.assert_close(out[1, 0], th.tensor([-1.0, -1.0, 1.0, 1.0]))


def test_normalize_advantages_weighs_episodes_equally():
    # Episode means 2 and 6 -> mean 4 (not 14/5 over steps); each episode's mean square of the centred values is 4.
    advantages = th.tensor([[[2.0, 2.0, 2.0, 2.0], [6.0, 9.0, 9.0, 9.0]]])
    masks = th.tensor([[[1.0, 1.0, 1.0, 1.0], [1.0, 0.0, 0.0, 0.0]]])
    out = normalize_advantages(advantages, masks, eps=0.0)
    th.testing.assert_close(out, th.tensor([[[-1.0, -1.0, -1.0, -1.0], [1.0, 0.0, 0.0, 0.0]]]))


def test_baseline_features_by_hand():
    observations = th.tensor([[[[1.0, 2.0], [3.0, 4.0]]]])
    masks = th.tensor([[[1.0, 0.0]]])
    features = baseline_features(observations, masks)
    th.testing.assert_close(features[0, 0, 0], th.tensor([1.0, 2.0, 1.0, 4.0, 0.0, 0.0, 0.0, 1.0]))
    th.testing.assert_close(features[0, 0, 1], th.zeros(8))
    features = baseline_features(observations, th.ones(1, 1, 2))
    th.testing.assert_close(features[0, 0, 1], th.tensor([3.0, 4.0, 9.0, 16.0, 0.01, 1e-4, 1e-6, 1.0]))


def test_linear_baseline_fit_recovers_linear_targets_per_batch():
    generator = th.Generator().manual_seed(0)
    features = th.randn(2, 5, 10, 4, generator=generator)
    weights = th.tensor([[1.0, -2.0, 0.5, 3.0], [0.0, 1.0, 1.0, -1.0]])
    targets = th.einsum("bneh,bh->bne", features, weights)
    masks = th.ones(2, 5, 10)
    masks[:, :, 8:] = 0
    targets_with_garbage = targets + 100.0 * (1 - masks)  # padded targets must not matter
    th.testing.assert_close(fit_linear_baseline(features, targets_with_garbage, masks), weights, atol=1e-4, rtol=1e-4)


def test_linear_baseline_fit_equals_the_padded_normal_equations_and_ignores_padding():
    generator = th.Generator().manual_seed(1)
    features = th.randn(3, 4, 10, 5, generator=generator)
    targets = th.randn(3, 4, 10, generator=generator)
    lengths = th.randint(2, 11, (3, 4), generator=generator)
    masks = (th.arange(10) < lengths.unsqueeze(-1)).float()
    x = (features * masks.unsqueeze(-1)).flatten(1, 2).double()
    y = (targets * masks).flatten(1, 2).double().unsqueeze(-1)
    expected = least_squares(x.transpose(1, 2) @ x + 1e-5 * th.eye(5, dtype=th.float64), x.transpose(1, 2) @ y)
    garbage = th.where(masks.unsqueeze(-1) > 0, features, th.full_like(features, float("nan")))
    fitted = fit_linear_baseline(garbage, targets, masks)
    th.testing.assert_close(fitted, expected.squeeze(-1).float(), rtol=1e-6, atol=1e-7)


def test_least_squares_does_not_depend_on_where_its_inputs_lie_in_memory():
    # torch's default CPU driver (gelsy) gives other bits at other offsets: a seeded run then depends on allocation.
    generator = th.Generator().manual_seed(0)
    x = th.randn(6, 500, 8, generator=generator, dtype=th.float64)
    a = x.transpose(1, 2) @ x + 1e-5 * th.eye(8, dtype=th.float64)
    b = x.transpose(1, 2) @ th.randn(6, 500, 1, generator=generator, dtype=th.float64)

    def at_offset(tensor, offset):
        buffer = th.empty(tensor.numel() + 16, dtype=tensor.dtype)
        view = buffer[offset : offset + tensor.numel()].view(tensor.shape)
        view.copy_(tensor)
        return view

    expected = least_squares(a, b)
    for offset in range(1, 16):
        assert th.equal(least_squares(at_offset(a, offset), at_offset(b, offset)), expected), offset
    th.testing.assert_close(expected, th.linalg.solve(a, b), rtol=1e-10, atol=0)


def test_normal_equations_by_cholesky_agree_with_gelsd_where_well_posed():
    generator = th.Generator().manual_seed(2)
    for n_features in (8, 38, 214):  # Navigation2D's, HalfCheetah's and Ant's feature counts
        x = th.randn(2000, n_features, generator=generator, dtype=th.float64)
        y = x @ th.randn(n_features, 1, generator=generator, dtype=th.float64) + th.randn(2000, 1, generator=generator)
        xtx, xty = x.T @ x, x.T @ y
        expected = least_squares((xtx + 1e-5 * th.eye(n_features, dtype=th.float64)).unsqueeze(0), xty.unsqueeze(0))[0]
        th.testing.assert_close(solve_normal_equations(xtx, xty), expected, rtol=1e-10, atol=1e-12)


def test_normal_equations_solved_by_hand():
    # (X^T X + 1e-5 I) w = X^T y with X^T X = [[2, 1], [1, 2]], X^T y = [3, 3]: w = 3 / (3 + 1e-5) * [1, 1].
    w = solve_normal_equations(th.tensor([[2.0, 1.0], [1.0, 2.0]], dtype=th.float64), th.tensor([[3.0], [3.0]]).double())
    th.testing.assert_close(w, th.full((2, 1), 3 / (3 + 1e-5), dtype=th.float64), rtol=1e-14, atol=0)


def test_the_regulariser_rises_tenfold_until_the_factorisation_succeeds():
    # X^T X = diag(1, -1e-3) is not positive definite until reg > 1e-3: 1e-5, 1e-4 and 1e-3 fail, 1e-2 succeeds.
    xtx, xty = th.diag(th.tensor([1.0, -1e-3], dtype=th.float64)), th.ones(2, 1, dtype=th.float64)
    th.testing.assert_close(solve_normal_equations(xtx, xty), 1 / th.tensor([[1.01], [1e-2 - 1e-3]], dtype=th.float64))
    # Out of tries (1e-5, 1e-4): the minimum-norm answer of the last system, diag(1 + 1e-4, -9e-4).
    th.testing.assert_close(
        solve_normal_equations(xtx, xty, n_tries=2), 1 / th.tensor([[1 + 1e-4], [1e-4 - 1e-3]], dtype=th.float64)
    )


def test_normal_equations_do_not_depend_on_where_their_inputs_lie_in_memory():
    generator = th.Generator().manual_seed(3)
    x = th.randn(500, 38, generator=generator, dtype=th.float64)
    xtx, xty = x.T @ x, x.T @ th.randn(500, 1, generator=generator, dtype=th.float64)

    def at_offset(tensor, offset):
        buffer = th.empty(tensor.numel() + 16, dtype=tensor.dtype)
        view = buffer[offset : offset + tensor.numel()].view(tensor.shape)
        view.copy_(tensor)
        return view

    expected = solve_normal_equations(xtx, xty)
    for offset in range(1, 16):
        assert th.equal(solve_normal_equations(at_offset(xtx, offset), at_offset(xty, offset)), expected), offset


def test_ridge_fit_folds_constant_columns_by_hand():
    # Columns c = (1, 2) on both rows and a zero column: X^T X = 2 c c^T (eigenvalue 10 along c), X^T y = 6 c, so
    # w = 6 c / (10 + 1e-5) and the zero column's coefficient is 0.
    x = th.tensor([[1.0, 0.0, 2.0], [1.0, 0.0, 2.0]], dtype=th.float64)
    w = ridge_fit(x, th.tensor([[3.0], [3.0]], dtype=th.float64))
    expected = th.tensor([[6.0], [0.0], [12.0]], dtype=th.float64) / (10 + 1e-5)
    th.testing.assert_close(w, expected, rtol=1e-14, atol=0)


def test_ridge_fit_equals_the_unfolded_normal_equations():
    # Zero columns, constant ones (as a Humanoid's body masses) and the bias: folding them changes no coefficient.
    generator = th.Generator().manual_seed(5)
    varying = th.randn(300, 6, generator=generator, dtype=th.float64)
    ones = th.ones(300, 1, dtype=th.float64)
    x = th.cat([varying[:, :3], 0 * ones, 2.5 * ones, varying[:, 3:], -0.5 * ones, ones], dim=1)
    y = x @ th.randn(10, 2, generator=generator, dtype=th.float64) + th.randn(300, 2, generator=generator)
    system = x.T @ x + 1e-5 * th.eye(10, dtype=th.float64)
    expected = least_squares(system.unsqueeze(0), (x.T @ y).unsqueeze(0))[0]
    fitted = ridge_fit(x, y)
    # The unfolded system has four collinear columns, which only 1e-5 separates: it is exact to about 1e-8.
    th.testing.assert_close(fitted, expected, rtol=1e-7, atol=1e-7)
    assert fitted[3].abs().max() == 0


def test_ridge_fit_folds_equal_columns_by_hand():
    # Two equal columns a = (1, 2) and y = (3, 6): X^T X = 5 [[1, 1], [1, 1]] (eigenvalue 10 along (1, 1)) and
    # X^T y = 15 (1, 1), so each coefficient is 15 / (10 + 1e-5); the penalty shares the sum out equally.
    x = th.tensor([[1.0, 1.0], [2.0, 2.0]], dtype=th.float64)
    w = ridge_fit(x, th.tensor([[3.0], [6.0]], dtype=th.float64))
    th.testing.assert_close(w, th.full((2, 1), 15 / (10 + 1e-5), dtype=th.float64), rtol=1e-14, atol=0)


def test_ridge_fit_with_equal_columns_equals_the_unfolded_normal_equations():
    # Three equal columns, a pair, and two columns with the same sum that differ (a coincidence must not merge them).
    generator = th.Generator().manual_seed(7)
    base = th.randn(200, 4, generator=generator, dtype=th.float64)
    swapped = base[:, 3].flip(0)  # the same sum as column 3, other entries
    x = th.stack([base[:, 0], base[:, 1], base[:, 0], base[:, 3], base[:, 2], base[:, 0], swapped, base[:, 1]], dim=1)
    y = base @ th.randn(4, 1, generator=generator, dtype=th.float64) + th.randn(200, 1, generator=generator)
    system = x.T @ x + 1e-5 * th.eye(8, dtype=th.float64)
    expected = least_squares(system.unsqueeze(0), (x.T @ y).unsqueeze(0))[0]
    fitted = ridge_fit(x, y)
    th.testing.assert_close(fitted, expected, rtol=1e-7, atol=1e-7)
    assert th.equal(fitted[0], fitted[2]) and th.equal(fitted[0], fitted[5]) and th.equal(fitted[1], fitted[7])
    assert not th.allclose(fitted[3], fitted[6])


def test_baseline_values_fold_constant_and_equal_observations_as_the_full_features():
    # Constant and equal observation columns, and a task whose episodes are one step long (every feature of time
    # constant): the values equal the fit on all the features.
    generator = th.Generator().manual_seed(8)
    observations = th.randn(3, 4, 10, 6, generator=generator)
    observations[..., 1] = observations[..., 4]
    observations[..., 3] = -2.0
    observations[..., 5] = observations[..., 4]
    rewards = th.randn(3, 4, 10, generator=generator)
    lengths = th.randint(3, 11, (3, 4), generator=generator)
    lengths[1] = 1
    masks = (th.arange(10) < lengths.unsqueeze(-1)).float()
    features = baseline_features(observations.double(), masks.double())
    returns = discounted_returns(rewards, masks, 0.9).double()
    expected = th.zeros_like(returns)
    for task in range(3):
        x, y = features[task][masks[task] != 0], returns[task][masks[task] != 0].unsqueeze(-1)
        system = x.T @ x + 1e-5 * th.eye(x.shape[-1], dtype=th.float64)
        coefficients = least_squares(system.unsqueeze(0), (x.T @ y).unsqueeze(0))[0]
        expected[task][masks[task] != 0] = (x @ coefficients).squeeze(-1)
    th.testing.assert_close(linear_baseline_values(observations, rewards, masks, 0.9), expected.float(), rtol=1e-4, atol=1e-4)


def test_linear_baseline_values_have_the_same_bits_on_one_and_two_threads():
    generator = th.Generator().manual_seed(6)
    observations = th.randn(5, 4, 30, 7, generator=generator)
    observations[..., 2] = 0.0
    observations[..., 5] = 3.0
    rewards = th.randn(5, 4, 30, generator=generator)
    masks = (th.arange(30) < th.randint(5, 31, (5, 4, 1), generator=generator)).float()
    before = th.get_num_threads()
    try:
        th.set_num_threads(1)
        one = linear_baseline_values(observations, rewards, masks, 0.99)
        th.set_num_threads(2)
        two = linear_baseline_values(observations, rewards, masks, 0.99)
    finally:
        th.set_num_threads(before)
    assert th.equal(one, two)


def test_linear_baseline_uses_lstsq_in_the_right_order():
    # A constant return per step is fitted exactly by the constant feature.
    observations = th.zeros(1, 3, 4, 2)
    rewards = th.zeros(1, 3, 4)
    rewards[..., -1] = 1.0
    masks = th.ones(1, 3, 4)
    values = linear_baseline_values(observations, rewards, masks, gamma=1.0)
    th.testing.assert_close(values, th.ones(1, 3, 4), atol=1e-4, rtol=0)


def test_baseline_values_equal_the_padded_fit_evaluated_on_real_steps():
    generator = th.Generator().manual_seed(4)
    observations = th.randn(3, 5, 12, 2, generator=generator)
    rewards = th.randn(3, 5, 12, generator=generator)
    lengths = th.randint(3, 13, (3, 5), generator=generator)
    masks = (th.arange(12) < lengths.unsqueeze(-1)).float()
    features = baseline_features(observations, masks)
    coeffs = fit_linear_baseline(features, discounted_returns(rewards, masks, 0.9), masks)
    expected = th.einsum("bneh,bh->bne", features, coeffs) * masks
    garbage = th.where(masks.unsqueeze(-1) > 0, observations, th.full_like(observations, float("nan")))
    th.testing.assert_close(linear_baseline_values(garbage, rewards, masks, 0.9), expected, rtol=1e-5, atol=1e-5)


def test_gaussian_log_prob_and_kl_match_torch():
    generator = th.Generator().manual_seed(1)
    mean, other_mean, actions = (th.randn(4, 3, generator=generator) for _ in range(3))
    log_std, other_log_std = th.tensor([0.1, -0.3, 0.5]), th.tensor([0.0, 0.2, -0.1])
    th.testing.assert_close(gaussian_log_prob(mean, log_std, actions), Normal(mean, log_std.exp()).log_prob(actions).sum(-1))
    reference = kl_divergence(Normal(mean, log_std.exp().expand(4, 3)), Normal(other_mean, other_log_std.exp().expand(4, 3)))
    th.testing.assert_close(gaussian_kl(mean, log_std, other_mean, other_log_std), reference.sum(-1))


def test_gaussian_log_prob_and_kl_with_one_log_std_per_task():
    generator = th.Generator().manual_seed(2)
    mean, other_mean, actions = (th.randn(2, 3, 5, 2, generator=generator) for _ in range(3))
    log_std, other_log_std = (0.3 * th.randn(2, 1, 1, 2, generator=generator) for _ in range(2))
    expanded = Normal(mean, log_std.exp().expand_as(mean))
    th.testing.assert_close(gaussian_log_prob(mean, log_std, actions), expanded.log_prob(actions).sum(-1))
    reference = kl_divergence(expanded, Normal(other_mean, other_log_std.exp().expand_as(mean)))
    th.testing.assert_close(gaussian_kl(mean, log_std, other_mean, other_log_std), reference.sum(-1))
    with pytest.raises(ValueError, match=r"log_std of shape \(3, 1, 1, 2\) does not broadcast to the means' \(2, 3, 5, 2\)"):
        gaussian_log_prob(mean, th.zeros(3, 1, 1, 2), actions)
    with pytest.raises(ValueError, match="does not broadcast"):
        gaussian_kl(mean, log_std, other_mean[0], other_log_std)


def test_reinforce_and_surrogate_losses_by_hand():
    log_probs = th.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    advantages = th.tensor([[[1.0, 1.0], [1.0, -1.0]]])
    masks = th.tensor([[[1.0, 1.0], [1.0, 0.0]]])
    th.testing.assert_close(episode_mean(log_probs, masks), th.tensor([(1.5 + 3.0) / 2]))
    th.testing.assert_close(reinforce_loss(log_probs, advantages, masks), th.tensor([-2.25]))
    th.testing.assert_close(surrogate_loss(log_probs, log_probs, advantages, masks), th.tensor([-1.0]))
    ratio_loss = surrogate_loss(log_probs + math.log(2.0), log_probs, advantages, masks)
    th.testing.assert_close(ratio_loss, th.tensor([-2.0]))


def test_flatten_round_trip():
    params = {"a": th.arange(6.0).view(2, 3), "b": th.tensor([7.0])}
    vector = flatten_params(list(params.values()))
    th.testing.assert_close(vector, th.tensor([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0]))
    back = unflatten_params(vector, params)
    for name in params:
        th.testing.assert_close(back[name], params[name])


def test_line_search_accepts_first_improving_step_within_kl():
    calls = []

    def evaluate(fraction):
        calls.append(fraction)
        return (1.0 - fraction, 0.05) if fraction > 0.7 else (1.0 - fraction, 0.005)

    result = backtracking_line_search(evaluate, old_loss=1.0, target_kl=0.01, shrinking_factor=0.8, max_iter=5)
    assert result.accepted and result.n_steps == 3
    assert result.step_fraction == pytest.approx(0.64)
    assert calls == pytest.approx([1.0, 0.8, 0.64])


@pytest.mark.parametrize("bad", [(2.0, 0.0), (float("nan"), 0.0), (0.0, float("inf")), (0.5, 0.5)])
def test_line_search_rejects_worse_nonfinite_or_too_far_steps(bad):
    result = backtracking_line_search(lambda f: bad, old_loss=1.0, target_kl=0.01, max_iter=4)
    assert not result.accepted and result.n_steps == 4 and result.step_fraction == 0.0 and result.loss == 1.0


def test_inner_update_matches_a_hand_written_sgd_step(model):
    result = model.adapt_to_tasks(model.sampler.sample_tasks(3), n_episodes=4, n_steps=1)
    (step,) = result[0]
    batch, advantages, adapted = step.batch, step.advantages, result[1]
    for task in range(3):
        policy = model.policy
        mean, log_std = policy(batch.observations[task])
        log_probs = Normal(mean, log_std.exp()).log_prob(batch.actions[task]).sum(-1)
        per_episode = (log_probs * advantages[task] * batch.masks[task]).sum(-1) / batch.masks[task].sum(-1)
        loss = -per_episode.mean()
        grads = th.autograd.grad(loss, list(policy.parameters()))
        for (name, param), grad in zip(policy.named_parameters(), grads):
            th.testing.assert_close(adapted[name][task], param.detach() - model.fast_lr * grad, atol=1e-6, rtol=1e-5)


def _double_problem(model):
    """A small float64 MAML problem: inner steps, adapted parameters and post-adaptation episodes."""
    model.policy.double()
    tasks = model.sampler.sample_tasks(2)
    inner_data, adapted = model.adapt_to_tasks(tasks, 3, model.n_inner_steps)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, 3, model.rng.generator)

    def to_double(batch):
        fields = ("observations", "actions", "rewards", "next_observations", "masks")
        return dataclasses.replace(batch, **{f: getattr(batch, f).double() for f in fields})

    inner_data = [InnerStep(to_double(s.batch), s.advantages.double(), s.params) for s in inner_data]
    return inner_data, adapted, to_double(post)


def _mean_kl_gradient(model, inner_data, post, theta, old, create_graph):
    """Gradient of the mean KL(pi_{theta'(theta)} || pi_old) with respect to theta (third-order reference)."""
    theta_tasks = {k: v.unsqueeze(0).expand(post.n_tasks, *v.shape) for k, v in theta.items()}
    adapted = replay_inner_steps(model.policy, theta_tasks, inner_data, model.fast_lr, create_graph=True)
    mean, log_std = model.policy.distribution_params(adapted, post.observations, batched=True)
    kl = episode_mean(gaussian_kl(mean, log_std, *old), post.masks).mean()
    return th.autograd.grad(kl, list(theta.values()), create_graph=create_graph)


def _meta_hvp(model, inner_data, adapted, post):
    """The outer step's Hessian-vector product with the model's settings."""
    jacobians = inner_jacobian_products(model.policy, inner_data, model.fast_lr, model.first_order)
    return meta_hessian_vector_product(jacobians, fisher_product(model.policy, adapted, post), adapted, model.cg_damping)


CURVATURE = ["analytic-mlp", "autograd"]


def _use_curvature(model, kind):
    if kind == "autograd":
        model.policy.curvature_plan = lambda: None
    else:
        assert model.policy.curvature_plan() is not None


@pytest.mark.parametrize("kind", CURVATURE)
@pytest.mark.parametrize("n_inner_steps", [1, 2])
def test_hessian_vector_product_matches_third_order_reference_and_finite_differences(model, kind, n_inner_steps):
    _use_curvature(model, kind)
    model.n_inner_steps = n_inner_steps
    model.cg_damping = 0.0
    inner_data, adapted, post = _double_problem(model)
    theta = {k: v.detach().clone().requires_grad_(True) for k, v in model.policy.meta_parameters().items()}
    with th.no_grad():
        old = model.policy.distribution_params(adapted, post.observations, batched=True)
    vector = th.randn(sum(p.numel() for p in theta.values()), generator=th.Generator().manual_seed(3), dtype=th.float64)
    ours = _meta_hvp(model, inner_data, adapted, post)(vector)

    # Third order: differentiate the KL's gradient again, through the inner steps.
    grads = _mean_kl_gradient(model, inner_data, post, theta, old, create_graph=True)
    dot = sum((g * v).sum() for g, v in zip(grads, unflatten_params(vector, theta).values()))
    reference = flatten_params(th.autograd.grad(dot, list(theta.values())))
    th.testing.assert_close(ours, reference, rtol=1e-7, atol=1e-10)

    epsilon = 1e-5
    shifted = []
    for sign in (1.0, -1.0):
        point = {
            k: (v + sign * epsilon * d).detach().requires_grad_(True)
            for (k, v), d in zip(theta.items(), unflatten_params(vector, theta).values())
        }
        shifted.append(flatten_params(_mean_kl_gradient(model, inner_data, post, point, old, create_graph=False)))
    th.testing.assert_close(ours, (shifted[0] - shifted[1]) / (2 * epsilon), rtol=1e-4, atol=1e-8)

    model.first_order = True
    first_order = _meta_hvp(model, inner_data, adapted, post)(vector)
    assert not th.allclose(first_order, reference, rtol=1e-3)  # FOMAML: the Fisher matrix alone


@pytest.mark.parametrize("kind", CURVATURE)
@pytest.mark.parametrize("n_inner_steps", [1, 2])
def test_meta_gradient_chain_rule_matches_autograd_through_the_inner_steps(model, kind, n_inner_steps):
    _use_curvature(model, kind)
    model.n_inner_steps = n_inner_steps
    inner_data, adapted, post = _double_problem(model)
    theta_tasks = repeat_over_tasks(model.policy.meta_parameters(), post.n_tasks)
    graph = replay_inner_steps(model.policy, theta_tasks, inner_data, model.fast_lr, create_graph=True)
    cotangent = {k: th.randn_like(v) for k, v in graph.items()}
    reference = th.autograd.grad(list(graph.values()), list(theta_tasks.values()), grad_outputs=list(cotangent.values()))
    jacobian_transpose = inner_jacobian_products(model.policy, inner_data, model.fast_lr, model.first_order).vjp
    for (name, ours), expected in zip(jacobian_transpose(cotangent).items(), reference):
        th.testing.assert_close(ours, expected, rtol=1e-7, atol=1e-10, msg=name)


def test_analytic_curvature_supports_relu_and_rejects_other_networks():
    from torch import nn

    from sb3_meta.maml.mlp_curvature import mlp_plan

    assert mlp_plan(nn.Sequential(nn.Linear(2, 3), nn.ReLU(), nn.Linear(3, 1)), "m") is not None
    assert mlp_plan(nn.Sequential(nn.Linear(2, 3), nn.ELU(), nn.Linear(3, 1)), "m") is None
    assert mlp_plan(nn.Sequential(nn.Linear(2, 3), nn.Tanh()), "m") is None


def test_relu_policy_curvature_matches_autograd(env):
    from torch import nn

    from sb3_meta import MAML

    model = MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=3, seed=0, policy_kwargs={"activation_fn": nn.ReLU})
    inner_data, adapted, post = _double_problem(model)
    vector = th.randn(sum(p.numel() for p in model.policy.parameters()), dtype=th.float64)
    analytic = _meta_hvp(model, inner_data, adapted, post)(vector)
    model.policy.curvature_plan = lambda: None
    th.testing.assert_close(analytic, _meta_hvp(model, inner_data, adapted, post)(vector), rtol=1e-7, atol=1e-10)


def test_batched_mlp_matches_vmap_functional_call(model):
    params = repeat_over_tasks(model.policy.meta_parameters(), 3)
    params = {k: v + 0.01 * th.randn_like(v) for k, v in params.items()}
    obs = th.randn(3, 5, 7, 2)
    mean, log_std = model.policy.distribution_params(params, obs, batched=True)
    for task in range(3):
        ref_mean, ref_log_std = model.policy.distribution_params({k: v[task] for k, v in params.items()}, obs[task])
        th.testing.assert_close(mean[task], ref_mean)
        th.testing.assert_close(log_std[task].expand_as(mean[task]), ref_log_std.expand_as(mean[task]))
    assert np.prod(log_std.shape) == 3 * 2


@pytest.mark.parametrize("hidden", [(5,), (5, 4), (5, 4, 3)])
@pytest.mark.parametrize("obs_dim", [2, 20])
def test_mlp_inner_loss_hessian_product_matches_autograd_across_blocks(monkeypatch, hidden, obs_dim):
    """
    The analytic ``S v`` equals autograd's double backward for 1-3 hidden layers, with the first layer's terms
    folded into moments (2 inputs) and not (20 inputs), over several sample blocks.
    """
    from torch import nn
    from torch.func import functional_call

    import sb3_meta.maml.mlp_curvature as curvature

    monkeypatch.setattr(curvature, "BLOCK_SIZE", 4)
    th.manual_seed(0)
    sizes = (obs_dim, *hidden, 2)
    layers: list[nn.Module] = []
    for k in range(len(sizes) - 1):
        layers += [nn.Linear(sizes[k], sizes[k + 1]), nn.Tanh()]
    network = nn.Sequential(*layers[:-1]).double()
    plan = curvature.mlp_plan(network, "mean_net")
    assert plan is not None
    n, samples = 2, 11
    params = {f"mean_net.{k}": v.detach() for k, v in network.named_parameters()}
    params["log_std"] = 0.3 * th.randn(2, dtype=th.float64)
    params = {
        k: v.unsqueeze(0).repeat(n, *([1] * v.dim())) + 0.05 * th.randn(n, *v.shape, dtype=th.float64)
        for k, v in params.items()
    }
    observations = th.randn(n, samples, obs_dim, dtype=th.float64)
    actions = th.randn(n, samples, 2, dtype=th.float64)
    weights = th.randn(n, samples, dtype=th.float64)
    tangent = {k: th.randn_like(v) for k, v in params.items()}
    ours = curvature.mlp_inner_loss_hessian_product(plan, "log_std", params, observations, actions, weights)(tangent)

    for task in range(n):
        leaves = {k: v[task].clone().requires_grad_(True) for k, v in params.items()}
        mean = functional_call(
            network, {k.removeprefix("mean_net."): v for k, v in leaves.items() if k != "log_std"}, observations[task]
        )
        log_prob = Normal(mean, leaves["log_std"].exp()).log_prob(actions[task]).sum(-1)
        grads = th.autograd.grad(-(weights[task] * log_prob).sum(), list(leaves.values()), create_graph=True)
        dot = sum((g * tangent[k][task]).sum() for g, k in zip(grads, leaves))
        for name, expected in zip(leaves, th.autograd.grad(dot, list(leaves.values()))):
            th.testing.assert_close(ours[name][task], expected, rtol=1e-10, atol=1e-12, msg=name)
