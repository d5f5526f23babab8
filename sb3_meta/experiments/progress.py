"""The progress display of a sweep: one line per change, with an ETA from the meta-iterations done so far."""

from __future__ import annotations

import pathlib
import time
from typing import TextIO

from sb3_meta.experiments.costs import estimate_hours
from sb3_meta.experiments.run_folder import iterations_done
from sb3_meta.experiments.sweep_config import SweepConfig, SweepRun


class Progress:
    """
    The progress display: one line per change, ``done/running/left``, failures, elapsed time and an ETA from the
    meta-iterations completed in this sweep so far.

    :param runs: the runs to do (finished ones excluded)
    :param output: the sweep folder
    :param cores: cores the sweep's runs use together (runs side by side x torch threads each), for the first ETA
    :param stream: where lines go
    """

    def __init__(self, sweep: SweepConfig, runs: list[SweepRun], output: pathlib.Path, cores: int, stream: TextIO) -> None:
        self.runs = runs
        self.output = output
        self.stream = stream
        self.total = len(runs)
        self.skipped = len(sweep.runs) - len(runs)
        self.done = 0
        self.failed: list[str] = []
        self.running: set[str] = set()
        self.start = time.perf_counter()
        self._start_iterations = self._iterations()
        self._last_line = ""
        # SECONDS_PER_ITERATION is per run on one thread; a run on t threads is about t times as fast (measured
        # for Navigation2D: 2.2 s on one thread with two runs side by side, 1.1 s on two threads alone).
        estimate = estimate_hours(sweep.runs[0].config.env, sweep.iterations, 1, cores)[0]
        self._prior_seconds = None if estimate is None else estimate * 3600 * self.total / max(len(sweep.runs), 1)

    def _iterations(self) -> int:
        return sum(iterations_done(self.output / run.relative_dir, run.config.iterations) for run in self.runs)

    def eta(self) -> float | None:
        """:return: seconds left, from this sweep's rate of meta-iterations (before any: the config's estimate)."""
        done = self._iterations() - self._start_iterations
        total = sum(run.config.iterations for run in self.runs)
        elapsed = time.perf_counter() - self.start
        if done > 0:
            return max(total - self._start_iterations - done, 0) * elapsed / done
        return None if self._prior_seconds is None else max(self._prior_seconds - elapsed, 0.0)

    def _eta_text(self, eta: float | None) -> str:
        if eta is None or self.done + len(self.failed) >= self.total:
            return ""
        if eta < 1.0 and self.running:
            # Every iteration is done; what is left is evaluation, which the iteration rate does not measure.
            return ", evaluating the last runs"
        return f", ETA {format_duration(eta)}"

    def update(self, force: bool = False) -> None:
        left = self.total - self.done - len(self.failed) - len(self.running)
        eta = self.eta()
        line = (
            f"[sweep] {self.done}/{self.total} done, {len(self.running)} running, {left} left"
            + (f", {len(self.failed)} failed" if self.failed else "")
            + (f" ({self.skipped} finished before)" if self.skipped else "")
            + f", elapsed {format_duration(time.perf_counter() - self.start)}"
            + self._eta_text(eta)
        )
        core = line.split(", elapsed")[0]
        if force or core != self._last_line:
            print(line, file=self.stream, flush=True)
            self._last_line = core


def format_duration(seconds: float) -> str:
    """:return: ``seconds`` as ``1h02m`` (an hour or more) or ``3m04s``."""
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"
