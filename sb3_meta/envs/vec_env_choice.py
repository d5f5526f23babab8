"""Choosing the vectorised env MAML collects with: the env's own batched implementation, the MuJoCo batch engine,
copies stepped in this process, or worker processes."""

from __future__ import annotations

import copy
import time
import warnings
from typing import Any

import gymnasium as gym

from sb3_meta.envs.subproc_task_vec_env import SubprocTaskVecEnv
from sb3_meta.envs.task_space import get_task_env
from sb3_meta.envs.vec_task_env import (
    TaskVecEnv,
    find_horizon,
    make_in_process_vec_env,
    steps_in_batches,
    wrappers_are_transparent,
)
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.system import available_cores

# An env step at least this long is worth worker processes for any env: their start-up (about a second) and one
# message per worker per step then cost little. MuJoCo envs (25-250 us a step) always qualify, since a pure-Python
# toy env under gymnasium's wrappers costs 10-50 us too and timing alone cannot tell them apart.
PARALLEL_MIN_STEP_S = 100e-6


def simulates_mujoco(env: gym.Env) -> bool:
    """:return: whether the unwrapped env steps a MuJoCo model (``env.unwrapped.model`` is a ``mujoco.MjModel``)"""
    return type(getattr(env.unwrapped, "model", None)).__module__.startswith("mujoco")


def measure_step_seconds(env: gym.Env, n_steps: int = 5, repeats: int = 5) -> float:
    """
    Time ``env.step`` on a copy of ``env`` with random actions.

    :param env: the env (left untouched)
    :param n_steps: steps per timing
    :param repeats: timings; the fastest counts, since other processes only ever slow a timing down
    :return: seconds per step (``env.step`` alone: the actions are drawn before and resets are not timed), or
        ``0.0`` if the env cannot be copied
    """
    try:
        probe = copy.deepcopy(env)
    except Exception:
        return 0.0
    try:
        probe.reset(seed=0)
        probe.action_space.seed(0)
        actions = [probe.action_space.sample() for _ in range(n_steps)]
        best = float("inf")
        for _ in range(repeats):
            elapsed = 0.0
            for action in actions:
                start = time.perf_counter()
                _, _, terminated, truncated, _ = probe.step(action)
                elapsed += time.perf_counter() - start
                if terminated or truncated:
                    probe.reset()
            best = min(best, elapsed / n_steps)
        return best
    finally:
        probe.close()


