"""What training and envs leave behind in the temporary folder: nothing (issue 30)."""

from __future__ import annotations

import tempfile

import pytest

import sb3_meta
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from tests.conftest import small_env


@pytest.fixture
def temp_folder(tmp_path, monkeypatch):
    """An empty folder that ``tempfile.gettempdir()`` returns while the test runs."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    assert tempfile.gettempdir() == str(folder)
    return folder


@pytest.mark.parametrize("verbose", [0, 1])
def test_training_leaves_no_logger_folder(temp_folder, capsys, verbose):
    # SB3's default logger made an empty <tempdir>/SB3-<date> folder at every learn, even when writing no file.
    model = sb3_meta.MAML("MlpPolicy", small_env(5), meta_batch_size=2, fast_batch_size=2, seed=0, verbose=verbose)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(1))
    assert model.n_iterations == 1
    assert sorted(p.name for p in temp_folder.iterdir()) == []
    assert model.logger.get_dir() is None
    assert ("rollout/" in capsys.readouterr().out) == (verbose >= 1)  # the table is still printed


def test_maze_envs_leave_no_model_file(temp_folder):
    # gymnasium-robotics writes each maze's MuJoCo model to <tempdir>/ant_maze<time>.xml and never deletes it.
    pytest.importorskip("gymnasium_robotics")
    from sb3_meta.envs.mujoco.maze import AntMazeTaskEnv, PointMazeTaskEnv

    for env_class in (PointMazeTaskEnv, AntMazeTaskEnv):
        env = env_class()
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
    assert sorted(p.name for p in temp_folder.iterdir()) == []
