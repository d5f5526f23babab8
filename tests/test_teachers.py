"""The rival teachers (ALP-GMM, BoundaryADR, PrioritizedTasks): their maths against hand-computed values, where
they concentrate on synthetic scores, exact resume inside MAML, and their argument checks."""

import io

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_meta import ALPGMM, MAML, BoundaryADR, PrioritizedTasks, Uniform
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.experiments.config import ConfigError, RunConfig
from sb3_meta.presets import sampler_factories
from sb3_meta.samplers.alp_gmm import absolute_learning_progress
from sb3_meta.samplers.prioritized import replay_distribution
from sb3_meta.samplers.task_scores import task_scores
from sb3_meta.samplers.teacher_benchmark import SCENARIOS, fake_episodes, run_teacher
from tests.conftest import SMALL, small_env


def _feed(sampler, score, updates, n=20, dim=1):
    """Run ``sampler`` on ``[0, 1]^dim`` with post-adaptation returns ``score(tasks, update)``; return all tasks."""
    sampler.bind(spaces.Box(0.0, 1.0, (dim,)))
    sampler.seed(0)
    seen = []
    for update in range(updates):
        tasks = sampler.sample_tasks(n)
        sampler.update(tasks, fake_episodes(tasks), fake_episodes(tasks, score(tasks, update)))
        seen.append(tasks)
    return seen


def test_task_scores_post_gain_and_regret():
    tasks = np.zeros((2, 1))
    pre, post = fake_episodes(tasks, np.array([1.0, -2.0])), fake_episodes(tasks, np.array([3.0, -1.0]))
    np.testing.assert_allclose(task_scores("post", pre, post), [3.0, -1.0])
    np.testing.assert_allclose(task_scores("gain", pre, post), [2.0, 1.0])
    np.testing.assert_allclose(task_scores("regret", pre, post), [-3.0, 1.0])


def test_absolute_learning_progress_against_the_nearest_earlier_task():
    history, history_scores = np.array([[0.0], [1.0]]), np.array([1.0, 5.0])
    alp = absolute_learning_progress(history, history_scores, np.array([[0.2], [0.9]]), np.array([2.0, 1.0]))
    np.testing.assert_allclose(alp, [1.0, 4.0])
    np.testing.assert_allclose(absolute_learning_progress(np.zeros((0, 1)), np.zeros(0), np.zeros((2, 1)), np.ones(2)), 0)


def test_alp_gmm_concentrates_where_the_return_improves():
    # Returns grow with time on [0, 0.3) and stay flat elsewhere: ALP is there, and so should the tasks be.
    def score(tasks, update):
        return np.where(tasks[:, 0] < 0.3, 0.1 * update, 0.0)

    seen = _feed(ALPGMM(fit_every=2, fit_window=200), score, updates=40)
    late = np.concatenate(seen[-10:])[:, 0]
    assert np.mean(late < 0.3) > 0.6  # uniform: 0.3
    early = np.concatenate(seen[:2])[:, 0]  # before the first fit: uniform
    assert 0.1 < np.mean(early < 0.3) < 0.5


def test_boundary_adr_moves_a_boundary_by_the_mean_of_its_buffer():
    # Every task is pinned (boundary_probability=1) and its boundary is in the sampler's resumable state: the high
    # side of dimension 0 gets the scores under test, every other boundary 0.5 (between the thresholds: they stay).
    sampler = BoundaryADR(
        threshold_low=0.0, threshold_high=1.0, step=0.1, boundary_probability=1.0, buffer_size=2, initial_task=[0.5, 0.5]
    )
    sampler.bind(spaces.Box(0.0, 1.0, (2,)))
    sampler.seed(0)

    def box_after(scores):
        """:return: the box once the high side of dimension 0 has had ``scores``, one task per update"""
        left = list(scores)
        while left:
            tasks = sampler.sample_tasks(1)
            score = left.pop(0) if tuple(sampler.sampling_state()["pinned"][0]) == (0, 1) else 0.5
            sampler.update(tasks, fake_episodes(tasks), fake_episodes(tasks, np.array([score])))
        low, high = sampler.box()
        np.testing.assert_allclose(low, [0.5, 0.5])  # the other boundaries never moved
        return high.tolist()

    # Means of 1.1, 0.3 (its largest score would grow it, its last would shrink it), -0.15 (its largest is above
    # the low threshold) and -1 (inwards, but never past the start).
    assert box_after([1.5, 0.7]) == pytest.approx([0.6, 0.5])
    assert box_after([1.5, -0.9]) == pytest.approx([0.6, 0.5])
    assert box_after([-0.5, 0.2]) == pytest.approx([0.5, 0.5])
    assert box_after([-1.0, -1.0]) == pytest.approx([0.5, 0.5])


