"""A complete custom task env: a point on a line that must reach a goal (the task), trained with MAML.

Run ``python examples/custom_task_env.py``, or from the command line (the module must be importable, here from
the ``examples`` folder)::

    PYTHONPATH=examples sb3-meta train --env custom_task_env:PointLine-v0 --iterations 20 --env-kwargs '{"task_low": 0}'
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_meta import MAML, StopTrainingOnMaxIterations, evaluate_adaptation, task_grid
from sb3_meta.envs import TaskEnv


class PointLineEnv(TaskEnv):
    """
    A point starts at 0 and moves by ``clip(action, -0.1, 0.1)``; reward ``-|x - goal|``; the goal is the task.

    :param task_low: lower bound of the training goals
    :param task_high: upper bound of the training goals
    :param max_episode_steps: the horizon MAML needs (or register the env with ``max_episode_steps``)
    """

    def __init__(self, task_low: float = -1.0, task_high: float = 1.0, max_episode_steps: int = 30) -> None:
        super().__init__(task_low, task_high, task_shape=(1,))  # task_space = Box(task_low, task_high, (1,))
        self.max_episode_steps = max_episode_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-0.1, 0.1, shape=(1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._goal = self.get_task()  # the task set by set_task (MAML sets one per sub-env before reset)
        self._x = np.zeros(1)
        self._steps = 0
        return self._x.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._x = self._x + np.clip(action, -0.1, 0.1)
        self._steps += 1
        reward = -float(np.abs(self._x - self._goal)[0])
        return self._x.astype(np.float32), reward, False, self._steps >= self.max_episode_steps, {}


gym.register(id="PointLine-v0", entry_point=PointLineEnv)

if __name__ == "__main__":
    model = MAML("MlpPolicy", "PointLine-v0", meta_batch_size=10, fast_batch_size=10, seed=0)
    model.learn(20 * model.max_timesteps_per_iteration, callback=StopTrainingOnMaxIterations(20))
    results = evaluate_adaptation(model, gym.make("PointLine-v0"), task_grid(-1.5, 1.5, 0.5, dim=1), n_episodes=10)
    for task, pre, post in zip(results.tasks[:, 0], results.pre_mean, results.post_mean):
        print(f"goal {task:+.1f}: pre-adaptation {pre:7.2f}, post-adaptation {post:7.2f}")
