"""The linear feature baseline of Duan et al. (2016), refit on every batch of episodes."""

from __future__ import annotations

import torch as th

from sb3_meta.common.returns import discounted_returns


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
    The ridge solution ``w = (X^T X + reg I)^-1 X^T y`` of one system, by Cholesky, raising ``reg`` tenfold (up to
    ``n_tries`` times) while the factorisation fails or ``w`` is not finite: the reference's rule
    (pytorch-maml-rl's ``LinearFeatureBaseline`` solves the same regularised normal equations and raises the
    regulariser until the solution is finite). Where all tries fail, the minimum-norm answer of the last system
    (:func:`least_squares`), and zeros if even that is not finite (a baseline of zero, as for no fit).

    A Cholesky solve costs a sixth of ``gelsd``'s SVD (``benchmarks/baseline_fit.py``). On well-posed systems the
    two agree to rounding; on numerically singular ones (a falling Humanoid's first batches have fewer real steps
    than features) they are different answers to an ill-posed problem, and this one is the reference's.

    :param xtx: ``[n, n]`` ``X^T X``, float64
    :param xty: ``[n, k]`` ``X^T y``
    :return: ``[n, k]``
    """
    eye = th.eye(xtx.shape[-1], dtype=xtx.dtype, device=xtx.device)
    for _ in range(n_tries):
        system = xtx + reg_coeff * eye
        factor, info = th.linalg.cholesky_ex(system)
        if int(info) == 0:
            solution = th.cholesky_solve(xty, factor)
            if bool(th.isfinite(solution).all()):
                return solution
        reg_coeff *= 10
    solution = least_squares(system.unsqueeze(0), xty.unsqueeze(0))[0]
    return solution if bool(th.isfinite(solution).all()) else th.zeros_like(solution)


def fit_linear_baseline(
    features: th.Tensor, targets: th.Tensor, masks: th.Tensor, reg_coeff: float = 1e-5, n_tries: int = 5
) -> th.Tensor:
    """
    Ridge regression of ``targets`` on ``features`` per batch, on real steps only, in float64
    (:func:`solve_normal_equations`, one system per batch entry).

    :param features: ``[batch, n_episodes, horizon, n_features]``
    :param targets: ``[batch, n_episodes, horizon]``
    :param masks: ``[batch, n_episodes, horizon]``
    :return: ``[batch, n_features]`` coefficients
    """
    # Padding rows are zero in the normal equations: each batch's are built from its real steps only, which saves
    # most of the work where episodes end early (a falling Humanoid's first batches are about 30% real steps).
    # One system at a time, each in its own allocation, so that a system's bits do not depend on its neighbours.
    real = masks.flatten(1) != 0
    x, y = features.flatten(1, 2), targets.flatten(1, 2)
    coeffs = []
    for i in range(len(x)):
        xi, yi = x[i][real[i]].double(), y[i][real[i]].double().unsqueeze(-1)
        coeffs.append(solve_normal_equations(xi.T @ xi, xi.T @ yi, reg_coeff, n_tries))
    return th.stack(coeffs).squeeze(-1).to(features.dtype)


def linear_baseline_values(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """
    Fit the linear baseline to the discounted returns of each task's episodes and evaluate it on them: the ridge
    fit of :func:`fit_linear_baseline` on the features of :func:`baseline_features`, built here for the real steps
    only, in float64 (padding is most of a batch where episodes end early, as a falling Humanoid's do).

    :param observations: ``[n_tasks, n_episodes, horizon, *obs_shape]``
    :param rewards: ``[n_tasks, n_episodes, horizon]``
    :param masks: ``[n_tasks, n_episodes, horizon]``
    :param gamma: discount factor of the returns
    :return: ``[n_tasks, n_episodes, horizon]`` baseline values, zero on padding
    """
    returns = discounted_returns(rewards, masks, gamma)
    obs = observations.flatten(start_dim=masks.dim())
    times = _step_times(masks, th.float64, 100.0)
    real = masks != 0
    values = th.zeros_like(returns)
    for task in range(len(obs)):
        x = feature_rows(obs[task][real[task]].double(), times[task][real[task]])
        coeffs = solve_normal_equations(x.T @ x, x.T @ returns[task][real[task]].double().unsqueeze(-1))
        values[task][real[task]] = (x @ coeffs).squeeze(-1).to(values.dtype)
    return values
