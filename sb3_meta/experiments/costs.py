"""What experiments cost: measured seconds per meta-iteration per env, and the estimated hours of a grid (``--list``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sb3_meta.experiments.config import RunConfig, read_config_file
from sb3_meta.experiments.sweep_config import list_sweep_configs, resolve_config
from sb3_meta.utils.system import available_cores

#: seconds per meta-iteration of one run on one torch thread, per env, and where the figure comes from (``--list``)
SECONDS_PER_ITERATION: dict[str, tuple[float, str]] = {
    "sb3_meta/Navigation2D-v0": (
        2.2,
        "Navigation2D: measured, the navigation-uniform sweep on this 2-core machine, two runs side by side with "
        "one torch thread each: 383-523 s per run of 200 iterations and the 81-goal evaluation when nothing else ran "
        "(one run alone on two threads: about 1.1 s per iteration, the same throughput)",
    ),
    "sb3_meta/HalfCheetahDirection-v0": (
        5.0,
        "HalfCheetahDirection: as HalfCheetahVelocity measured (the same physics, batch sizes and episode lengths)",
    ),
    "sb3_meta/HalfCheetahVelocity-v0": (
        5.0,
        "HalfCheetahVelocity: measured by benchmarks/mujoco_costs.py on mujoco 4.2 (uniform and Meta-ADR side by side on "
        "this 2-core machine, one torch thread and one physics thread each, nothing else running, 2026-12-24): median "
        "5.0 s over their first 3 iterations (160,000 steps each; the table of 2026-12-17 on mujoco 4.0.1 said 11.5); "
        "joint-training (pretrained) runs collect one phase and cost less",
    ),
    "sb3_meta/AntVelocity-v0": (
        30.0,
        "AntVelocity: measured by the paper-mujoco sweep itself (benchmarks/sweep_pace.py, 2026-12-25): median 30 s "
        "(quartiles 23-42) over 1,458 iterations of 8 runs, two side by side with one torch thread each, 160,000 steps "
        "an iteration, the machine shared with other work at times; on a quiet machine benchmarks/mujoco_costs.py "
        "measured 23.0 s (21-24) over the first 3 iterations (mujoco 4.0.1: 40.5); evaluation not counted",
    ),
    "sb3_meta/AntDirection-v0": (23.0, "AntDirection: as AntVelocity measured (the same Ant physics and batch sizes)"),
    "sb3_meta/AntNavigation-v0": (
        24.5,
        "AntNavigation: measured by benchmarks/mujoco_costs.py as HalfCheetahVelocity: median 24.5 s (22-28); the "
        "841-goal evaluation (3.4 million steps, about 8 minutes per run) not counted",
    ),
    "sb3_meta/HumanoidDirection-v0": (
        16.0,
        "HumanoidDirection: measured by benchmarks/mujoco_costs.py as HalfCheetahVelocity: median 16.0 s (14-23) over "
        "the first 3 iterations, about 53,000 steps each as an untrained humanoid falls early (mujoco 4.0.1: 40); a "
        "policy that keeps it up collects up to 160,000 steps, which would cost up to about twice as much",
    ),
    "sb3_meta/MetaWorld-reach-v3": (
        31.0,
        "MetaWorld-reach-v3: measured at metaworld-ml1's settings (10 tasks x 5 episodes x 500 steps, the (256, 256) "
        "preset policy, one torch thread, sub-envs in the run's process) on this 2-core machine while another sweep held "
        "both cores: 31 s (sampling 19 s, TRPO step 11 s); pretrained runs about 17 s; the ML1 evaluation not counted",
    ),
    "sb3_meta/MetaWorld-push-v3": (
        76.0,
        "MetaWorld-push-v3: measured as MetaWorld-reach-v3: 76 s (sampling 64 s: push's reward code is slower)",
    ),
}


def estimate_hours(env: str, iterations: int, cpus_per_run: int = 1, cores: int | None = None) -> tuple[float | None, str]:
    """
    :param env: the env id of the runs
    :param iterations: meta-iterations of all runs together
    :param cpus_per_run: cores one run uses
    :param cores: cores running runs side by side (default: this machine's)
    :return: estimated wall-clock hours (``None`` for an env with no measurement in :data:`SECONDS_PER_ITERATION`)
        and where the seconds per iteration come from; evaluation and start-up are not counted
    """
    cores = cores or available_cores()
    if env not in SECONDS_PER_ITERATION:
        return None, f"no measured seconds per iteration for {env}"
    seconds, where = SECONDS_PER_ITERATION[env]
    return iterations * seconds / max(cores // cpus_per_run, 1) / 3600, f"{seconds} s/iteration: {where}"


def cluster_hours(row: dict[str, Any], machines: int, cores: int) -> float | None:
    """
    Wall-clock hours of a sweep (a :func:`describe_sweeps` row) on ``machines`` machines of ``cores`` cores each
    (Ray, one trial per ``cpus_per_run`` cores): its core-hours spread over every core, but never less than its
    longest run, which no number of machines shortens.

    :return: the hours, ``None`` where a family has no measured cost
    """
    if row["core_hours"] is None:
        return None
    slots = machines * max(cores // row["cpus_per_run"], 1)
    return max(row["core_hours"] / (slots * row["cpus_per_run"]), row["longest_run_hours"])


def describe_sweeps(names: Sequence[str] | None = None, cores: int | None = None) -> list[dict[str, Any]]:
    """
    Size of package experiment configs, read without checking their runs (which would build every env).

    :return: per config: name, runs, iterations, env, estimated hours here and their basis, core-hours, the longest
        run's hours, cores per run, description
    """
    rows = []
    for name in names or list_sweep_configs():
        path = resolve_config(name)
        data = read_config_file(path)
        base = data.get("base", {})
        cpus = int((data.get("resources") or {}).get("cpus_per_run", 1))
        per_env: dict[str, int] = {}  # the grid's iterations by env (a distribution may name its own env, seeds, iterations)
        runs, longest = 0, 0.0
        for distribution in data.get("distributions", []):
            env = str(distribution.get("env", base.get("env", RunConfig.env)))
            n_runs = len(data.get("samplers", [])) * len(distribution.get("seeds", data.get("seeds", [])))
            runs += n_runs
            n_iterations = int(distribution.get("iterations", base.get("iterations", RunConfig.iterations)))
            per_env[env] = per_env.get(env, 0) + n_runs * n_iterations
            seconds = SECONDS_PER_ITERATION.get(env, (math.nan, ""))[0]
            longest = max(longest, n_iterations * seconds / cpus / 3600)
        iterations = sum(per_env.values())
        estimates = [estimate_hours(env, n, cpus, cores) for env, n in per_env.items()]
        known = [hours for hours, _ in estimates if hours is not None]
        hours = sum(known) if len(known) == len(estimates) else None
        rows.append(
            {
                "name": str(data.get("name", path.stem)),
                "runs": runs,
                "iterations": iterations,
                "env": ", ".join(per_env) or str(base.get("env", RunConfig.env)),
                "hours": hours,
                # one run per core, as the per-iteration seconds were measured: the CPU cost anywhere
                "core_hours": None
                if hours is None
                else sum(n * SECONDS_PER_ITERATION[e][0] for e, n in per_env.items()) / 3600,
                "longest_run_hours": None if hours is None else longest,
                "cpus_per_run": cpus,
                "basis": "; ".join(dict.fromkeys(basis for _, basis in estimates)),
                "description": str(data.get("description", "")).strip(),
            }
        )
    return rows
