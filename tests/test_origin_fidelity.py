"""Fidelity to pytorch-maml-rl where the origin goal exposed it: the TRPO step's conjugate gradient and the
origin's episodes (issue 9, item 12)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

import sb3_meta
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.envs.navigation import Navigation2DEnv
from sb3_meta.maml.outer_step import trpo_outer_step
from sb3_meta.maml.trpo import conjugate_gradient


def reference_conjugate_gradient(a: np.ndarray, b: np.ndarray, cg_iters: int, residual_tol: float = 1e-10) -> np.ndarray:
    """pytorch-maml-rl's ``maml_rl.utils.optimization.conjugate_gradient``, transcribed to numpy."""
    p, r, x = b.copy(), b.copy(), np.zeros_like(b)
    rdotr = r @ r
    for _ in range(cg_iters):
        z = a @ p
        v = rdotr / (p @ z)
        x += v * p
        r -= v * z
        newrdotr = r @ r
        p = r + newrdotr / rdotr * p
        rdotr = newrdotr
        if rdotr < residual_tol:
            break
    return x


def spd_system(n: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    a = q @ np.diag(np.logspace(-2, 1, n)) @ q.T
    return a, rng.normal(size=n)


@pytest.mark.parametrize("iterations", [1, 3, 6])
def test_conjugate_gradient_is_the_reference_algorithm(iterations):
    a, b = spd_system()
    x = conjugate_gradient(lambda v: th.as_tensor(a) @ v, th.as_tensor(b), max_iter=iterations).numpy()
    np.testing.assert_allclose(x, reference_conjugate_gradient(a, b, iterations), rtol=1e-9, atol=1e-12)
    # From zero the iterate satisfies the Galerkin identity x^T A x = x^T b that scales the TRPO step.
    assert x @ a @ x == pytest.approx(x @ b, rel=1e-9)


def test_conjugate_gradient_ignores_the_global_generator():
    a, b = spd_system()
    solutions = []
    for seed in (0, 1):
        th.manual_seed(seed)
        solutions.append(conjugate_gradient(lambda v: th.as_tensor(a) @ v, th.as_tensor(b), max_iter=5))
    assert th.equal(*solutions)


def test_trpo_outer_step_is_a_function_of_the_data_and_leaves_the_policy_alone():
    """As in the reference, the meta-update depends on the data only: the same data give the same step, bit for
    bit, whatever the global generator, and the step returns the new parameters without writing the policy."""
    env = Navigation2DEnv(max_episode_steps=5)
    model = sb3_meta.MAML("MlpPolicy", env, seed=0, device="cpu", meta_batch_size=2, fast_batch_size=3)
    tasks = np.array([[0.0, 0.0], [0.3, -0.2]])
    inner_steps, adapted = model.adapt_to_tasks(tasks, 3, 1)
    post = collect_episodes(model.collection_env, model.policy_fn(adapted), tasks, 3, model.rng.generator, seed=1)
    advantages = model.compute_advantages(post)
    before = {k: v.detach().clone() for k, v in model.policy.meta_parameters().items()}
    settings = dict(
        fast_lr=model.fast_lr,
        first_order=False,
        damping=model.cg_damping,
        target_kl=model.target_kl,
        cg_max_steps=model.cg_max_steps,
        line_search_shrinking_factor=model.line_search_shrinking_factor,
        line_search_max_iter=model.line_search_max_iter,
    )
    steps = []
    for seed in (0, 1):
        th.manual_seed(seed)
        steps.append(trpo_outer_step(model.policy, inner_steps, adapted, post, advantages, **settings))
    assert steps[0].stats["train/is_line_search_success"] == 1.0
    for name, value in model.policy.meta_parameters().items():
        assert th.equal(value, before[name]), name
        assert th.equal(steps[0].parameters[name], steps[1].parameters[name]), name
        assert not th.equal(steps[0].parameters[name], before[name]), name


def test_at_the_origin_opposite_saturated_actions_end_the_episode_exactly():
    """Why the origin's episodes are so uneven (lengths 2 and 100 in one batch), in both implementations: the start is
    the goal, actions are clipped to +-0.1, so two saturated opposite actions land exactly on the goal."""
    env = Navigation2DEnv()
    env.reset(options={"task": np.zeros(2)})
    _, first, terminated, _, _ = env.step(np.array([0.7, -0.4], dtype=np.float32))
    assert not terminated and first == pytest.approx(-np.sqrt(0.02))
    position, second, terminated, truncated, _ = env.step(np.array([-0.2, 0.9], dtype=np.float32))
    assert terminated and not truncated
    assert np.array_equal(position, np.zeros(2, dtype=np.float32)) and second == 0.0