def test_boundary_adr_grows_where_performance_is_above_threshold():
    # Tasks are solved (return 1) for x < 0.7 and failed (0) beyond, whatever y.
    def score(tasks, update):
        return (tasks[:, 0] < 0.7).astype(float)

    sampler = BoundaryADR(threshold_low=0.2, threshold_high=0.8, initial_task=[0.2, 0.5], step=0.05, buffer_size=5)
    _feed(sampler, score, updates=150, dim=2)
    low, high = sampler.box()
    assert low[0] == pytest.approx(0.0) and low[1] == pytest.approx(0.0) and high[1] == pytest.approx(1.0)
    assert 0.6 <= high[0] <= 0.75  # grew up to where tasks start failing, not beyond
    uniform_tasks = np.concatenate(_feed(Uniform(), score, updates=1, dim=2))
    assert np.all(uniform_tasks >= 0) and np.all(uniform_tasks <= 1)


def test_replay_distribution_ranks_and_staleness():
    scores, last = np.array([3.0, 1.0, 2.0]), np.array([4, 0, 4])
    # Ranks 1, 3, 2: h^(1/beta) with beta = 1 is (1, 1/3, 1/2) / (11/6); staleness (1, 5, 1) / 7.
    expected = 0.5 * np.array([6, 2, 3]) / 11 + 0.5 * np.array([1, 5, 1]) / 7
    np.testing.assert_allclose(replay_distribution(scores, last, 5, temperature=1.0, staleness_coef=0.5), expected)
    sharp = replay_distribution(scores, last, 5, temperature=0.1, staleness_coef=0.0)
    assert sharp[0] > 0.99 and sharp.sum() == pytest.approx(1.0)


def test_prioritized_tasks_replays_the_high_gain_tasks():
    # Only tasks in [0.8, 1] have a positive gain: once seen, they fill the replayed half of each batch.
    def score(tasks, update):
        return np.where(tasks[:, 0] >= 0.8, 1.0, 0.0)

    sampler = PrioritizedTasks(replay_probability=0.5, buffer_size=50)
    seen = _feed(sampler, score, updates=30)
    late = np.concatenate(seen[-10:])[:, 0]
    assert np.mean(late >= 0.8) > 0.5  # uniform: 0.2; replayed half ~1.0 plus new tasks ~0.2
    assert len(sampler.buffer_scores) == 50 and sampler.buffer_scores.mean() > 0.5


@pytest.mark.parametrize("name", ["alp-gmm", "boundary-adr", "prioritized"])
def test_teachers_beat_uniform_on_the_frontier_student(name):
    factories = {
        "alp-gmm": lambda: ALPGMM(),
        "boundary-adr": lambda: BoundaryADR(0.2, 0.7, initial_task=[0.1, 0.1], buffer_size=5),
        "prioritized": lambda: PrioritizedTasks(),
    }
    scenario = SCENARIOS["frontier-2d"]
    teacher = run_teacher(factories[name](), scenario, 0, 30)["mastered"][-1]
    uniform = run_teacher(Uniform(), scenario, 0, 30)["mastered"][-1]
    assert teacher > uniform + 0.1


def _make_teacher(name):
    return {
        "alp-gmm": lambda: ALPGMM(fit_every=1, fit_window=20, max_components=3),
        "boundary-adr": lambda: BoundaryADR(-80.0, -10.0, step=0.2, buffer_size=1),
        "prioritized": lambda: PrioritizedTasks(buffer_size=4),
    }[name]()


