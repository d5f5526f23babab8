"""What the linear feature baseline costs per fit, by task family, and in which of its parts.

MAML refits the baseline (:func:`sb3_meta.common.baselines.linear_baseline_values`) on every batch of episodes,
twice per meta-iteration (pre- and post-adaptation). Its features are ``2 * obs_dim + 4`` wide, so its normal
equations grow with the square and their solve with the cube of the observation's size. This times, on one batch
of each family's preset shape (tasks x episodes x horizon, every step real) with random observations of the
family's width, in float64 as the fit runs: the features; ``X^T X`` and ``X^T y`` as torch's full product (the
fit of b5f95a7) and as numpy's ``rows.T @ rows`` (BLAS's syrk, as :func:`sb3_meta.common.baselines.ridge_fit`
builds it), both on ``--threads`` BLAS threads resp. one; the Cholesky solve by LAPACK's ``dposv``
(:func:`sb3_meta.common.baselines.solve_normal_equations`, one BLAS thread); LAPACK's ``gelsd`` solve that the fit
used first (:func:`sb3_meta.common.baselines.least_squares`, the minimum-norm answer); and the whole
``linear_baseline_values`` (its tasks on ``--threads`` threads). Median (min-max) of ``--runs``.

``--real`` also collects one batch per family as MAML's first meta-iteration does (the preset, seed 0) and prints
its share of real steps, its constant feature columns (which ``ridge_fit`` folds into one), its columns equal to
another (folded into one per class) and the computed eigenvalues of its regularised systems (median over tasks of
the smallest and the largest): a negative smallest one means the system is not positive definite in float64.

``--iterations N`` trains HumanoidDirection at its preset (seed 0) for N meta-iterations and prints, per
iteration, its wall time and the share of it the baseline's fits take (both fits: the inner step's and the
post-adaptation one): the package's fit ("now"), and on the same batches, timed right after each fit and left out
of the iteration's time, the full-width Cholesky fit of b5f95a7 and the ``gelsd`` fit before it, with the largest
difference between the baseline values of "now" and of b5f95a7 relative to the largest value.

    python benchmarks/baseline_fit.py --threads 1 [--real] [--iterations 3]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th
from bench_utils import command_line, machine_line, median_range, print_table
from stable_baselines3.common.callbacks import BaseCallback
from threadpoolctl import threadpool_limits

import sb3_meta
import sb3_meta.maml.inner_loop
from sb3_meta.common.baselines import (
    baseline_features,
    least_squares,
    linear_baseline_values,
    solve_normal_equations,
)
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.common.returns import discounted_returns
from sb3_meta.envs.vec_task_env import find_horizon
from sb3_meta.presets import PRESETS

FAMILIES = ("navigation-2d", "half-cheetah-velocity", "ant-velocity", "humanoid-direction")


def _seconds(function: Callable[[], object], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def time_family(name: str, runs: int, generator: th.Generator) -> tuple[list[str], dict[str, list[float]]]:
    """:return: the family's description (name, batch shape, feature count) and each part's timings"""
    preset = PRESETS[name]
    env = gym.make(preset.env_id, **preset.env_kwargs)
    obs_dim = int(np.prod(env.observation_space.shape))
    horizon = find_horizon(env)
    env.close()
    n_tasks, n_episodes = preset.maml["meta_batch_size"], preset.maml["fast_batch_size"]
    observations = th.randn(n_tasks, n_episodes, horizon, obs_dim, generator=generator)
    rewards = th.randn(n_tasks, n_episodes, horizon, generator=generator)
    masks = th.ones(n_tasks, n_episodes, horizon)
    x = baseline_features(observations, masks).flatten(1, 2).double()
    y = rewards.flatten(1, 2).double().unsqueeze(-1)
    xtx, xty = x.transpose(1, 2) @ x, x.transpose(1, 2) @ y
    system = xtx + 1e-5 * th.eye(xtx.shape[-1], dtype=xtx.dtype)
    columns = [(rows.numpy(), target) for rows, target in zip(x, y.numpy())]

    def syrk() -> None:
        with threadpool_limits(1, user_api="blas"):
            for rows, target in columns:
                rows.T @ rows, rows.T @ target

    def cholesky() -> None:
        with threadpool_limits(1, user_api="blas"):
            for a, b in zip(xtx, xty):
                solve_normal_equations(a, b)

    timings = {
        "features": _seconds(lambda: baseline_features(observations, masks), runs),
        "X^T X, X^T y: product": _seconds(lambda: (x.transpose(1, 2) @ x, x.transpose(1, 2) @ y), runs),
        "X^T X, X^T y: syrk": _seconds(syrk, runs),
        "Cholesky": _seconds(cholesky, runs),
        "gelsd (first fit)": _seconds(lambda: least_squares(system, xty), runs),
        "whole fit and values": _seconds(lambda: linear_baseline_values(observations, rewards, masks, 0.99), runs),
    }
    return [name, f"{n_tasks} x {n_episodes} x {horizon}", str(x.shape[-1])], timings


def _equal_columns(rows: np.ndarray) -> int:
    """:return: how many of ``rows``' varying columns equal an earlier one to the bit (which the fit folds)"""
    varying = rows[:, rows.min(axis=0) != rows.max(axis=0)]
    return varying.shape[1] - len(np.unique(varying, axis=1).T)


