"""Callbacks for meta-training."""

from __future__ import annotations

import pathlib
import re
import time
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, ProgressBarCallback

from sb3_meta.utils.checks import check_count


def _meta_iterations(model: Any) -> int:
    """:return: the meta-iterations done by ``model`` (a MAML, which ``common/`` must not import)"""
    return int(model.n_iterations)


class MetaProgressBarCallback(ProgressBarCallback):
    """
    SB3's progress bar, advanced by the timesteps actually collected (MAML steps many sub-envs per call), showing
    the meta-iteration and its post-adaptation return. Iterations collect fewer timesteps than the maximum when
    episodes end early, so the bar is filled when ``learn`` ends (and never runs past 100%).
    """

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start_timesteps = self.model.num_timesteps

    def _on_step(self) -> bool:
        collected = min(self.model.num_timesteps - self._start_timesteps, self.pbar.total)
        self.pbar.update(collected - self.pbar.n)
        return True

    def _on_rollout_end(self) -> None:
        post = self.locals.get("post_episodes")
        if post is not None:
            post_return = post.episode_returns().mean().item()
            self.pbar.set_description(f"iteration {_meta_iterations(self.model) + 1}, post-adaptation {post_return:.2f} ")

    def _on_training_end(self) -> None:
        self.pbar.update(self.pbar.total - self.pbar.n)
        super()._on_training_end()


class IterationPrinter(BaseCallback):
    """
    One compact line every ``print_freq`` meta-iterations: iteration, post- and pre-adaptation returns, seconds per
    iteration (what ``sb3-meta train`` prints instead of SB3's table).

    :param print_freq: meta-iterations between lines (the last iteration of a ``learn`` is always printed)
    :param max_iterations: the planned number of iterations, shown as ``iteration k/max`` (``None``: not shown)
    """

    def __init__(self, print_freq: int = 10, max_iterations: int | None = None) -> None:
        super().__init__(verbose=1)
        self.print_freq = check_count("print_freq", print_freq, why="meta-iterations")
        self.max_iterations = max_iterations
        #: ``(iteration, pre_return, post_return)`` of the latest iteration whose episodes were collected
        self.last: tuple[int, float, float] | None = None
        self._printed = 0

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._start_iteration = _meta_iterations(self.model)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        pre, post = self.locals["pre_episodes"], self.locals["post_episodes"]
        self.last = (
            _meta_iterations(self.model) + 1,
            pre.episode_returns().mean().item(),
            post.episode_returns().mean().item(),
        )

    def _on_rollout_start(self) -> None:
        # The previous iteration is complete (its TRPO step taken) when the next one starts.
        done = _meta_iterations(self.model) - self._start_iteration
        if done > 0 and (done % self.print_freq == 0 or _meta_iterations(self.model) == self.max_iterations):
            self._print_last()

    def _on_training_end(self) -> None:
        self._print_last()

    def _print_last(self) -> None:
        if self.last is None or self.last[0] != _meta_iterations(self.model) or self.last[0] == self._printed:
            return
        iteration, pre, post = self.last
        of = f"/{self.max_iterations}" if self.max_iterations is not None else ""
        seconds = (time.perf_counter() - self._start) / max(iteration - self._start_iteration, 1)
        print(f"iteration {iteration}{of}  post-adaptation {post:9.2f}  pre-adaptation {pre:9.2f}  {seconds:6.2f} s/iteration")
        self._printed = iteration


class StopTrainingOnMaxIterations(BaseCallback):
    """
    Stop ``learn`` after ``max_iterations`` meta-iterations of this ``learn`` call (timesteps per iteration vary
    when episodes end early, so a timestep budget alone does not fix the iteration count).

    :param max_iterations: meta-iterations to run
    :param verbose: 1 prints when training stops
    """

    def __init__(self, max_iterations: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.max_iterations = check_count("max_iterations", max_iterations)
        self.n_iterations = 0

    def _on_training_start(self) -> None:
        self.n_iterations = 0

    def _on_rollout_end(self) -> None:
        self.n_iterations += 1

    def _on_step(self) -> bool:
        if self.n_iterations >= self.max_iterations:
            if self.verbose:
                print(f"Stopping training after {self.n_iterations} meta-iterations")
            return False
        return True


class MetaCheckpointCallback(BaseCallback):
    """
    Save the model every ``save_freq`` meta-iterations, at iteration boundaries (after the TRPO step, before the next
    tasks are drawn), so that each checkpoint is an exact resume point: ``MAML.load(path, env=...)`` then ``learn(...,
    reset_num_timesteps=False)`` goes on as if training had never stopped. Files are written atomically as
    ``{save_path}/{name_prefix}_{iterations}_iterations.zip``; only the newest ``keep_last`` are kept.

    :param save_freq: meta-iterations between checkpoints
    :param save_path: folder of the checkpoints
    :param name_prefix: file name prefix
    :param keep_last: checkpoints to keep (``None``: all)
    :param verbose: 2 prints each save
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str | pathlib.Path,
        name_prefix: str = "maml",
        keep_last: int | None = 2,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.save_freq = check_count("save_freq", save_freq, why="meta-iterations")
        if keep_last is not None:
            check_count("keep_last", keep_last, why="or None to keep all")
        self.save_path = pathlib.Path(save_path)
        self.name_prefix = name_prefix
        self.keep_last = keep_last
        self._last_saved: int | None = None

    def _init_callback(self) -> None:
        self.save_path.mkdir(parents=True, exist_ok=True)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._save_if_due()

    def _on_training_end(self) -> None:
        self._save_if_due()

    def _save_if_due(self) -> None:
        iterations = _meta_iterations(self.model)
        if iterations == 0 or iterations % self.save_freq != 0 or iterations == self._last_saved:
            return
        path = self.save_path / f"{self.name_prefix}_{iterations}_iterations.zip"
        self.model.save(path)
        self._last_saved = iterations
        if self.verbose >= 2:
            print(f"Saving model checkpoint to {path}")
        if self.keep_last is not None:
            for old in list_checkpoints(self.save_path, self.name_prefix)[: -self.keep_last]:
                old.unlink(missing_ok=True)


def list_checkpoints(save_path: str | pathlib.Path, name_prefix: str = "maml") -> list[pathlib.Path]:
    """:return: the checkpoints :class:`MetaCheckpointCallback` wrote in ``save_path``, oldest first."""
    pattern = re.compile(rf"{re.escape(name_prefix)}_(\d+)_iterations\.zip")
    found = []
    for path in pathlib.Path(save_path).glob(f"{name_prefix}_*_iterations.zip"):
        match = pattern.fullmatch(path.name)
        if match:
            found.append((int(match.group(1)), path))
    return [path for _, path in sorted(found)]
