"""Fidelity to pytorch-maml-rl where the origin goal exposed it: the TRPO step's conjugate gradient and the
origin's episodes (issue 9, item 12)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver

import sb3_meta
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.common.trpo import conjugate_gradient
from sb3_meta.envs.navigation import Navigation2DEnv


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


def test_sb3_contribs_noisy_start_differs_from_the_reference():
    """What the new solver replaces: sb3-contrib starts CG at ``1e-4 * randn``, so its answer depends on the noise."""
    a, b = spd_system()
    th.manual_seed(0)
    noisy = conjugate_gradient_solver(lambda v: th.as_tensor(a) @ v, th.as_tensor(b), max_iter=3).numpy()
    assert not np.allclose(noisy, reference_conjugate_gradient(a, b, 3), rtol=1e-6, atol=1e-9)


def test_trpo_step_is_a_function_of_the_data_only():
    """As in the reference, the meta-update does not depend on the model's random generator."""
    env = Navigation2DEnv(max_episode_steps=5)
    model = sb3_meta.MAML("MlpPolicy", env, seed=0, device="cpu", meta_batch_size=2, fast_batch_size=3)
    tasks = np.array([[0.0, 0.0], [0.3, -0.2]])
    inner_data, adapted = model.adapt_to_tasks(tasks, 3, 1)
    post = collect_episodes(model._require_vec_env(), model._policy_fn(adapted), tasks, 3, model.rng.generator, seed=1)
    advantages = model.compute_advantages(post)
    other = copy.deepcopy(model)
    other.rng.integers()  # a different generator state, same data
    model._trpo_step(inner_data, adapted, post, advantages)
    other._trpo_step(inner_data, adapted, post, advantages)
    for name, value in model.policy.meta_parameters().items():
        assert th.equal(value, other.policy.meta_parameters()[name]), name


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
