import time

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_meta
from sb3_meta import MAML, Uniform, UniformTaskWrapper
from tests.conftest import SMALL, CaptureLogger, small_env


def test_learn_logs_the_documented_keys(model):
    capture = CaptureLogger()
    model.set_logger(capture)
    model.learn(1)
    logged = capture.dumped[-1]
    for key in (
        "rollout/pre_adaptation_return",
        "rollout/post_adaptation_return",
        "train/kl",
        "train/surrogate_improvement",
        "train/line_search_steps",
        "time/fps",
        "time/iterations",
    ):
        assert key in logged, key
    assert logged["train/kl"] <= model.target_kl
    assert logged["time/iterations"] == 1


#: seconds that each baseline fit and curriculum update waits: far above what a small iteration spends outside its phases
PAUSE = 0.1


class SlowFits(MAML):
    def compute_advantages(self, batch):
        time.sleep(PAUSE)
        return super().compute_advantages(batch)


class SlowUniform(Uniform):
    def update(self, tasks, pre_episodes, post_episodes):
        time.sleep(PAUSE)
        return super().update(tasks, pre_episodes, post_episodes)


class IterationWindow(BaseCallback):
    """The clock at the iteration's start and at the end of training (after the iteration's logs)."""

    def _on_rollout_start(self):
        self.start = time.perf_counter()

    def _on_training_end(self):
        self.end = time.perf_counter()

    def _on_step(self):
        return True


def test_phase_timings_are_disjoint_and_put_each_baseline_fit_in_its_phase():
    # One iteration fits the baseline twice (the inner step's batch, then the post-adaptation one) and updates the
    # curriculum once: each of those phases holds its pause, and the phases, disjoint, fit in the iteration.
    model = SlowFits("MlpPolicy", small_env(), sampler=SlowUniform(), seed=0, device="cpu", **SMALL)
    capture, window = CaptureLogger(), IterationWindow()
    model.set_logger(capture)
    model.learn(1, callback=window)
    phases = ("sampling", "adaptation", "post_advantages", "curriculum", "trpo_step")
    assert model.last_timings == {phase: capture.dumped[-1][f"time/{phase}_s"] for phase in phases}
    assert all(seconds >= 0.0 for seconds in model.last_timings.values())
    assert model.last_timings["adaptation"] >= PAUSE
    assert model.last_timings["post_advantages"] >= PAUSE
    assert model.last_timings["curriculum"] >= PAUSE
    # A fit or update counted in two phases would count a pause twice: more than the window leaves over.
    assert sum(model.last_timings.values()) <= window.end - window.start


def test_a_small_run_improves():
    env = gym.make("sb3_meta/Navigation2D-v0", max_episode_steps=20)
    model = MAML("MlpPolicy", env, meta_batch_size=10, fast_batch_size=10, seed=0, device="cpu")
    tasks = np.random.default_rng(7).uniform(-0.5, 0.5, size=(10, 2))
    before = sb3_meta.evaluate_adaptation(model, env, tasks, n_episodes=10, seed=0)
    model.learn(10 * 10 * 20 * 2 * 15)
    after = sb3_meta.evaluate_adaptation(model, env, tasks, n_episodes=10, seed=0)
    assert after.post_mean.mean() > before.post_mean.mean() + 3.0
    assert after.pre_mean.mean() > before.pre_mean.mean()


def _one_iteration(**kwargs) -> tuple[MAML, dict]:
    """:return: a model after one meta-iteration from seed 0, and what it logged"""
    model = MAML("MlpPolicy", small_env(), seed=0, device="cpu", **SMALL, **kwargs)
    capture = CaptureLogger()
    model.set_logger(capture)
    model.learn(1)
    return model, capture.dumped[-1]


def test_first_order_takes_another_outer_step_from_the_same_episodes():
    first_order, first_logged = _one_iteration(first_order=True)
    second_order, second_logged = _one_iteration(first_order=False)
    # The inner step is the same; only the meta-gradient drops the inner step's Jacobian.
    for key in ("rollout/pre_adaptation_return", "rollout/post_adaptation_return"):
        assert first_logged[key] == second_logged[key], key
    vector = th.nn.utils.parameters_to_vector
    assert not th.allclose(vector(first_order.policy.parameters()), vector(second_order.policy.parameters()))


