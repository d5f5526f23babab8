"""What this machine lets the process use."""

from __future__ import annotations

import os


def allowed_cores() -> list[int] | None:
    """:return: the ids of the CPU cores this process may run on, sorted (``None`` where the OS does not say: not Linux)"""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return None


def available_cores() -> int:
    """:return: the CPU cores this process may run on (its affinity on Linux, all cores elsewhere)"""
    cores = allowed_cores()
    return len(cores) if cores is not None else os.cpu_count() or 1