def make_task_vec_env(
    env: gym.Env,
    n_workers: int | None = None,
    vec_env_cls: type[TaskVecEnv] | None = None,
    vec_env_kwargs: dict[str, Any] | None = None,
) -> TaskVecEnv:
    """
    Build the vectorised env MAML collects with.

    - ``vec_env_cls`` given: ``vec_env_cls(env, horizon, **vec_env_kwargs)`` (with ``n_workers`` added for a
      :class:`~sb3_meta.envs.subproc_task_vec_env.SubprocTaskVecEnv` that does not set it);
    - else the env's own batched implementation when its wrappers change nothing (see ``_TRANSPARENT_WRAPPERS``),
      whatever ``n_workers`` says: it is faster than any number of processes;
    - else, for sb3-meta's MuJoCo task envs with transparent wrappers, the sub-envs as rows of one
      ``mujoco.batch.Batch`` on ``n_workers`` C threads
      (:class:`~sb3_meta.envs.mujoco.batch_vec_env.MujocoBatchTaskVecEnv`; ``None``: one per available core);
    - else ``n_workers=1``: copies stepped in this process (:func:`make_in_process_vec_env`: in batches with
      :class:`BatchStepTaskVecEnv` where the env has ``step_batch``, else one by one);
    - else ``n_workers > 1``: a :class:`~sb3_meta.envs.subproc_task_vec_env.SubprocTaskVecEnv` with that many
      workers, each stepping its slice as ``n_workers=1`` would;
    - else (``n_workers=None``): one worker per available core if there are several and the env is expensive:
      it steps a MuJoCo model (:func:`simulates_mujoco`) or one ``env.step`` (timed on a copy with
      :func:`measure_step_seconds`) takes at least ``PARALLEL_MIN_STEP_S``; sequential otherwise. The choice
      changes only the speed: seeded runs give the same episodes either way.

    :param env: a task env, possibly wrapped
    :param n_workers: the cores sampling uses: C threads for the MuJoCo task envs, worker processes for other envs
        without a batched implementation (``None``: automatic)
    :param vec_env_cls: a :class:`TaskVecEnv` class built as ``vec_env_cls(env, horizon, **vec_env_kwargs)``
    :param vec_env_kwargs: its extra arguments (also passed to the automatically chosen ``SubprocTaskVecEnv``)
    :return: the vectorised env
    :raises ValueError: for ``vec_env_kwargs`` that the chosen vectorised env would ignore (a batched
        implementation, the MuJoCo batch engine or ``n_workers=1``); where the automatic choice is in-process on this
        machine only, a warning says so instead
    """
    if n_workers is not None:
        check_count("n_workers", n_workers, why="or None to choose automatically")
    task_env = get_task_env(env)
    horizon = find_horizon(env)
    kwargs = dict(vec_env_kwargs or {})
    if vec_env_cls is not None:
        if n_workers is not None and issubclass(vec_env_cls, SubprocTaskVecEnv):
            kwargs.setdefault("n_workers", n_workers)
        return vec_env_cls(env, horizon, **kwargs)  # type: ignore[call-arg]  # the documented constructor signature
    make_batched = getattr(task_env, "make_vec_env", None)
    if callable(make_batched) and wrappers_are_transparent(env):
        _refuse_ignored(kwargs, f"{type(task_env).__name__} steps its own batched implementation")
        vec_env: TaskVecEnv = make_batched(horizon=horizon)
        return vec_env
    if getattr(type(env.unwrapped), "steps_in_mujoco_batch", False) and steps_in_batches(env):
        _refuse_ignored(kwargs, f"{type(task_env).__name__} steps in the mujoco.batch engine")
        # Imported here: mujoco is an optional extra.
        from sb3_meta.envs.mujoco.batch_vec_env import MujocoBatchTaskVecEnv

        return MujocoBatchTaskVecEnv(env, horizon, n_threads=n_workers)
    if n_workers is None:
        cores = available_cores()
        expensive = simulates_mujoco(env) or measure_step_seconds(env) >= PARALLEL_MIN_STEP_S
        n_workers = cores if cores > 1 and expensive else 1
        if n_workers == 1 and kwargs:
            # A warning, not an error: the choice depends on the machine, and on one with more cores (or for a
            # slower env) the same call takes worker processes, which use these kwargs as documented.
            warnings.warn(
                f"vec_env_kwargs {sorted(kwargs)} are ignored: sampling steps the sub-envs in this process on this "
                "machine (no worker processes); pass n_workers >= 2 to use them.",
                UserWarning,
                stacklevel=2,
            )
    elif n_workers == 1:
        _refuse_ignored(kwargs, "n_workers=1 steps the sub-envs in this process")
    if n_workers == 1:
        return make_in_process_vec_env(env, horizon)
    return SubprocTaskVecEnv(env, horizon, n_workers=n_workers, **kwargs)


def _refuse_ignored(vec_env_kwargs: dict[str, Any], reason: str) -> None:
    """:raises ValueError: naming ``vec_env_kwargs`` when there are any, since the vec env chosen takes none"""
    if vec_env_kwargs:
        raise ValueError(
            f"vec_env_kwargs {sorted(vec_env_kwargs)} would be ignored: {reason}, which takes none; drop them, "
            "or pass vec_env_cls=SubprocTaskVecEnv to collect with worker processes."
        )
