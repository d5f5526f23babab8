"""Callbacks for meta-training."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback, ProgressBarCallback


class MetaProgressBarCallback(ProgressBarCallback):
    """SB3's progress bar, advanced by the timesteps actually collected (MAML steps many sub-envs per call)."""

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start_timesteps = self.model.num_timesteps

    def _on_step(self) -> bool:
        self.pbar.update(self.model.num_timesteps - self._start_timesteps - self.pbar.n)
        return True


class StopTrainingOnMaxIterations(BaseCallback):
    """
    Stop ``learn`` after ``max_iterations`` meta-iterations of this ``learn`` call (timesteps per iteration vary
    when episodes end early, so a timestep budget alone does not fix the iteration count).

    :param max_iterations: meta-iterations to run
    :param verbose: 1 prints when training stops
    """

    def __init__(self, max_iterations: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if max_iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {max_iterations}.")
        self.max_iterations = max_iterations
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
