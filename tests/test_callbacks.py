"""Adapted from SB3's tests/test_callbacks.py."""

from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from sb3_meta import MAML
from sb3_meta.common.callbacks import MetaProgressBarCallback, StopTrainingOnMaxIterations
from tests.conftest import small_env


class Recorder(BaseCallback):
    def __init__(self, stop_after=None):
        super().__init__()
        self.stop_after = stop_after
        self.events = []

    def _on_training_start(self):
        self.events.append("training_start")

    def _on_rollout_start(self):
        self.events.append("rollout_start")

    def _on_rollout_end(self):
        self.events.append("rollout_end")

    def _on_step(self):
        return self.stop_after is None or self.n_calls < self.stop_after

    def _on_training_end(self):
        self.events.append("training_end")


def test_n_calls_equals_num_timesteps_with_one_sub_env():
    model = MAML("MlpPolicy", small_env(), meta_batch_size=1, fast_batch_size=1, seed=0)
    callback = Recorder()
    model.learn(45, callback=callback)
    assert callback.n_calls == model.num_timesteps >= 45
    assert callback.events[0] == "training_start" and callback.events[-1] == "training_end"
    assert callback.events.count("rollout_start") == callback.events.count("rollout_end") >= 1


def test_callback_can_cancel_training():
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2, seed=0)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    callback = Recorder(stop_after=5)
    model.learn(10_000, callback=callback)
    assert callback.n_calls == 5
    # The cancelled iteration's 5 x 4 steps (2 tasks x 2 episodes stepped together) are rolled back with it, as its
    # random numbers are: a run resumed from here counts them again, once.
    assert model.num_timesteps == 0
    assert all((before[k] == v).all() for k, v in model.policy.state_dict().items())  # no update happened


def test_stop_after_iterations_and_checkpoint(tmp_path):
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2, seed=0)
    stopper = StopTrainingOnMaxIterations(3)
    model.learn(10**9, callback=[stopper, CheckpointCallback(save_freq=50, save_path=str(tmp_path))])
    assert model.n_iterations == 3
    assert any(p.suffix == ".zip" for p in tmp_path.iterdir())


def test_progress_bar_counts_timesteps(capsys):
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2, seed=0)
    bar = MetaProgressBarCallback()
    seen = []

    class Watch(BaseCallback):
        def _on_step(self):
            seen.append((bar.pbar.n, self.model.num_timesteps))
            return True

    model.learn(100, callback=[bar, Watch()])
    assert model.num_timesteps >= 100 and len(seen) > 10
    # The bar advances by the timesteps collected (all sub-envs of a step), not by one per call, and ends full.
    assert all(n == timesteps for n, timesteps in seen if timesteps <= 100)
    assert bar.pbar.n == bar.pbar.total == 100
