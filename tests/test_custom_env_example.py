"""README's custom task env example trains from Python and from the command line (``--env module:EnvId``)."""

import pathlib
import sys

import gymnasium as gym
from gymnasium.utils.env_checker import check_env

from sb3_meta import MAML, evaluate_adaptation, task_grid
from sb3_meta.cli import main
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations

EXAMPLES = str(pathlib.Path(__file__).resolve().parents[1] / "examples")


def test_custom_task_env_trains_from_python_and_the_cli(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(EXAMPLES)
    import custom_task_env  # noqa: F401  (registers PointLine-v0)

    env = gym.make("PointLine-v0", max_episode_steps=5)
    check_env(env.unwrapped)
    model = MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=2, seed=0)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(2))
    results = evaluate_adaptation(model, env, task_grid(-1, 1, 1, dim=1), n_episodes=2)
    assert results.tasks.shape == (3, 1) and results.in_distribution.tolist() == [True, True, True]

    sys.modules.pop("custom_task_env")
    run_dir = tmp_path / "run"
    argv = ["train", "--env", "custom_task_env:PointLine-v0", "--env-kwargs", '{"max_episode_steps": 5}']
    argv += ["--iterations", "2", "--meta-batch-size", "2", "--fast-batch-size", "2", "--no-progress-bar", "--verbose", "0"]
    assert main([*argv, "--run-dir", str(run_dir)]) == 0
    assert (run_dir / "model.zip").exists() and (run_dir / "summary.json").exists()
