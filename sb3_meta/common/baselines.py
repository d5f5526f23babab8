"""The linear feature baseline of Duan et al. (2016), refit on every batch of episodes."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np
import torch as th
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits

from sb3_meta.common.returns import discounted_returns
from sb3_meta.common.threads import torch_threads

_T = TypeVar("_T")


def feature_rows(observations: th.Tensor, times: th.Tensor) -> th.Tensor:
    """
    The baseline's features ``[o, o**2, t, t**2, t**3, 1]`` of single steps.

    :param observations: ``[..., obs_dim]``
    :param times: ``[...]`` each step's ``t = step / time_scale``
    :return: ``[..., 2 * obs_dim + 4]``
    """
    t = times.unsqueeze(-1)
    return th.cat([observations, observations**2, t, t**2, t**3, th.ones_like(t)], dim=-1)


def _step_times(masks: th.Tensor, dtype: th.dtype, time_scale: float) -> th.Tensor:
    steps = th.arange(masks.shape[-1], dtype=dtype, device=masks.device) / time_scale
    return steps.expand(masks.shape)


def baseline_features(observations: th.Tensor, masks: th.Tensor, time_scale: float = 100.0) -> th.Tensor:
    """
    Features :func:`feature_rows` of every step, with ``t = step / time_scale``, zero on padding.

    :param observations: ``[..., horizon, obs_dim]``
    :param masks: ``[..., horizon]``
    :return: ``[..., horizon, 2 * obs_dim + 4]``
    """
    obs = observations.flatten(start_dim=masks.dim())
    return feature_rows(obs, _step_times(masks, obs.dtype, time_scale)) * masks.unsqueeze(-1)


def least_squares(a: th.Tensor, b: th.Tensor) -> th.Tensor:
    """
    ``argmin_x ||a x - b||`` per batch, with LAPACK's SVD driver ``gelsd`` on CPU: torch's default there,
    ``gelsy``, gives other bits for the same values when its inputs sit at another offset in memory (14 of 15
    float offsets differed from the aligned one in a measurement here, with ``MKL_CBWR=AUTO,STRICT`` too), which
    makes seeded runs depend on where tensors happen to lie. ``gelsd`` also returns the minimum-norm solution of a
    rank-deficient system, as ``gelsy`` does, and agrees with it to about 3e-15 relative on full-rank ones. CUDA
    has only ``gels``.

    :param a: ``[batch, m, n]``
    :param b: ``[batch, m, k]``
    :return: ``[batch, n, k]``
    """
    return th.linalg.lstsq(a, b, driver="gelsd" if a.device.type == "cpu" else None).solution


def solve_normal_equations(xtx: th.Tensor, xty: th.Tensor, reg_coeff: float = 1e-5, n_tries: int = 5) -> th.Tensor:
    """
    The ridge solution ``w = (X^T X + reg I)^-1 X^T y`` of one system, by Cholesky (LAPACK's ``dposv``), raising
    ``reg`` tenfold (up to ``n_tries`` times) while the factorisation fails or ``w`` is not finite: the reference's
    rule (pytorch-maml-rl's ``LinearFeatureBaseline`` solves the same regularised normal equations and raises the
    regulariser until the solution is finite). Where all tries fail, the minimum-norm answer of the last system
    (:func:`least_squares`), and zeros if even that is not finite (a baseline of zero, as for no fit).

    On well-posed systems this agrees with ``gelsd``'s SVD solve to rounding at a fraction of its cost
    (``benchmarks/baseline_fit.py``); on numerically singular ones (a falling Humanoid's first batches have fewer
    real steps than features) they are different answers to an ill-posed problem, and this one is the reference's.

    :param xtx: ``[n, n]`` ``X^T X``
    :param xty: ``[n, k]`` ``X^T y``
    :return: ``[n, k]``, float64
    """
    solution = _solve_normal_equations(
        xtx.detach().cpu().double().numpy(), xty.detach().cpu().double().numpy(), reg_coeff, n_tries
    )
    return th.from_numpy(solution).to(xtx.device)


def _solve_normal_equations(xtx: np.ndarray, xty: np.ndarray, reg_coeff: float, n_tries: int) -> np.ndarray:
    """:func:`solve_normal_equations` on float64 arrays"""
    diagonal = np.arange(len(xtx))
    for _ in range(n_tries):
        system = xtx.copy()
        system[diagonal, diagonal] += reg_coeff
        # ``system`` is symmetric, so its transpose is the same matrix in the column-major order LAPACK reads.
        _, solution, info = lapack.dposv(system.T, xty, lower=1, overwrite_a=1)
        if info == 0 and np.isfinite(solution).all():
            return solution
        reg_coeff *= 10
    system = xtx + (reg_coeff / 10) * np.eye(len(xtx))
    solution = least_squares(th.from_numpy(system)[None], th.from_numpy(np.ascontiguousarray(xty))[None])[0].numpy()
    return solution if np.isfinite(solution).all() else np.zeros_like(solution)


def _column_classes(columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    ``columns``' constant columns, and its other columns in classes of columns equal to the bit.

    :param columns: ``[n, p]``, ``n >= 1``
    :return: each class's first column ``[k]`` (ascending), and each column's class ``[p]`` (-1 if constant)
    """
    constant = (columns == columns[0]).all(axis=0)
    varying = np.flatnonzero(~constant)
    # Equal columns have equal sums to the bit (numpy adds row after row: the same operations for every column), and
    # a shared sum is checked element by element, so that a coincidence never puts different columns in one class.
    _, first, inverse = np.unique(columns.sum(axis=0)[varying], return_index=True, return_inverse=True)
    representative = varying[first[inverse.ravel()]]
    for index in np.flatnonzero(representative != varying):
        if not np.array_equal(columns[:, varying[index]], columns[:, representative[index]]):
            representative[index] = varying[index]
    classes, class_of_varying = np.unique(representative, return_inverse=True)
    class_of = np.full(columns.shape[1], -1)
    class_of[varying] = class_of_varying.ravel()
    return classes, class_of


def _class_scales(class_of: np.ndarray, n_classes: int) -> np.ndarray:
    """``sqrt`` of each class's size: the column that stands for ``m`` equal columns is ``sqrt(m)`` times one of them"""
    return np.sqrt(np.bincount(class_of[class_of >= 0], minlength=n_classes))


def _ridge_values(rows: np.ndarray, targets: np.ndarray, reg_coeff: float, n_tries: int) -> tuple[np.ndarray, np.ndarray]:
    """:return: the ridge coefficients of ``rows`` (:func:`solve_normal_equations`) and the fitted values"""
    # numpy computes a matrix times its own transpose with BLAS's syrk (half a product's work), out of the GIL.
    w = _solve_normal_equations(rows.T @ rows, rows.T @ targets, reg_coeff, n_tries)
    return w, rows @ w


def _ridge_fit(rows: np.ndarray, targets: np.ndarray, reg_coeff: float, n_tries: int) -> np.ndarray:
    """:return: :func:`ridge_fit`'s coefficients ``[p, k]``"""
    coefficients = np.zeros((rows.shape[1], targets.shape[1]))
    if len(rows) == 0:
        return coefficients
    classes, class_of = _column_classes(rows)
    constant, scale = class_of < 0, _class_scales(class_of, len(classes))
    values = rows[0, constant]
    norm = float(np.sqrt(values @ values))
    folded = np.empty((len(rows), len(classes) + (norm > 0)))
    np.multiply(rows[:, classes], scale, out=folded[:, : len(classes)])
    if norm > 0:
        folded[:, -1] = norm
    w, _ = _ridge_values(folded, targets, reg_coeff, n_tries)
    coefficients[~constant] = (w[: len(classes)] / scale[:, None])[class_of[~constant]]
    if norm > 0:
        coefficients[constant] = np.outer(values / norm, w[-1])
    return coefficients


def _baseline_values(observations: np.ndarray, times: np.ndarray, returns: np.ndarray) -> np.ndarray:
    """
    The values of :func:`ridge_fit` on the features :func:`feature_rows` of one task's real steps, built at their
    folded width: constant and equal observations give constant and equal features, so they are folded before the
    features are built (a falling Humanoid's tasks have 25-80 constant observations of 348, and 12 or more equal to
    another).

    :param observations: ``[n, obs_dim]`` as collected (float32): the folding is exact in any float type, and the
        features are built in float64 from the chosen columns only, which saves converting them all first
    :param times: ``[n]``
    :param returns: ``[n, 1]``
    :return: ``[n, 1]``
    """
    if len(observations) == 0:
        return np.zeros_like(returns)
    classes, class_of = _column_classes(observations)
    constant, scale, k = class_of < 0, _class_scales(class_of, len(classes)), len(classes)
    time_varies = bool(times.min() < times.max())
    folded = np.empty((len(observations), 2 * k + 3 * time_varies + 1))
    folded[:, :k] = observations[:, classes]
    np.multiply(folded[:, :k], folded[:, :k], out=folded[:, k : 2 * k])
    repeated = np.flatnonzero(scale > 1)
    folded[:, repeated] *= scale[repeated]
    folded[:, k + repeated] *= scale[repeated]
    time_features = np.stack([times, times**2, times**3], axis=1)
    if time_varies:
        folded[:, 2 * k : 2 * k + 3] = time_features
    first = observations[0, constant].astype(np.float64)
    values = np.concatenate([first, first**2, [] if time_varies else time_features[0], [1.0]])
    folded[:, -1] = np.sqrt(values @ values)
    return _ridge_values(folded, returns, 1e-5, 5)[1]


def _over_tasks(function: Callable[..., _T], arguments: list[tuple]) -> list[_T]:
    """``function`` on each task's arguments, on as many threads as torch has, each with one torch and one BLAS
    thread: the systems are small, so one per core goes faster than threads inside each (numpy's products, most of
    the work, release the GIL), and every result has the same bits whatever the thread count."""
    workers = min(th.get_num_threads(), len(arguments))
    with torch_threads(1), threadpool_limits(1, user_api="blas"):
        if workers <= 1:
            return [function(*task) for task in arguments]
        with ThreadPoolExecutor(workers) as pool:
            return list(pool.map(lambda task: function(*task), arguments))


def ridge_fit(x: th.Tensor, y: th.Tensor, reg_coeff: float = 1e-5, n_tries: int = 5) -> th.Tensor:
    """
    The coefficients of :func:`solve_normal_equations` for the rows ``x`` and targets ``y`` of one system, with its
    constant columns folded into one and its equal columns into one per class first, which gives the same
    coefficients in exact arithmetic at less cost.

    Constant columns ``X_C = 1 c^T`` (zeros, the bias, and observations that never change, as a Humanoid's body
    masses or the contact forces of bodies that touch nothing) only act through ``s = c^T w_C``; for a given ``s``
    the ridge penalty ``||w_C||^2`` is least at ``w_C = c s / ||c||^2``, so the problem is the same ridge problem
    with the one column ``||c|| 1`` and coefficient ``v = s / ||c||``, and ``w_C = c v / ||c||`` (zero columns get
    zero). In the same way ``m`` equal columns ``x`` act through the sum of their coefficients, which the penalty
    shares out equally: they become the one column ``sqrt(m) x``, each with ``v / sqrt(m)``. A falling Humanoid's
    first batches have 75-159 constant columns of 700, and 24-36 equal to another.

    :param x: ``[n, p]`` rows, float64
    :param y: ``[n, k]`` targets
    :return: ``[p, k]`` coefficients, float64
    """
    rows = np.asarray(x.detach().cpu().numpy(), dtype=np.float64)
    targets = np.asarray(y.detach().cpu().numpy(), dtype=np.float64)
    coefficients = _over_tasks(_ridge_fit, [(rows, targets, reg_coeff, n_tries)])[0]
    return th.from_numpy(coefficients).to(y.device)


def fit_linear_baseline(
    features: th.Tensor, targets: th.Tensor, masks: th.Tensor, reg_coeff: float = 1e-5, n_tries: int = 5
) -> th.Tensor:
    """
    Ridge regression of ``targets`` on ``features`` per batch, on real steps only, in float64 (:func:`ridge_fit`,
    one system per batch entry, the entries on as many threads as torch has).

    :param features: ``[batch, n_episodes, horizon, n_features]``
    :param targets: ``[batch, n_episodes, horizon]``
    :param masks: ``[batch, n_episodes, horizon]``
    :return: ``[batch, n_features]`` coefficients
    """
    # Padding rows are zero in the normal equations: each batch's are built from its real steps only, which saves
    # most of the work where episodes end early (a falling Humanoid's first batches are about 30% real steps).
    real = (masks.flatten(1) != 0).cpu()
    x, y = features.detach().flatten(1, 2).cpu(), targets.detach().flatten(1, 2).cpu()
    tasks = [(x[i][real[i]].double().numpy(), y[i][real[i], None].double().numpy(), reg_coeff, n_tries) for i in range(len(x))]
    coefficients = _over_tasks(_ridge_fit, tasks)
    return th.from_numpy(np.stack(coefficients)).squeeze(-1).to(features.dtype).to(features.device)


def linear_baseline_values(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """
    Fit the linear baseline to the discounted returns of each task's episodes and evaluate it on them: the ridge
    fit of :func:`fit_linear_baseline` on the features of :func:`baseline_features`, built here for the real steps
    only, in float64 (padding is most of a batch where episodes end early, as a falling Humanoid's do), and at
    the width left once constant and equal observations are folded (:func:`ridge_fit`).

    :param observations: ``[n_tasks, n_episodes, horizon, *obs_shape]``
    :param rewards: ``[n_tasks, n_episodes, horizon]``
    :param masks: ``[n_tasks, n_episodes, horizon]``
    :param gamma: discount factor of the returns
    :return: ``[n_tasks, n_episodes, horizon]`` baseline values, zero on padding
    """
    returns = discounted_returns(rewards, masks, gamma).detach().cpu()
    obs = observations.detach().cpu().flatten(start_dim=masks.dim())
    times = _step_times(masks, th.float64, 100.0).cpu()
    real = (masks != 0).cpu()

    def fit_task(task: int) -> np.ndarray:
        observed = obs[task][real[task]].numpy()
        return _baseline_values(
            observed, times[task][real[task]].numpy(), returns[task][real[task]].double()[:, None].numpy()
        )[:, 0]

    values = th.zeros_like(returns)
    for task, fitted in enumerate(_over_tasks(fit_task, [(task,) for task in range(len(obs))])):
        values[task][real[task]] = th.from_numpy(fitted).to(values.dtype)
    return values.to(masks.device)
