"""Adapted from sb3-contrib's tests/test_save_load.py."""

import io
import zipfile

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_meta import MAML, Uniform
from tests.conftest import SMALL, small_env


def _params(model):
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_round_trip_predictions_parameters_and_continued_training(tmp_path):
    model = MAML("MlpPolicy", small_env(), sampler=Uniform(-0.3, 0.3), seed=1, device="cpu", **SMALL)
    model.learn(500)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = MAML.load(path, env=small_env(), device="cpu")

    for (name, a), b in zip(_params(model).items(), _params(loaded).values()):
        assert th.equal(a, b), name
    obs = np.random.default_rng(0).normal(size=(10, 2)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert loaded.sampler.task_space.high.tolist() == [0.3, 0.3]
    assert loaded.meta_batch_size == SMALL["meta_batch_size"] and loaded.num_timesteps == model.num_timesteps

    model.learn(500, reset_num_timesteps=False)
    loaded.learn(500, reset_num_timesteps=False)
    for (name, a), b in zip(_params(model).items(), _params(loaded).values()):
        assert th.equal(a, b), name
    np.testing.assert_array_equal(model.sampler.sample_tasks(3), loaded.sampler.sample_tasks(3))


def test_load_without_env_predicts_and_set_env_resumes(tmp_path):
    model = MAML("MlpPolicy", small_env(), seed=0, **SMALL)
    model.save(tmp_path / "m")
    assert (tmp_path / "m.zip").exists()
    loaded = MAML.load(tmp_path / "m")
    obs = np.array([0.1, -0.2], dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="no env"):
        loaded.learn(100)
    loaded.set_env(small_env())
    loaded.learn(100)


def test_save_to_buffer(model):
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    assert MAML.load(buffer).fast_lr == model.fast_lr


def test_missing_corrupted_and_foreign_files(tmp_path, model):
    with pytest.raises(ValueError, match="No saved model"):
        MAML.load(tmp_path / "nothing.zip")
    corrupted = tmp_path / "corrupted.zip"
    corrupted.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="zip|corrupted"):
        MAML.load(corrupted)
    good = tmp_path / "good.zip"
    model.save(good)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    with pytest.raises(ValueError):
        MAML.load(truncated)
    empty_zip = tmp_path / "empty.zip"
    with zipfile.ZipFile(empty_zip, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="corrupted or foreign"):
        MAML.load(empty_zip)
    foreign = tmp_path / "ppo.zip"
    PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64).save(foreign)
    with pytest.raises(ValueError, match="MetaPolicy|another algorithm"):
        MAML.load(foreign)


def test_failed_save_keeps_the_previous_file(tmp_path, model, monkeypatch):
    path = tmp_path / "model.zip"
    model.save(path)
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr("stable_baselines3.common.base_class.save_to_zip_file", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize("sampler", ["uniform", "meta-adr"])
def test_sb3_checkpoint_callback_saves_exact_resume_points_in_the_middle_of_an_iteration(tmp_path, sampler):
    # SB3's CheckpointCallback saves every save_freq vectorised steps, mostly inside a meta-iteration: each file holds
    # the state at that iteration's start, and load -> learn ends where an uninterrupted run ends.
    from stable_baselines3.common.callbacks import CheckpointCallback

    from sb3_meta import MetaADR
    from sb3_meta.common.callbacks import StopTrainingOnMaxIterations

    def make():
        made = MetaADR(n_particles=2, rollout_length=1) if sampler == "meta-adr" else None
        return MAML("MlpPolicy", small_env(), sampler=made, seed=4, device="cpu", **SMALL)

    plain = make()
    plain.learn(10**6, callback=StopTrainingOnMaxIterations(4))
    checkpointed = make()
    saver = CheckpointCallback(save_freq=15, save_path=str(tmp_path), name_prefix="mid")
    checkpointed.learn(10**6, callback=[saver, StopTrainingOnMaxIterations(4)])
    expected = plain.policy.state_dict()
    for name, value in checkpointed.policy.state_dict().items():  # saving changed nothing in the run
        assert th.equal(value, expected[name]), name
    files = sorted(tmp_path.glob("mid_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert len(files) >= 3
    resumed_any = False
    for file in files:
        loaded = MAML.load(file, env=small_env(), device="cpu")
        if not 0 < loaded.n_iterations < 4:
            continue
        assert loaded.num_timesteps < int(file.stem.split("_")[1])  # the iteration's start, not the save's step
        loaded.learn(10**6, callback=StopTrainingOnMaxIterations(4 - loaded.n_iterations), reset_num_timesteps=False)
        assert loaded.n_iterations == 4 and loaded.num_timesteps == plain.num_timesteps
        for name, value in loaded.policy.state_dict().items():
            assert th.equal(value, expected[name]), (file.name, name)
        if sampler == "meta-adr":
            assert np.array_equal(np.array(loaded.sampler_history), np.array(plain.sampler_history))
        resumed_any = True
    assert resumed_any