@pytest.mark.parametrize("name", ["alp-gmm", "boundary-adr", "prioritized"])
def test_stop_save_load_continue_equals_an_uninterrupted_run(name, tmp_path):
    from stable_baselines3.common.callbacks import CheckpointCallback

    def make():
        return MAML("MlpPolicy", small_env(), sampler=_make_teacher(name), seed=3, device="cpu", **SMALL)

    plain = make()
    plain.learn(10**6, callback=StopTrainingOnMaxIterations(5))
    # Stopped after 2 iterations, saved, loaded, continued for 3.
    stopped = make()
    stopped.learn(10**6, callback=StopTrainingOnMaxIterations(2))
    buffer = io.BytesIO()
    stopped.save(buffer)
    buffer.seek(0)
    loaded = MAML.load(buffer, env=small_env(), device="cpu")
    assert type(loaded.sampler) is type(plain.sampler)
    loaded.learn(10**6, callback=StopTrainingOnMaxIterations(3), reset_num_timesteps=False)
    # Saved in the middle of an iteration (SB3's CheckpointCallback), loaded, continued.
    checkpointed = make()
    checkpointed.learn(10**6, callback=[CheckpointCallback(15, str(tmp_path), "mid"), StopTrainingOnMaxIterations(5)])
    middle = [f for f in tmp_path.glob("mid_*.zip") if 0 < MAML.load(f, env=small_env(), device="cpu").n_iterations < 5][0]
    from_middle = MAML.load(middle, env=small_env(), device="cpu")
    from_middle.learn(10**6, callback=StopTrainingOnMaxIterations(5 - from_middle.n_iterations), reset_num_timesteps=False)

    expected = plain.policy.state_dict()
    for resumed in (loaded, checkpointed, from_middle):
        assert resumed.n_iterations == 5
        for key, value in resumed.policy.state_dict().items():
            assert th.equal(value, expected[key]), key
        np.testing.assert_array_equal(np.array(resumed.sampler_history), np.array(plain.sampler_history))
    # The teacher did something in 5 iterations: the resume was tested on a learned state.
    learned = {
        "alp-gmm": lambda s: s.gmm is not None,
        "boundary-adr": lambda s: np.any(s.box_high > s.box_low),
        "prioritized": lambda s: len(s.buffer_scores) > 0 and s.iteration == 5,
    }[name]
    assert learned(plain.sampler)


@pytest.mark.parametrize(
    "factory, message",
    [
        (lambda: ALPGMM(fit_every=0), "fit_every must be an integer >= 1"),
        (lambda: ALPGMM(min_components=4, max_components=3), r"max_components must be an integer >= 4 \(min_components\)"),
        (lambda: ALPGMM(fit_window=5), "fit_window \\(5\\) must be at least max_components"),
        (lambda: ALPGMM(random_task_ratio=1.5), "random_task_ratio must be a number in \\[0, 1\\]"),
        (lambda: ALPGMM(score="reward"), "score must be one of 'post', 'gain', 'regret'"),
        (lambda: BoundaryADR(1.0, 0.0), "threshold_low < threshold_high"),
        (lambda: BoundaryADR(0.0, 1.0, step=0.0), "step must be a fraction"),
        (lambda: BoundaryADR(0.0, 1.0, boundary_probability=0), "boundary_probability must be in \\(0, 1\\]"),
        (lambda: BoundaryADR(0.0, 1.0, buffer_size=2.5), "buffer_size must be an integer >= 1"),
        (lambda: PrioritizedTasks(replay_probability=-0.1), "replay_probability must be a number in \\[0, 1\\]"),
        (lambda: PrioritizedTasks(buffer_size=0), "buffer_size must be an integer >= 1"),
        (lambda: PrioritizedTasks(temperature=0), "temperature must be a finite number > 0"),
    ],
)
def test_bad_arguments(factory, message):
    with pytest.raises(ValueError, match=message):
        factory()


def test_box_errors_when_bound():
    with pytest.raises(ValueError, match="initial_task \\[3.0, 3.0\\] lies outside the task space"):
        BoundaryADR(0.0, 1.0, initial_task=3.0).bind(spaces.Box(-1.0, 1.0, (2,)))
    with pytest.raises(ValueError, match="initial_task must be a number or 2 numbers"):
        BoundaryADR(0.0, 1.0, initial_task=[0.0, 0.0, 0.0]).bind(spaces.Box(-1.0, 1.0, (2,)))
    with pytest.raises(ValueError, match="ALPGMM needs a flat \\(1-D\\) Box task space, got shape \\(2, 2\\)"):
        ALPGMM().bind(spaces.Box(0.0, 1.0, (2, 2)))


def test_teachers_are_named_in_configs():
    factories = sampler_factories()
    assert isinstance(factories["alp-gmm"](), ALPGMM)
    assert isinstance(factories["prioritized"](), PrioritizedTasks)
    config = {"env": "sb3_meta/Navigation2D-v0", "sampler": "boundary-adr", "iterations": 1}
    # Navigation2D's preset gives BoundaryADR thresholds; HalfCheetah-Direction's cannot (its box centre is no motion).
    assert RunConfig.from_dict(config, "run.yaml").sampler_kwargs["threshold_high"] == -40.0
    with pytest.raises(ConfigError, match="threshold_high"):
        RunConfig.from_dict({**config, "env": "sb3_meta/HalfCheetahDirection-v0"}, "run.yaml")
    made = RunConfig.from_dict({**config, "sampler_kwargs": {"threshold_low": -50.0, "threshold_high": -20.0}}, "run.yaml")
    assert isinstance(made.make_sampler(), BoundaryADR)
