"""MAML.from_preset: a family's preset model in one line, the same one the CLI and the sweeps build."""

from __future__ import annotations

import pytest
import torch as th

from sb3_meta import MAML, MetaADR
from sb3_meta.envs.task_space import get_task_env
from sb3_meta.experiments.config import RunConfig
from sb3_meta.samplers.choice import Choice


def test_the_preset_fills_maml_env_and_sampler_settings():
    model = MAML.from_preset("sb3_meta/HalfCheetahDirection-v0", seed=0)
    assert (model.meta_batch_size, model.fast_batch_size) == (40, 20)
    assert isinstance(model.sampler, Choice)
    assert model.env_kwargs["action_scale"] == 10.0
    assert model.policy_kwargs["activation_fn"] is th.nn.Tanh


def test_overrides_win_over_the_preset():
    model = MAML.from_preset(
        "half-cheetah-direction", env_kwargs={"action_scale": 1.0}, sampler=MetaADR(), meta_batch_size=2, seed=0
    )
    assert model.meta_batch_size == 2 and model.fast_batch_size == 20
    assert isinstance(model.sampler, MetaADR)
    assert get_task_env(model.env.envs[0]).action_scale == 1.0


def test_a_run_config_builds_the_same_model():
    config = RunConfig.from_dict({"env": "sb3_meta/Navigation2D-v0", "seed": 4})
    from_config = config.make_model()
    direct = MAML.from_preset("sb3_meta/Navigation2D-v0", seed=4, device="cpu")
    assert from_config.meta_batch_size == direct.meta_batch_size == 20
    for (name, a), (_, b) in zip(from_config.policy.state_dict().items(), direct.policy.state_dict().items()):
        assert th.equal(a, b), name


def test_an_env_without_a_preset_is_named():
    with pytest.raises(ValueError, match=r"No preset for 'CartPole-v1': presets exist for .*Navigation2D"):
        MAML.from_preset("CartPole-v1")
