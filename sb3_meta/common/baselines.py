"""The linear feature baseline of Duan et al. (2016), refit on every batch of episodes."""

from __future__ import annotations

import torch as th

from sb3_meta.common.returns import discounted_returns


def baseline_features(observations: th.Tensor, masks: th.Tensor, time_scale: float = 100.0) -> th.Tensor:
    """
    Features ``[o, o**2, t, t**2, t**3, 1]`` with ``t = step / time_scale``, zero on padding.

    :param observations: ``[..., horizon, obs_dim]``
    :param masks: ``[..., horizon]``
    :return: ``[..., horizon, 2 * obs_dim + 4]``
    """
    obs = observations.flatten(start_dim=masks.dim())
    ones = masks.unsqueeze(-1)
    steps = th.arange(masks.shape[-1], dtype=obs.dtype, device=obs.device).unsqueeze(-1) / time_scale
    time = steps * ones
    return th.cat([obs * ones, obs**2 * ones, time, time**2, time**3, ones], dim=-1)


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


def fit_linear_baseline(
    features: th.Tensor, targets: th.Tensor, masks: th.Tensor, reg_coeff: float = 1e-5, n_tries: int = 5
) -> th.Tensor:
    """
    Ridge regression of ``targets`` on ``features`` per batch, on real steps only:
    ``w = lstsq(X^T X + reg I, X^T y)`` (:func:`least_squares`), raising ``reg`` tenfold (up to ``n_tries`` times)
    while the solution is not finite.

    :param features: ``[batch, n_episodes, horizon, n_features]``
    :param targets: ``[batch, n_episodes, horizon]``
    :param masks: ``[batch, n_episodes, horizon]``
    :return: ``[batch, n_features]`` coefficients
    """
    # Padding rows are zero in the normal equations: each batch's are built from its real steps only, which saves
    # most of the work where episodes end early (a falling Humanoid's first batches are about 30% real steps).
    real = masks.flatten(1) != 0
    x, y = features.flatten(1, 2), targets.flatten(1, 2)
    rows = [(x[i][real[i]].double(), y[i][real[i]].double().unsqueeze(-1)) for i in range(len(x))]
    xtx = th.stack([xi.T @ xi for xi, _ in rows])
    xty = th.stack([xi.T @ yi for xi, yi in rows])
    eye = th.eye(xtx.shape[-1], dtype=xtx.dtype, device=xtx.device)
    coeffs = th.zeros_like(xty)
    unsolved = th.ones(xtx.shape[0], dtype=th.bool, device=xtx.device)
    for _ in range(n_tries):
        solution = least_squares(xtx + reg_coeff * eye, xty)
        finite = th.isfinite(solution).all(dim=(1, 2))
        newly = unsolved & finite
        coeffs[newly] = solution[newly]
        unsolved &= ~finite
        if not unsolved.any():
            break
        reg_coeff *= 10
    return coeffs.squeeze(-1).to(features.dtype)


def linear_baseline_values(observations: th.Tensor, rewards: th.Tensor, masks: th.Tensor, gamma: float) -> th.Tensor:
    """
    Fit the linear baseline to the discounted returns of each task's episodes and evaluate it on them.

    :param observations: ``[n_tasks, n_episodes, horizon, *obs_shape]``
    :param rewards: ``[n_tasks, n_episodes, horizon]``
    :param masks: ``[n_tasks, n_episodes, horizon]``
    :param gamma: discount factor of the returns
    :return: ``[n_tasks, n_episodes, horizon]`` baseline values, zero on padding
    """
    features = baseline_features(observations, masks)
    returns = discounted_returns(rewards, masks, gamma)
    coeffs = fit_linear_baseline(features, returns, masks)
    return th.einsum("bneh,bh->bne", features, coeffs) * masks
