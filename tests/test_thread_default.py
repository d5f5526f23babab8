"""The algorithms' ``threads`` argument: adaptive by default, fixed or left alone on request, restored after learn."""

from __future__ import annotations

import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_meta import MAML
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.threads import AdaptiveThreads, has_adaptive_threads
from tests.conftest import SMALL, small_env


class ThreadsSeen(BaseCallback):
    """Torch's thread count at each rollout end (collection runs its policy on one thread of its own)."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[int] = []

    def _on_rollout_end(self) -> None:
        self.seen.append(th.get_num_threads())

    def _on_step(self) -> bool:
        return True


@pytest.fixture
def two_threads():
    before = th.get_num_threads()
    th.set_num_threads(2)
    yield
    th.set_num_threads(before)


def _learn(model: MAML, *callbacks: BaseCallback) -> None:
    model.learn(10**6, callback=[StopTrainingOnMaxIterations(2), *callbacks])


def test_the_default_is_adaptive_and_learn_restores_torchs_count(two_threads, monkeypatch):
    added: list[AdaptiveThreads] = []
    monkeypatch.setattr(
        AdaptiveThreads, "_on_training_start", lambda self: added.append(self) or setattr(self, "_share", _Busy())
    )
    model = MAML("MlpPolicy", small_env(), seed=0, **SMALL)
    assert model.threads == "auto"
    seen = ThreadsSeen()
    _learn(model, seen)
    assert len(added) == 1 and added[0].max_threads == 2
    assert set(seen.seen) == {1}  # one of the two cores busy with another process: one thread
    assert th.get_num_threads() == 2


class _Busy:
    """A CPU share where another process holds one core all the time."""

    def measure(self) -> float:
        return 1.0


def test_a_given_adaptive_callback_is_not_doubled(two_threads, monkeypatch):
    added: list[AdaptiveThreads] = []
    monkeypatch.setattr(
        AdaptiveThreads, "_on_training_start", lambda self: added.append(self) or setattr(self, "_share", _Busy())
    )
    _learn(MAML("MlpPolicy", small_env(), seed=0, **SMALL), AdaptiveThreads())
    assert len(added) == 1


def test_fixed_threads_hold_during_learn_only(two_threads):
    seen = ThreadsSeen()
    _learn(MAML("MlpPolicy", small_env(), seed=0, threads=1, **SMALL), seen)
    assert set(seen.seen) == {1} and th.get_num_threads() == 2


def test_none_leaves_torch_alone(two_threads):
    seen = ThreadsSeen()
    model = MAML("MlpPolicy", small_env(), seed=0, threads=None, **SMALL)
    _learn(model, seen)
    assert set(seen.seen) == {2}


def test_one_torch_thread_needs_no_adaptive_callback():
    # The test session runs on one thread (conftest): "auto" then has nothing to lower and adds nothing.
    seen = ThreadsSeen()
    _learn(MAML("MlpPolicy", small_env(), seed=0, **SMALL), seen)
    assert set(seen.seen) == {1}


def test_threads_are_saved_and_overridable_at_load(tmp_path):
    MAML("MlpPolicy", small_env(), seed=0, threads=1, **SMALL).save(tmp_path / "model.zip")
    assert MAML.load(tmp_path / "model.zip").threads == 1
    assert MAML.load(tmp_path / "model.zip", threads="auto").threads == "auto"


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "two", "AUTO"])
def test_bad_threads_are_named(threads):
    with pytest.raises(ValueError, match="threads must be an integer >= 1 .*'auto'"):
        MAML("MlpPolicy", small_env(), threads=threads, **SMALL)


def test_has_adaptive_threads_looks_inside_lists():
    assert has_adaptive_threads([ThreadsSeen(), [AdaptiveThreads()]])
    assert not has_adaptive_threads([ThreadsSeen()]) and not has_adaptive_threads(None)
