"""Reptile's meta-update direction, as a pure function."""

from __future__ import annotations

import torch as th

from sb3_meta.common.type_aliases import Params


def reptile_direction(theta: Params, adapted: list[Params]) -> Params:
    """
    ``mean_i (theta_i - theta)``: Reptile moves the meta-parameters by ``epsilon`` times this (Nichol et al., 2018,
    Algorithm 2, the batched version); its negative is the meta-gradient an optimizer steps on.

    :param theta: the meta-parameters, by name
    :param adapted: each task's adapted parameters, with the same names and shapes
    :return: the direction, by name
    :raises ValueError: with no adapted parameters, or parameters whose names differ from ``theta``'s
    """
    if not adapted:
        raise ValueError("reptile_direction needs the adapted parameters of at least one task.")
    for params in adapted:
        if set(params) != set(theta):
            raise ValueError(f"Adapted parameters {sorted(params)} do not match the meta-parameters {sorted(theta)}.")
    return {name: th.stack([params[name] for params in adapted]).mean(dim=0) - value for name, value in theta.items()}
