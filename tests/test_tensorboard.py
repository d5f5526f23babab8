"""Adapted from SB3's tests/test_tensorboard.py."""

import pytest

from sb3_meta import MAML
from tests.conftest import small_env

pytest.importorskip("tensorboard")


def test_tensorboard_run_naming(tmp_path):
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2, seed=0, tensorboard_log=str(tmp_path))
    model.learn(50)
    model.learn(50, tb_log_name="custom")
    model.learn(50, reset_num_timesteps=False)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["MAML_1", "custom_1"]  # reset_num_timesteps=False continues the latest MAML run
    assert any(f.name.startswith("events.out.tfevents") for f in (tmp_path / "MAML_1").iterdir())
