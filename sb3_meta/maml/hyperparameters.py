"""Validation of MAML's hyperparameters, at construction and when ``MAML.load`` overrides them."""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_meta.envs.vec_task_env import TaskVecEnv
from sb3_meta.utils.checks import check_bool, check_count, check_finite_number, is_integer

#: the least value of each count
COUNTS = {"meta_batch_size": 1, "fast_batch_size": 1, "n_inner_steps": 0, "cg_max_steps": 1, "line_search_max_iter": 1}
#: switches, which must be real booleans: a string such as "false" would be truthy
SWITCHES = ("first_order", "normalize_advantage")


def check_hyperparameters(values: dict[str, Any]) -> None:
    """
    :param values: MAML's hyperparameters by name (those given are checked)
    :raises ValueError: naming the first one out of its range or of the wrong type
    """
    for name, least in COUNTS.items():
        if name in values:
            check_count(name, values[name], least)
    for name in SWITCHES:
        if name in values:
            check_bool(name, values[name])
    for name in ("fast_lr", "target_kl"):
        if name in values:
            check_finite_number(name, values[name], above=0)
    for name in ("gamma", "gae_lambda"):
        if name in values and not 0.0 <= check_finite_number(name, values[name]) <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {values[name]!r}.")
    if "cg_damping" in values and not check_finite_number("cg_damping", values["cg_damping"]) >= 0:
        raise ValueError(f"cg_damping must be >= 0, got {values['cg_damping']!r}.")
    factor = values.get("line_search_shrinking_factor")
    if factor is not None and not 0.0 < check_finite_number("line_search_shrinking_factor", factor) < 1.0:
        raise ValueError(f"line_search_shrinking_factor must lie in (0, 1), got {factor!r}.")


def check_setup(seed: Any, device: Any, vec_env_cls: Any) -> None:
    """:raises ValueError: for a seed numpy cannot take, a device torch does not know, or a collector class that is not one"""
    if seed is not None and not (is_integer(seed) and 0 <= seed < 2**32):
        raise ValueError(f"seed must be None or an integer in [0, 2**32 - 1], got {seed!r}.")
    if device != "auto":
        try:
            th.device(device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be 'auto', 'cpu', 'cuda', 'cuda:N' or a torch.device, got {device!r}.") from None
    if vec_env_cls is not None and not (isinstance(vec_env_cls, type) and issubclass(vec_env_cls, TaskVecEnv)):
        raise ValueError(
            f"vec_env_cls must be a TaskVecEnv subclass such as SubprocTaskVecEnv (or None to choose), got {vec_env_cls!r}."
        )
