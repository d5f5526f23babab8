"""A cheap task env without a batched implementation, for the parallel-sampling tests (importable by workers), and
the start of a Python process for the tests that watch one (Ctrl-C, child processes)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_meta.envs import TaskEnv

#: the repository root: a process started from it imports ``sb3_meta`` and ``tests`` from this checkout
ROOT = Path(__file__).resolve().parents[1]
#: a task whose first entry is at least this makes ``step`` raise (``set_task`` accepts tasks outside the box)
RAISE_AT = 100.0


class PointTaskEnv(TaskEnv):
    """
    A point pushed toward a 1D goal from a seeded random start; episodes end early when it gets close.

    :param max_episode_steps: horizon
    :param step_sleep: seconds each step sleeps (slow enough to interrupt sampling in the middle)
    :param end_distance: an episode ends when the point is closer than this to the goal (0: never)
    """

    def __init__(self, max_episode_steps: int = 10, step_sleep: float = 0.0, end_distance: float = 0.05) -> None:
        super().__init__(-1.0, 1.0, (1,))
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.max_episode_steps = max_episode_steps
        self.step_sleep = step_sleep
        self.end_distance = end_distance
        self._x = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._x = float(self.np_random.uniform(-1.0, 1.0))
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self._x, self.get_task()[0]])

    def step(self, action):
        goal = self.get_task()[0]
        if goal >= RAISE_AT:
            raise RuntimeError(f"PointTaskEnv was asked to fail (goal {goal})")
        if self.step_sleep:
            time.sleep(self.step_sleep)
        self._x += 0.1 * float(np.clip(action, -1.0, 1.0)[0]) + 0.01 * float(self.np_random.normal())
        distance = abs(self._x - goal)
        return self._obs(), -distance, bool(distance < self.end_distance), False, {}


@contextmanager
def python_process(*args: str, **popen_kwargs: Any) -> Iterator[subprocess.Popen]:
    """
    Run ``python *args`` from the repository root with one OpenMP thread, its output piped as text.

    :param args: the interpreter's arguments (a script's path, or ``-`` to read it from stdin)
    :param popen_kwargs: further arguments of ``subprocess.Popen`` (``stdin=subprocess.PIPE``...)
    :yield: the process; killed on leaving if it still runs, so that a failed assertion leaves no process behind
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [sys.executable, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen_kwargs
    )
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