def real_batch_row(name: str) -> list[str]:
    """:return: the family's first batch: share of real steps, and the regularised systems' extreme eigenvalues"""
    preset = PRESETS[name]
    model = sb3_meta.MAML("MlpPolicy", gym.make(preset.env_id, **preset.env_kwargs), seed=0, **preset.maml_kwargs())
    tasks = model.sampler.sample_tasks(model.meta_batch_size)
    batch = collect_episodes(model.collection_env, model.policy_fn(), tasks, model.fast_batch_size, model.rng.generator)
    assert batch is not None
    x = baseline_features(batch.observations, batch.masks).flatten(1, 2).double()
    real = batch.masks.flatten(1) != 0
    constant = [int((rows[keep].amin(0) == rows[keep].amax(0)).sum()) for rows, keep in zip(x, real)]
    equal = [_equal_columns(rows[keep].numpy()) for rows, keep in zip(x, real)]
    system = x.transpose(1, 2) @ x + 1e-5 * th.eye(x.shape[-1], dtype=th.float64)
    eigenvalues = th.linalg.eigvalsh(system)
    return [
        name,
        f"{float(batch.masks.mean()):.0%}",
        f"{x.shape[-1]} ({min(constant)}-{max(constant)})",
        f"{min(equal)}-{max(equal)}",
        f"{float(eigenvalues[:, 0].median()):.3g}",
        f"{float(eigenvalues[:, -1].median()):.3g}",
    ]


def _torch_cholesky_solve(xtx: th.Tensor, xty: th.Tensor) -> th.Tensor:
    """b5f95a7's solve (kept here to time it, and as the unfolded reference of the values): torch's Cholesky of
    ``X^T X + reg I`` with ``reg`` from 1e-5 raised tenfold while it fails (five tries), then ``gelsd``."""
    reg_coeff, eye = 1e-5, th.eye(xtx.shape[-1], dtype=xtx.dtype)
    for _ in range(5):
        system = xtx + reg_coeff * eye
        factor, info = th.linalg.cholesky_ex(system)
        if int(info) == 0:
            solution = th.cholesky_solve(xty, factor)
            if bool(th.isfinite(solution).all()):
                return solution
        reg_coeff *= 10
    return least_squares(system.unsqueeze(0), xty.unsqueeze(0))[0]