class PhaseRecorder(BaseCallback):
    """The collection phases of an iteration, in order: ``(phase, inner_step)`` of each run of steps."""

    def __init__(self):
        super().__init__()
        self.phases = []

    def _on_step(self):
        phase = (self.locals["phase"], self.locals["inner_step"])
        if not self.phases or self.phases[-1] != phase:
            self.phases.append(phase)
        return True


@pytest.mark.parametrize("n_inner_steps", [0, 1, 2])
def test_an_iteration_collects_once_per_inner_step_then_after_adaptation(n_inner_steps):
    model = MAML("MlpPolicy", small_env(), seed=0, device="cpu", n_inner_steps=n_inner_steps, **SMALL)
    capture, recorder = CaptureLogger(), PhaseRecorder()
    model.set_logger(capture)
    model.learn(1, callback=recorder)
    assert recorder.phases == [*(("pre_adaptation", step) for step in range(n_inner_steps)), ("post_adaptation", None)]
    logged = capture.dumped[-1]
    if n_inner_steps == 0:  # joint training: the policy before adaptation is the one that collected
        assert logged["rollout/pre_adaptation_return"] == logged["rollout/post_adaptation_return"]
    else:
        assert logged["rollout/pre_adaptation_return"] != logged["rollout/post_adaptation_return"]


class SeenAdvantages(BaseCallback):
    """The episodes and advantages of the iteration's inner step and of its outer step."""

    def _on_rollout_end(self):
        (inner_step,) = self.locals["inner_steps"]
        self.inner = inner_step.batch, inner_step.advantages
        self.outer = self.locals["post_episodes"], self.locals["post_advantages"]

    def _on_step(self):
        return True


def test_gae_lambda_and_unnormalised_advantages_reach_both_loops():
    model = MAML("MlpPolicy", small_env(), seed=0, device="cpu", gae_lambda=0.95, normalize_advantage=False, **SMALL)
    seen = SeenAdvantages()
    model.learn(1, callback=seen)

    def advantages(batch, **settings):
        return MAML("MlpPolicy", small_env(), _init_setup_model=False, **settings).compute_advantages(batch)

    for batch, used in (seen.inner, seen.outer):
        th.testing.assert_close(used, advantages(batch, gae_lambda=0.95, normalize_advantage=False), rtol=0, atol=0)
        # Neither setting is a no-op on these episodes.
        assert not th.allclose(used, advantages(batch, gae_lambda=1.0, normalize_advantage=False))
        assert not th.allclose(used, advantages(batch, gae_lambda=0.95, normalize_advantage=True))


def test_two_inner_steps_are_two_steps_each_from_the_last_ones_parameters(model):
    inner_steps, adapted = model.adapt_to_tasks(model.sampler.sample_tasks(3), 2, 2)
    assert len(inner_steps) == 2
    first, second = inner_steps
    for name, value in model.policy.meta_parameters().items():
        assert all(th.equal(task_value, value.detach()) for task_value in first.params[name]), name

    def step_from(step):
        params = {k: v.clone().requires_grad_(True) for k, v in step.params.items()}
        return model.inner_update(params, step.batch, step.advantages, create_graph=False)

    one_step = step_from(first)
    # The second step starts where the first ended, on episodes of the once-adapted policy, and moves on from there.
    for name in first.params:
        th.testing.assert_close(second.params[name], one_step[name].detach(), rtol=0, atol=0, msg=name)
    assert not th.equal(first.batch.actions, second.batch.actions)
    two_steps = step_from(second)
    for name in adapted:
        th.testing.assert_close(adapted[name], two_steps[name].detach(), rtol=0, atol=0, msg=name)
    assert any(not th.equal(adapted[name], one_step[name]) for name in adapted)


