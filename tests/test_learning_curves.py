"""Per-task learning curves during training: their rows, their effect on training (none) and their resume."""

from __future__ import annotations

import csv
import pathlib

import numpy as np
import pytest

from sb3_meta.evaluation.learning_curves import TaskLearningCurves
from sb3_meta.experiments.config import ConfigError, RunConfig
from sb3_meta.experiments.runner import train_run

TINY = {
    "env": "sb3_meta/Navigation2D-v0",
    "env_kwargs": {"max_episode_steps": 5},
    "maml_kwargs": {"meta_batch_size": 2, "fast_batch_size": 2},
    "iterations": 4,
    "checkpoint_freq": 2,
}
CURVES = {"every": 2, "tasks": [[0.2, 0.2], [-0.4, 0.1]], "n_episodes": 2, "n_steps": 1, "seed": 3}


def _rows(path: pathlib.Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _final_params(run_dir: pathlib.Path) -> np.ndarray:
    from sb3_meta import MAML

    model = MAML.load(run_dir / "model.zip")
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_curves_have_a_row_per_task_and_evaluation_and_leave_training_unchanged(tmp_path):
    with_curves = train_run(RunConfig.from_dict({**TINY, "learning_curves": CURVES}), tmp_path / "with")
    train_run(RunConfig.from_dict(TINY), tmp_path / "without")
    assert "learning_curves.csv" in with_curves["files"]
    rows = _rows(tmp_path / "with" / "learning_curves.csv")
    assert [int(row["iteration"]) for row in rows] == [0, 0, 2, 2, 4, 4]
    assert [float(row["task_0"]) for row in rows[:2]] == [0.2, -0.4]
    assert all(np.isfinite(float(row[key])) for row in rows for key in ("pre_mean", "pre_std", "post_mean", "post_std"))
    # The untrained and the trained policies differ, so the curve is not one value repeated.
    assert rows[0]["post_mean"] != rows[-2]["post_mean"]
    np.testing.assert_array_equal(_final_params(tmp_path / "with"), _final_params(tmp_path / "without"))


def test_a_resumed_run_writes_the_same_curves(tmp_path):
    config = RunConfig.from_dict({**TINY, "learning_curves": CURVES})
    train_run(config, tmp_path / "straight")
    # Stop after 3 iterations (checkpoint at 2), then resume to 4: iteration 2's rows are written again, once.
    train_run(RunConfig.from_dict({**TINY, "iterations": 3, "learning_curves": CURVES}), tmp_path / "stopped")
    (tmp_path / "stopped" / "summary.json").unlink()
    (tmp_path / "stopped" / "model.zip").unlink()
    (tmp_path / "stopped" / "config.json").write_text((tmp_path / "straight" / "config.json").read_text())
    summary = train_run(config, tmp_path / "stopped")
    assert summary["resumed_from_iteration"] == 2
    assert _rows(tmp_path / "stopped" / "learning_curves.csv") == _rows(tmp_path / "straight" / "learning_curves.csv")


@pytest.mark.parametrize(
    ("curves", "key"),
    [
        ({**CURVES, "every": 0}, "learning_curves.every"),
        ({**CURVES, "every": "2"}, "learning_curves.every"),
        ({**CURVES, "tasks": [[0.1]]}, "learning_curves"),
    ],
)
def test_bad_learning_curves_are_named(curves, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        RunConfig.from_dict({**TINY, "learning_curves": curves})


def test_the_callback_names_a_bad_count():
    with pytest.raises(ValueError, match="TaskLearningCurves: every must be an integer >= 1"):
        TaskLearningCurves("sb3_meta/Navigation2D-v0", [[0.0, 0.0]], "curves.csv", every=0)
