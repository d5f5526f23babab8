import numpy as np
import pytest

from sb3_meta import TaskSampler, Uniform, UniformTaskWrapper
from sb3_meta.envs import Navigation2DEnv


def test_uniform_defaults_to_the_env_box_and_is_seeded():
    wrapper = UniformTaskWrapper(Navigation2DEnv(task_low=-2.0, task_high=2.0))
    wrapper.sampler.seed(0)
    tasks = wrapper.sampler.sample_tasks(500)
    assert tasks.shape == (500, 2)
    assert tasks.min() >= -2.0 and tasks.max() <= 2.0 and tasks.min() < -1.5 and tasks.max() > 1.5
    other = UniformTaskWrapper(Navigation2DEnv(task_low=-2.0, task_high=2.0))
    other.sampler.seed(0)
    np.testing.assert_array_equal(other.sampler.sample_tasks(500), tasks)


def test_uniform_custom_box_per_dimension():
    wrapper = UniformTaskWrapper(Navigation2DEnv(), low=[0.0, -1.0], high=[0.1, -0.9])
    tasks = wrapper.sampler.sample_tasks(100)
    assert np.all((tasks[:, 0] >= 0.0) & (tasks[:, 0] <= 0.1) & (tasks[:, 1] >= -1.0) & (tasks[:, 1] <= -0.9))


def test_update_is_a_no_op_for_uniform():
    sampler, fresh = (UniformTaskWrapper(Navigation2DEnv()).sampler for _ in range(2))
    sampler.seed(3)
    fresh.seed(3)
    assert sampler.update(np.zeros((1, 2)), None, None) == {}
    np.testing.assert_array_equal(sampler.sample_tasks(5), fresh.sample_tasks(5))


def test_unbound_sampler_and_bad_counts():
    with pytest.raises(RuntimeError, match="not bound"):
        Uniform().sample_tasks(3)
    with pytest.raises(ValueError, match="Uniform.sample_tasks: n must be an integer >= 1, got 0"):
        UniformTaskWrapper(Navigation2DEnv()).sampler.sample_tasks(0)


def test_a_new_sampler_only_adds_a_class():
    class Fixed(TaskSampler):
        def sample_tasks(self, n):
            self._check_ready()  # a subclass's hook, as the built-in samplers use it: fails if unbound, seeds the RNG
            return np.tile(self.task_space.high, (n, 1))

    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_meta import MAML

    class TaskRecorder(BaseCallback):
        def _on_step(self):
            self.tasks = self.locals["env_tasks"]
            return True

    recorder = TaskRecorder()
    model = MAML("MlpPolicy", Navigation2DEnv(max_episode_steps=5), sampler=Fixed(), meta_batch_size=2, fast_batch_size=2)
    model.learn(10, callback=recorder)
    assert model.n_iterations == 1
    np.testing.assert_array_equal(recorder.tasks, np.full((4, 2), 0.5))  # the sub-envs ran the sampler's tasks
