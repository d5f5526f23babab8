"""Shared helpers of the benchmark scripts: machine description and table printing."""

from __future__ import annotations

import os
import pathlib
import platform
import statistics
import sys

import torch as th
from torch.utils.flop_counter import FlopCounterMode

#: ``benchmarks/results/``, wherever a script is run from (``python benchmarks/x.py`` or ``cd benchmarks && python x.py``)
RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def machine_line() -> str:
    """:return: cores, torch threads, python and torch versions."""
    return (
        f"machine: {os.cpu_count()} cores, torch threads {th.get_num_threads()}, python {platform.python_version()}, "
        f"torch {th.__version__}, {platform.processor() or platform.machine()}"
    )


def command_line() -> str:
    return "command: python " + " ".join(sys.argv)


def median_range(values: list[float], fmt: str = "{:.3f}") -> str:
    """:return: ``median (min-max)`` of ``values``."""
    return f"{fmt.format(statistics.median(values))} ({fmt.format(min(values))}-{fmt.format(max(values))})"


def print_table(headers: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    print(" | ".join(h.ljust(w) for h, w in zip(headers, widths)))
    print("-+-".join("-" * w for w in widths))
    for row in rows:
        print(" | ".join(c.ljust(w) for c, w in zip(row, widths)))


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
