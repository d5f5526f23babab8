from __future__ import annotations

import gymnasium as gym
import pytest
import torch as th
from stable_baselines3.common.logger import Logger

import sb3_meta

th.set_num_threads(1)

SMALL = {"meta_batch_size": 3, "fast_batch_size": 4}


def cli_train_args(run_dir, *extra: str, iterations: int = 2, meta_batch_size: int = 2) -> list[str]:
    """``sb3-meta train`` arguments for a tiny, quiet run on a 5-step Navigation2D."""
    return [
        "train",
        *("--iterations", str(iterations), "--meta-batch-size", str(meta_batch_size), "--fast-batch-size", "2"),
        *("--env-kwargs", '{"max_episode_steps": 5}', "--run-dir", str(run_dir), "--no-progress-bar", "--verbose", "0"),
        *extra,
    ]


def small_env(horizon: int = 10) -> gym.Env:
    return sb3_meta.envs.Navigation2DEnv(max_episode_steps=horizon)


@pytest.fixture
def deterministic_torch():
    # Without it about one seeded MAML run in four ends with different parameters, with or without workers: some
    # op of the inner/TRPO step rounds differently from run to run unless torch picks its deterministic kernels.
    previous = th.are_deterministic_algorithms_enabled()
    th.use_deterministic_algorithms(True)
    yield
    th.use_deterministic_algorithms(previous)


@pytest.fixture
def env() -> gym.Env:
    return small_env()


@pytest.fixture
def model(env: gym.Env) -> sb3_meta.MAML:
    return sb3_meta.MAML("MlpPolicy", env, seed=0, device="cpu", **SMALL)


class CaptureLogger(Logger):
    """Keeps what each dump wrote."""

    def __init__(self):
        super().__init__(folder=None, output_formats=[])
        self.dumped = []

    def dump(self, step=0):
        self.dumped.append(dict(self.name_to_value))
        super().dump(step)