def full_width_cholesky_values(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """The fit of b5f95a7: the full product ``X^T X`` of all features per task, nothing folded, and torch's
    Cholesky with the rising regulariser."""
    features = baseline_features(observations.double(), masks.double())
    returns = discounted_returns(rewards, masks, gamma)
    real = masks != 0
    values = th.zeros_like(returns)
    for task in range(len(features)):
        x = features[task][real[task]]
        coeffs = _torch_cholesky_solve(x.T @ x, x.T @ returns[task][real[task]].double().unsqueeze(-1))
        values[task][real[task]] = (x @ coeffs).squeeze(-1).to(values.dtype)
    return values


def gelsd_baseline_values(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """The first fit: the same normal equations per task, solved by ``gelsd`` (minimum norm)."""
    features = baseline_features(observations, masks)
    returns = discounted_returns(rewards, masks, gamma)
    real = masks.flatten(1) != 0
    x, y = features.flatten(1, 2), returns.flatten(1, 2)
    rows = [(x[i][real[i]].double(), y[i][real[i]].double().unsqueeze(-1)) for i in range(len(x))]
    xtx, xty = th.stack([a.T @ a for a, _ in rows]), th.stack([a.T @ b for a, b in rows])
    coeffs = least_squares(xtx + 1e-5 * th.eye(xtx.shape[-1], dtype=xtx.dtype), xty).squeeze(-1).to(features.dtype)
    return th.einsum("bneh,bh->bne", features, coeffs) * masks


class IterationClock(StopTrainingOnMaxIterations):
    """Stops after ``n`` iterations and keeps each one's wall time."""

    def __init__(self, n: int) -> None:
        super().__init__(n)
        self.starts: list[float] = []

    def _on_rollout_start(self) -> None:
        self.starts.append(time.perf_counter())

    def _on_training_end(self) -> None:
        self.starts.append(time.perf_counter())


def iteration_rows(n_iterations: int) -> list[list[str]]:
    """:return: per HumanoidDirection meta-iteration: steps, seconds, the fits' share now and before, and the values'
    largest difference from b5f95a7's"""
    fits: list[tuple[float, float, float, float, float]] = []  # (end time, now, b5f95a7, gelsd seconds, difference)

    def timed(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
        start = time.perf_counter()
        values = linear_baseline_values(observations, rewards, masks, gamma)
        now = time.perf_counter()
        before = full_width_cholesky_values(observations, rewards, masks, gamma)
        middle = time.perf_counter()
        gelsd_baseline_values(observations, rewards, masks, gamma)
        end = time.perf_counter()
        difference = float((values - before).abs().max() / before.abs().max().clamp_min(1e-12))
        fits.append((end, now - start, middle - now, end - middle, difference))
        return values

    sb3_meta.maml.inner_loop.linear_baseline_values = timed  # type: ignore[assignment]
    try:
        model = sb3_meta.MAML.from_preset("sb3_meta/HumanoidDirection-v0", seed=0, threads=None)
        clock = IterationClock(n_iterations)
        steps: list[int] = []
        model.learn(10**9, callback=[clock, _StepCounter(steps)])
    finally:
        sb3_meta.maml.inner_loop.linear_baseline_values = linear_baseline_values
    rows = []
    for index, (start, end) in enumerate(zip(clock.starts, clock.starts[1 : n_iterations + 1])):
        inside = [fit for fit in fits if start < fit[0] <= end]
        now, cholesky, gelsd = (sum(fit[part] for fit in inside) for part in (1, 2, 3))
        seconds = end - start - cholesky - gelsd  # the earlier fits ran only to be timed
        rows.append(
            [
                str(index + 1),
                str(steps[index]),
                f"{seconds:.2f}",
                f"{now:.2f} ({now / seconds:.1%})",
                f"{cholesky:.2f} ({cholesky / (seconds - now + cholesky):.1%})",
                f"{gelsd:.2f} ({gelsd / (seconds - now + gelsd):.1%})",
                f"{max(fit[4] for fit in inside):.1e}",
            ]
        )
    return rows


class _StepCounter(BaseCallback):
    def __init__(self, steps: list[int]) -> None:
        super().__init__()
        self.steps = steps

    def _on_rollout_start(self) -> None:
        self._start = self.num_timesteps

    def _on_rollout_end(self) -> None:
        self.steps.append(self.num_timesteps - self._start)

    def _on_step(self) -> bool:
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--families", nargs="+", default=list(FAMILIES), choices=sorted(PRESETS))
    parser.add_argument("--real", action="store_true", help="also check each family's first real batch")
    parser.add_argument("--iterations", type=int, default=0, help="also time this many HumanoidDirection iterations")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    generator = th.Generator().manual_seed(0)
    rows, parts = [], []
    for name in args.families:
        description, timings = time_family(name, args.runs, generator)
        rows.append([*description, *(median_range(t) for t in timings.values())])
        parts = list(timings)
    print("The linear baseline's refit on one batch, seconds: median (min-max) of", args.runs)
    print(machine_line())
    print(command_line())
    print_table(["family", "batch", "width", *parts], rows)
    if args.real:
        print()
        print("one batch of each family's first meta-iteration (preset, seed 0): X^T X + 1e-5 I per task")
        real_rows = [real_batch_row(name) for name in args.families]
        headers = [
            "family",
            "real steps",
            "features (constant)",
            "equal to another",
            "smallest eigenvalue (median)",
            "largest (median)",
        ]
        print_table(headers, real_rows)
    if args.iterations:
        print()
        print(f"HumanoidDirection at its preset, seed 0, {args.threads} torch threads: both baseline fits of each iteration")
        headers = [
            "iteration",
            "env steps",
            "seconds",
            "fits now: s (share)",
            "b5f95a7: s (share)",
            "gelsd: s (share)",
            "values: max difference",
        ]
        print_table(headers, iteration_rows(args.iterations))


if __name__ == "__main__":
    main()
