"""Torch threads that follow the cores other processes leave free.

Torch's CPU kernels split work over OpenMP threads that wait for each other at the end of every parallel region.
When another process holds one of two cores, one of the two threads is descheduled for a whole time slice at a
time while the other spins at the barrier, and a Navigation2D meta-iteration takes 3-6 times as long as on one
thread (DESIGN.md, section 8). The fix is to use only the cores that are free: :class:`AdaptiveThreads` measures,
over each meta-iteration, how much CPU time the other processes of the machine took, and sets the thread count of
the next iteration to the cores they left.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sb3_meta.utils.checks import check_count
from sb3_meta.utils.system import available_cores


def _machine_busy_seconds() -> float | None:
    """:return: CPU seconds all processes have used since boot (``/proc/stat``), ``None`` where there is none"""
    try:
        with open("/proc/stat") as stat:
            fields = [int(value) for value in stat.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = fields
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def _own_seconds() -> float:
    times = os.times()
    return times.user + times.system


def threads_for_free_cores(others_busy_cores: float, cores: int, max_threads: int) -> int:
    """
    :param others_busy_cores: how many cores the other processes kept busy on average (0: none)
    :param cores: the cores this process may run on
    :param max_threads: the most threads to use
    :return: the threads for the cores left free: at least 1, and a core counts as taken once others hold a
        quarter of it (a thread sharing a core stalls the others at every barrier)
    """
    taken = max(0, math.ceil(others_busy_cores - 0.25))
    return max(1, min(max_threads, cores - taken))


@contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """
    Run the block with ``threads`` torch threads, then restore the count it had.

    :param threads: the thread count inside the block
    """
    before = th.get_num_threads()
    if threads != before:
        th.set_num_threads(threads)
    try:
        yield
    finally:
        if th.get_num_threads() != before:
            th.set_num_threads(before)


class CpuShare:
    """The average number of cores other processes kept busy since the previous :meth:`measure` (Linux)."""

    def __init__(self) -> None:
        self._last = (_machine_busy_seconds(), _own_seconds(), time.monotonic())

    def measure(self) -> float | None:
        """:return: cores busy with other processes since the last call (``None`` without ``/proc/stat``)"""
        machine, own, now = _machine_busy_seconds(), _own_seconds(), time.monotonic()
        last_machine, last_own, last_time = self._last
        self._last = (machine, own, now)
        if machine is None or last_machine is None or now - last_time <= 0:
            return None
        return max(0.0, (machine - last_machine) - (own - last_own)) / (now - last_time)


class AdaptiveThreads(BaseCallback):
    """
    Set torch's thread count before each meta-iteration to the cores that other processes left free during the
    previous one (measured from ``/proc/stat`` and this process's own CPU time; a short probe before the first).
    On a quiet machine that is every core (up to ``max_threads``); with one of two cores busy, one thread.

    Thread counts change floating-point rounding, so a run with adaptive threads is not bitwise reproducible; fix
    the threads (``torch.set_num_threads(1)``) where that matters.

    :param max_threads: the most threads to use (default: the cores this process may run on)
    :param probe_seconds: how long to watch the machine before the first iteration
    :param verbose: 1 prints each change of the thread count
    """

    def __init__(self, max_threads: int | None = None, probe_seconds: float = 0.3, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.cores = available_cores()
        if max_threads is not None:
            check_count("max_threads", max_threads, owner=type(self).__name__, why="or None for every core")
        self.max_threads = max_threads or self.cores
        self.probe_seconds = probe_seconds
        #: the thread count of each meta-iteration so far
        self.history: list[int] = []

    def _on_training_start(self) -> None:
        self._share = CpuShare()
        time.sleep(self.probe_seconds)

    def _on_rollout_start(self) -> None:
        others = self._share.measure()
        threads = th.get_num_threads() if others is None else threads_for_free_cores(others, self.cores, self.max_threads)
        if threads != th.get_num_threads():
            th.set_num_threads(threads)
            if self.verbose:
                print(f"AdaptiveThreads: other processes used {others:.1f} of {self.cores} cores; torch threads -> {threads}")
        self.history.append(threads)

    def _on_step(self) -> bool:
        return True


def check_threads(threads: Any) -> None:
    """:raises ValueError: unless ``threads`` is ``"auto"``, ``None`` or a count ``>= 1`` (an algorithm's ``threads``)"""
    if threads is None or threads == "auto":
        return
    check_count(
        "threads", threads, why="fixed torch threads; or 'auto' to follow the free cores, None to leave torch's setting"
    )


def has_adaptive_threads(callback: Any) -> bool:
    """:return: whether ``callback`` (one, a list or a :class:`CallbackList`) holds an :class:`AdaptiveThreads`"""
    if isinstance(callback, AdaptiveThreads):
        return True
    if isinstance(callback, CallbackList):
        return any(has_adaptive_threads(inner) for inner in callback.callbacks)
    if isinstance(callback, list):
        return any(has_adaptive_threads(inner) for inner in callback)
    return False
