"""Shared set-up of the benchmark scripts: the command line (``--threads``, ``--seed``), the Navigation2D and preset
models, machine description, tables and FLOP counting."""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import statistics
import sys
from typing import Any

import gymnasium as gym
import torch as th
from threadpoolctl import threadpool_info
from torch.utils.flop_counter import FlopCounterMode

import sb3_meta

#: ``benchmarks/results/``, wherever a script is run from (``python benchmarks/x.py`` or ``cd benchmarks && python x.py``)
RESULTS = pathlib.Path(__file__).resolve().parent / "results"
NAVIGATION = "sb3_meta/Navigation2D-v0"


def make_parser(
    description: str | None, threads: int | None = 2, threads_help: str = "torch threads", seed: int | None = None
) -> argparse.ArgumentParser:
    """
    :param description: the script's docstring, which ``--help`` prints as written
    :param threads: the default of ``--threads``, which :func:`parse` gives torch (``None``: no ``--threads``)
    :param threads_help: its help text
    :param seed: the default of ``--seed`` (``None``: no ``--seed``)
    :return: the script's parser, to which it adds its own arguments
    """
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    if threads is not None:
        parser.add_argument("--threads", type=int, default=threads, help=threads_help)
    if seed is not None:
        parser.add_argument("--seed", type=int, default=seed)
    return parser


def parse(parser: argparse.ArgumentParser) -> argparse.Namespace:
    """:return: the command line's arguments, torch's threads set to ``--threads`` where the parser has it"""
    args = parser.parse_args()
    if getattr(args, "threads", None) is not None:
        if args.threads < 1:
            parser.error(f"--threads must be at least 1, not {args.threads}")
        th.set_num_threads(args.threads)
    return args


def navigation_maml(seed: int = 0, env: str | gym.Env = NAVIGATION, **kwargs: Any) -> sb3_meta.MAML:
    """
    :param env: the env (default Navigation2D with its default task box)
    :param kwargs: other :class:`~sb3_meta.MAML` arguments (default: the reference settings)
    :return: MAML-TRPO with an MLP policy on the CPU; it leaves torch's threads alone (``threads=None``, not MAML's
        ``"auto"``), so that a script's ``--threads`` holds for the timings and runs are bitwise reproducible
    """
    return sb3_meta.MAML("MlpPolicy", env, seed=seed, **{"device": "cpu", "threads": None, **kwargs})


def preset_maml(env_id: str, seed: int = 0, **kwargs: Any) -> sb3_meta.MAML:
    """
    :param env_id: an env id with a preset (:mod:`sb3_meta.presets`)
    :param kwargs: :class:`~sb3_meta.MAML` arguments over the preset's
    :return: :meth:`~sb3_meta.MAML.from_preset`'s model on the CPU, torch's threads left alone as by
        :func:`navigation_maml`
    """
    return sb3_meta.MAML.from_preset(env_id, seed=seed, **{"device": "cpu", "threads": None, **kwargs})


def run_iterations(model: sb3_meta.MAML, iterations: int) -> None:
    """Run exactly ``iterations`` meta-iterations (the timesteps of one vary with the episodes that end early)."""
    for _ in range(iterations):
        model.learn(total_timesteps=1, reset_num_timesteps=False)


def machine_line() -> str:
    """:return: cores, torch threads, python and torch versions, and numpy's BLAS with the kernels it picked (an
    ``OPENBLAS_CORETYPE`` in the environment can choose older ones: this machine sets ``Haswell``, whose syrk is
    about 1.6x slower here than the ``SkylakeX`` kernels OpenBLAS picks on its own)."""
    blas = next((info for info in threadpool_info() if info["user_api"] == "blas" and "numpy" in info["filepath"]), None)
    kernels = f", numpy BLAS {blas['internal_api']} {blas['version']} ({blas.get('architecture')})" if blas else ""
    return (
        f"machine: {os.cpu_count()} cores, torch threads {th.get_num_threads()}, python {platform.python_version()}, "
        f"torch {th.__version__}, {platform.processor() or platform.machine()}{kernels}"
    )


def command_line() -> str:
    return "command: python " + " ".join(sys.argv)


def median_range(values: list[float], fmt: str = "{:.3f}") -> str:
    """:return: ``median (min-max)`` of ``values``."""
    return f"{fmt.format(statistics.median(values))} ({fmt.format(min(values))}-{fmt.format(max(values))})"


def table_lines(headers: list[str], rows: list[list[str]]) -> list[str]:
    """:return: the lines of a plain-text table, columns padded to their widest cell"""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    lines = [" | ".join(h.ljust(w) for h, w in zip(headers, widths)), "-+-".join("-" * w for w in widths)]
    return lines + [" | ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]


def print_table(headers: list[str], rows: list[list[str]]) -> None:
    print("\n".join(table_lines(headers, rows)))


def cpu_times() -> list[int]:
    """:return: the machine's cumulative CPU times (``/proc/stat``: user, nice, system, idle, iowait, irq, softirq,
    steal), empty where there is no ``/proc/stat``"""
    try:
        with open("/proc/stat") as stat:
            return [int(value) for value in stat.readline().split()[1:9]]
    except OSError:
        return []


def busy_and_stolen(before: list[int], after: list[int]) -> str:
    """:return: how busy the machine's cores were between two :func:`cpu_times`, and what share the host stole"""
    if not before or not after:
        return "cpu times: not available"
    delta = [b - a for a, b in zip(before, after)]
    total = max(sum(delta), 1)
    busy = total - delta[3] - delta[4]
    return f"cores busy {100 * busy / total:.0f}% of the time, stolen by the host {100 * delta[7] / total:.1f}%"


def _inplace_baddbmm_flops(self_shape, a_shape, b_shape, out_shape=None, **kwargs) -> int:
    return 2 * a_shape[0] * a_shape[1] * a_shape[2] * b_shape[2]


def flop_counter() -> FlopCounterMode:
    """:return: torch's ``FlopCounterMode`` that also counts the in-place ``baddbmm_`` (torch's counts only ``baddbmm``)."""
    return FlopCounterMode(display=False, custom_mapping={th.ops.aten.baddbmm_: _inplace_baddbmm_flops})
