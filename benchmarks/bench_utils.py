"""Shared helpers of the benchmark scripts: machine description and table printing."""

from __future__ import annotations

import os
import platform
import statistics
import sys

import torch as th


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