def test_determinism_with_a_seed():
    def run():
        model = MAML("MlpPolicy", small_env(), seed=3, device="cpu", **SMALL)
        model.learn(1000)
        return model

    first, second = run(), run()
    for (name, a), b in zip(first.policy.state_dict().items(), second.policy.state_dict().values()):
        assert th.equal(a, b), name
    assert first.num_timesteps == second.num_timesteps
    obs = np.array([[0.1, -0.2]], dtype=np.float32)
    np.testing.assert_array_equal(first.predict(obs, deterministic=True)[0], second.predict(obs, deterministic=True)[0])
    third = MAML("MlpPolicy", small_env(), seed=4, device="cpu", **SMALL).learn(1000)
    assert not th.equal(third.policy.log_std, first.policy.log_std)


def test_predict_shapes(model):
    action, state = model.predict(np.zeros(2, dtype=np.float32))
    assert action.shape == (2,) and state is None
    actions, _ = model.predict(np.zeros((5, 2), dtype=np.float32), deterministic=True)
    assert actions.shape == (5, 2)
    assert np.all(np.abs(actions) <= 0.1)  # SB3 clips to the action space


def test_adapt_returns_a_policy_for_evaluate_policy(model):
    model.learn(1)
    task = np.array([0.3, -0.3])
    adapted = model.adapt(task)
    assert not th.equal(adapted.log_std, model.policy.log_std)
    env = small_env()
    env.set_task(task)
    mean_reward, std_reward = evaluate_policy(adapted, env, n_eval_episodes=2)
    meta_reward, _ = evaluate_policy(model.policy, env, n_eval_episodes=2)
    # Deterministic actions from the origin: two equal episodes, of the adapted parameters and not the meta-policy's.
    assert std_reward == 0.0 and mean_reward < 0.0 and mean_reward != meta_reward
    same = model.adapt(task, n_steps=0)
    for a, b in zip(same.parameters(), model.policy.parameters()):
        assert th.equal(a, b)


def test_env_forms_and_sampler_wiring():
    wrapped = UniformTaskWrapper(small_env(), low=-0.1, high=0.1)
    model = MAML("MlpPolicy", wrapped, seed=0, **SMALL)
    assert model.sampler is wrapped.sampler
    assert np.all(np.abs(model.sampler.sample_tasks(50)) <= 0.1)
    custom = Uniform(low=0.2, high=0.3)
    model = MAML("MlpPolicy", "sb3_meta/Navigation2D-v0", sampler=custom, seed=0)
    tasks = model.sampler.sample_tasks(20)
    assert model.sampler is custom and np.all((tasks >= 0.2) & (tasks <= 0.3))
    assert MAML("MlpPolicy", "sb3_meta/Navigation2D-v0").sampler.task_space.high.tolist() == [0.5, 0.5]


def test_zero_inner_steps_is_joint_training_with_the_trpo_step(env):
    # The "pretrained" baseline: one policy, the TRPO step on episodes of the meta-policy itself, one batch per iteration.
    model = MAML("MlpPolicy", env, seed=0, device="cpu", n_inner_steps=0, **SMALL)
    assert model.max_timesteps_per_iteration == SMALL["meta_batch_size"] * SMALL["fast_batch_size"] * 10
    capture = CaptureLogger()
    model.set_logger(capture)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(2 * model.max_timesteps_per_iteration)
    assert model.n_iterations == 2
    assert 0 < model.num_timesteps <= 2 * model.max_timesteps_per_iteration
    for logged in capture.dumped:
        assert logged["rollout/pre_adaptation_return"] == logged["rollout/post_adaptation_return"]
        assert logged["train/kl"] <= model.target_kl
    assert any(not th.equal(before[k], v) for k, v in model.policy.state_dict().items())
    adapted = model.adapt([0.1, 0.2])  # no inner step: the meta-policy itself
    for name, value in model.policy.state_dict().items():
        assert th.equal(adapted.state_dict()[name], value), name
    with pytest.raises(ValueError, match="n_inner_steps must be an integer >= 0"):
        MAML("MlpPolicy", env, n_inner_steps=-1)
