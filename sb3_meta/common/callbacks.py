"""Callbacks for meta-training."""

from __future__ import annotations

from stable_baselines3.common.callbacks import ProgressBarCallback


class MetaProgressBarCallback(ProgressBarCallback):
    """SB3's progress bar, advanced by the timesteps actually collected (MAML steps many sub-envs per call)."""

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start_timesteps = self.model.num_timesteps

    def _on_step(self) -> bool:
        self.pbar.update(self.model.num_timesteps - self._start_timesteps - self.pbar.n)
        return True
