"""What this machine lets the process use."""

from __future__ import annotations

import os


def available_cores() -> int:
    """:return: the CPU cores this process may run on (its affinity on Linux, all cores elsewhere)"""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1
