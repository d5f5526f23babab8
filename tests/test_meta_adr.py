"""Meta-ADR: SVPG maths, the task MDP, the discriminator, and the wiring into MAML."""

import io
import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_meta import MAML, MetaADR, MetaADRTaskWrapper
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.samplers import SVPG, TransitionDiscriminator
from sb3_meta.samplers.discriminator import log_probability_reward, mean_logit_reward, smoothed_labels
from sb3_meta.samplers.svpg import median_bandwidth, pairwise_squared_distances, rbf_kernel, stein_direction
from tests.conftest import CaptureLogger, small_env

POINTS = th.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])


def test_rbf_kernel_and_median_bandwidth_on_three_points():
    squared = pairwise_squared_distances(POINTS)
    th.testing.assert_close(squared, th.tensor([[0.0, 1.0, 4.0], [1.0, 0.0, 5.0], [4.0, 5.0, 0.0]]))
    h = 4.0 / math.log(4.0)  # median of {1, 4, 5} over log(n + 1)
    assert median_bandwidth(squared) == pytest.approx(h)
    kernel, bandwidth = rbf_kernel(POINTS)
    assert bandwidth == pytest.approx(h)
    expected = th.exp(-th.tensor([[0.0, 1.0, 4.0], [1.0, 0.0, 5.0], [4.0, 5.0, 0.0]]) / h)
    th.testing.assert_close(kernel, expected)


def test_stein_update_repels_nearby_particles_without_gradient():
    points = th.tensor([[0.0, 0.0], [0.1, 0.0]])
    direction = stein_direction(points, th.zeros(2, 2), temperature=10.0)
    assert direction[0, 0] < 0 < direction[1, 0]
    th.testing.assert_close(direction[:, 1], th.zeros(2))
    # By hand: h = 0.01 / log 3, K_01 = exp(-log 3) = 1/3, phi_1 = (1/2) (2/h) (1/3) (0.1, 0).
    h = 0.01 / math.log(3.0)
    th.testing.assert_close(direction[1], th.tensor([0.5 * (2 / h) * (1 / 3) * 0.1, 0.0]))


def test_stein_update_moves_particles_along_a_shared_gradient():
    points = th.tensor([[0.0, 0.0], [0.1, 0.0]])
    gradient = th.tensor([[0.0, 1.0], [0.0, 1.0]])
    direction = stein_direction(points, gradient, temperature=1.0)
    assert (direction[:, 1] > 0).all()
    # Coincident particles: no repulsion, the mean-field gradient (1/n) sum_j K_ij g_j / alpha = g / alpha.
    same = stein_direction(th.zeros(2, 2), gradient, temperature=2.0)
    th.testing.assert_close(same, gradient / 2.0)


def _deterministic(svpg, direction):
    """Make every particle's action ``direction`` (no noise)."""
    with th.no_grad():
        for actor in svpg.actors:
            for param in actor.mean.parameters():
                param.zero_()
            actor.mean[-1].bias.copy_(th.as_tensor(direction, dtype=th.float32))
            actor.log_std.fill_(-30.0)


def test_task_mdp_normalises_steps_clips_and_resets_at_the_horizon():
    svpg = SVPG.adr_defaults(2, 2, rollout_length=3, horizon=4, max_step_length=0.05, seed=0)
    assert svpg.action_type == "continuous" and svpg.lr == 3e-4 and svpg.gamma == 0.99 and svpg.baseline == "critic"
    _deterministic(svpg, [3.0, 4.0])
    svpg.states[:] = [[0.5, 0.5], [0.99, 0.5]]
    proposals = svpg.propose()
    assert proposals.shape == (6, 2)
    np.testing.assert_allclose(proposals[0], [0.53, 0.54])  # unit direction (0.6, 0.8) times 0.05
    np.testing.assert_allclose(proposals[1] - proposals[0], [0.03, 0.04], atol=1e-12)
    np.testing.assert_allclose(proposals[3], [1.0, 0.54])  # clipped to the box
    assert np.all((proposals >= 0) & (proposals <= 1))
    svpg.update(np.zeros(6))
    before_reset = svpg.states[0].copy()
    second = svpg.propose([2, 0])  # the 4th step of particle 0 ends its episode
    np.testing.assert_allclose(second[0], before_reset + [0.03, 0.04])
    assert svpg.episode_steps[0] == 1 and not np.allclose(second[1], second[0] + [0.03, 0.04])


def test_particle_stuck_on_a_bound_is_reset():
    svpg = SVPG.adr_defaults(2, 2, rollout_length=1, seed=0)
    _deterministic(svpg, [1.0, 1.0])
    svpg.states[:] = [[1.0, 1.0], [0.2, 0.2]]
    proposals = svpg.propose()
    np.testing.assert_allclose(proposals[0], [1.0, 1.0])
    assert not np.allclose(svpg.states[0], [1.0, 1.0]) and svpg.episode_steps[0] == 0


def _always(svpg, up):
    """Make every discrete particle choose ``up`` (booleans per dimension) with certainty."""
    with th.no_grad():
        for actor in svpg.actors:
            for param in actor.logits.parameters():
                param.zero_()
            actor.logits[-1].bias.copy_(th.where(th.as_tensor(up), 50.0, -50.0))


def test_discrete_task_mdp_steps_each_dimension_up_or_down_and_clips():
    svpg = SVPG(2, 2, rollout_length=2, max_step_length=0.05, seed=0)
    assert svpg.action_type == "discrete" and svpg.baseline == "previous_reward"
    _always(svpg, [True, False])
    svpg.states[:] = [[0.5, 0.5], [0.99, 0.02]]
    proposals = svpg.propose()
    np.testing.assert_allclose(proposals[:2], [[0.55, 0.45], [0.6, 0.4]])
    np.testing.assert_allclose(proposals[2:], [[1.0, 0.0], [1.0, 0.0]])  # clipped; the second step is stuck: reset
    assert svpg.episode_steps[1] == 0 and svpg.rollout[1]["dones"].tolist() == [False, True]


def test_previous_reward_baseline_credits_each_step_with_its_change_of_reward():
    svpg = SVPG(2, 1, rollout_length=3, normalize_advantage=False, seed=0)
    svpg.states[:] = 0.5  # no bound within reach: no reset
    svpg.propose()
    # internals are the point: update() consumes the advantages of the critic step without returning them
    advantages, _ = svpg._critic_step(np.array([1.0, 3.0, 2.0, 5.0, 5.0, 4.0], dtype=np.float32))
    # First states have no reward yet (advantage 0); then r_t - r_{t-1}.
    th.testing.assert_close(advantages[0], th.tensor([0.0, 2.0, -1.0]))
    th.testing.assert_close(advantages[1], th.tensor([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(svpg.state_rewards, [2.0, 4.0])
    svpg.propose([1, 1])
    advantages, _ = svpg._critic_step(np.array([2.5, 3.0], dtype=np.float32))
    th.testing.assert_close(th.cat(advantages), th.tensor([0.5, -1.0]))


def test_adr_defaults_presets_keep_the_adr_configuration():
    sampler = MetaADR.adr_defaults(n_particles=4, svpg_lr=1e-3)
    assert sampler.n_particles == 4 and sampler.svpg_lr == 1e-3
    assert (sampler.horizon, sampler.temperature, sampler.svpg_gamma, sampler.action_type) == (25, 10.0, 0.99, "continuous")
    sampler.bind(small_env().task_space)
    sampler.seed(0)
    assert sampler.svpg.baseline == "critic" and sampler.svpg.hidden_sizes == (100, 100)
    assert MetaADR().action_type == "discrete" and SVPG(2, 1).action_type == "discrete"


def test_toy_curriculum_finds_the_best_task_and_keeps_particles_distinct():
    target = np.array([0.8, 0.3])
    svpg = SVPG(4, 2, rollout_length=5, horizon=10**6, lr=1e-2, temperature=0.1, gamma=0.0, hidden_sizes=(32, 32), seed=0)
    for _ in range(300):
        proposals = svpg.propose()
        stats = svpg.update(-np.linalg.norm(proposals - target, axis=1))
    proposals = svpg.propose()
    assert np.linalg.norm(proposals.mean(axis=0) - target) < 0.1
    assert stats["parameter_spread"] > 0.1
    points = th.stack([th.nn.utils.parameters_to_vector(a.parameters()) for a in svpg.actors])
    assert pairwise_squared_distances(points)[~th.eye(4, dtype=th.bool)].min() > 1e-3


def test_discriminator_separates_different_transitions_and_not_identical_ones():
    rng = th.Generator().manual_seed(0)

    def transitions(shift, n=2000):
        return tuple(th.randn(n, 2, generator=rng) + shift for _ in range(3))

    pre, post = transitions(0.0), transitions(1.5)
    discriminator = TransitionDiscriminator(6, seed=0)
    discriminator.train(pre, post, n_updates=200)
    assert discriminator.accuracy(transitions(0.0), transitions(1.5)) > 0.9
    assert discriminator.reward(transitions(1.5)) > 0 > discriminator.reward(transitions(0.0))

    same = TransitionDiscriminator(6, seed=0)
    same.train(transitions(0.0), transitions(0.0), n_updates=200)
    assert 0.4 < same.accuracy(transitions(0.0), transitions(0.0)) < 0.6


def _linear_discriminator(**kwargs):
    """A discriminator on (s, a, s') in 1-D with no hidden layer and logit = s: weights fixed by hand."""
    discriminator = TransitionDiscriminator(3, hidden_sizes=(), seed=0, **kwargs)
    with th.no_grad():
        discriminator.network[0].weight.copy_(th.tensor([[1.0, 0.0, 0.0]]))
        discriminator.network[0].bias.zero_()
    return discriminator


def _transitions(states):
    states = th.tensor(states).reshape(-1, 1)
    return states, th.zeros_like(states), th.zeros_like(states)


def test_reward_forms_by_hand():
    logits = th.tensor([0.0, math.log(3.0)])  # D = 0.5 and 0.75
    assert log_probability_reward(logits) == pytest.approx(math.log(0.625 / 0.5))
    assert mean_logit_reward(logits) == pytest.approx(math.log(3.0) / 2)
    # The paper's form saturates at log 2 for confident logits; the mean logit keeps ranking them.
    assert log_probability_reward(th.tensor([20.0])) == pytest.approx(log_probability_reward(th.tensor([40.0])), abs=1e-6)
    assert mean_logit_reward(th.tensor([20.0, 40.0])) == pytest.approx(30.0)
    assert log_probability_reward(th.tensor([-100.0])) == pytest.approx(math.log(1e-8) - math.log(0.5))

    paper, logit = _linear_discriminator(), _linear_discriminator(reward_form="mean_logit")
    assert paper.reward_form == "log_probability" and paper.label_smoothing == 0.0  # the defaults are the paper's
    transitions = _transitions([0.0, math.log(3.0)])
    assert paper.reward(transitions) == pytest.approx(math.log(1.25))
    assert logit.reward(transitions) == pytest.approx(math.log(3.0) / 2)


def test_label_smoothing_targets_and_loss_by_hand():
    th.testing.assert_close(smoothed_labels(2, 3, 0.2), th.tensor([0.1, 0.1, 0.9, 0.9, 0.9]))
    assert th.equal(smoothed_labels(2, 2, 0.0), th.cat([th.zeros(2), th.ones(2)]))
    # Pre transitions all have logit -1, post ones +1; BCE with targets eps/2 and 1 - eps/2 is, for both classes,
    # -((1 - eps/2) log sigmoid(1) + (eps/2) log sigmoid(-1)), taken before the Adam step.
    pre, post = _transitions([-1.0] * 5), _transitions([1.0] * 5)
    for eps in (0.0, 0.2):
        loss = _linear_discriminator(label_smoothing=eps, batch_size=4).train(pre, post, n_updates=1)["loss"]
        expected = -((1 - eps / 2) * math.log(1 / (1 + math.exp(-1))) + (eps / 2) * math.log(1 / (1 + math.exp(1))))
        assert loss == pytest.approx(expected, rel=1e-6)


def test_discriminator_reset_rebuilds_network_and_optimizer():
    discriminator = TransitionDiscriminator(6, hidden_sizes=(8,), seed=0)
    pre, post = (tuple(th.randn(50, 2, generator=th.Generator().manual_seed(i)) for _ in range(3)) for i in (0, 1))
    discriminator.train(pre, post, n_updates=3)
    trained = [p.clone() for p in discriminator.network.parameters()]
    discriminator.reset(7)
    fresh = TransitionDiscriminator(6, hidden_sizes=(8,), seed=0)
    fresh.reset(7)
    for a, b, c in zip(discriminator.network.parameters(), fresh.network.parameters(), trained):
        assert th.equal(a, b) and not th.equal(a, c)
    assert discriminator.optimizer.state_dict()["state"] == {}


def test_proposals_cover_exactly_the_requested_tasks():
    sampler = MetaADR.adr_defaults(n_particles=10, rollout_length=5)  # continuous steps: no proposal repeats
    sampler.bind(small_env().task_space)
    sampler.seed(0)
    assert sampler.steps_per_particle(20) == [2] * 10
    assert sampler.steps_per_particle(23) == [3, 3, 3] + [2] * 7
    assert sampler.steps_per_particle(120) == [5] * 10
    tasks = sampler.sample_tasks(120)  # 50 proposals, each on 2 or 3 tasks
    assert tasks.shape == (120, 2) and len(np.unique(tasks, axis=0)) == 50
    assert np.all((tasks >= -0.5) & (tasks <= 0.5))
    with pytest.warns(UserWarning, match="take no step"):
        assert sampler.sample_tasks(7).shape == (7, 2)


def test_maml_with_meta_adr_trains_logs_and_resumes_identically():
    model = MAML(
        "MlpPolicy",
        small_env(),
        sampler=MetaADR(n_particles=2, rollout_length=2, hidden_sizes=(8,)),
        meta_batch_size=4,
        fast_batch_size=3,
        seed=0,
    )
    capture = CaptureLogger()
    model.set_logger(capture)
    model.learn(300)
    for key in (
        "curriculum/discriminator_loss",
        "curriculum/discriminator_accuracy",
        "curriculum/reward_mean",
        "curriculum/particle_spread",
        "curriculum/task_mean_0",
        "curriculum/task_mean_1",
    ):
        assert key in capture.dumped[-1], key
    assert len(model.sampler.history) == model.n_iterations and model.sampler.history[0].shape == (4, 2)

    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = MAML.load(buffer, env=small_env())
    assert isinstance(loaded.sampler, MetaADR) and len(loaded.sampler.history) == len(model.sampler.history)
    for a, b in zip(model.sampler.svpg.actors.parameters(), loaded.sampler.svpg.actors.parameters()):
        assert th.equal(a, b)
    model.learn(200, reset_num_timesteps=False)
    loaded.learn(200, reset_num_timesteps=False)
    for (name, a), b in zip(model.policy.state_dict().items(), loaded.policy.state_dict().values()):
        assert th.equal(a, b), name
    np.testing.assert_array_equal(model.sampler.history[-1], loaded.sampler.history[-1])
    for a, b in zip(model.sampler.discriminator.network.parameters(), loaded.sampler.discriminator.network.parameters()):
        assert th.equal(a, b)


def test_meta_adr_discriminator_options_train_log_and_resume_identically(deterministic_torch):
    def make(env):
        sampler = MetaADR(
            n_particles=2,
            rollout_length=2,
            hidden_sizes=(8,),
            discriminator_hidden_sizes=(8,),
            discriminator_updates=3,
            reward_form="mean_logit",
            label_smoothing=0.2,
            discriminator_reset_every=2,
        )
        return MAML("MlpPolicy", env, sampler=sampler, meta_batch_size=4, fast_batch_size=2, seed=0)

    model = make(small_env(5))
    capture = CaptureLogger()
    model.set_logger(capture)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(3))
    rewards = model.sampler.last_task_rewards
    assert rewards.shape == (4,)
    dumped = capture.dumped[-1]
    assert dumped["curriculum/reward_spread"] == pytest.approx(rewards.std())
    assert (dumped["curriculum/reward_min"], dumped["curriculum/reward_max"]) == (rewards.min(), rewards.max())
    assert 0.0 <= dumped["curriculum/discriminator_accuracy"] <= 1.0

    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = MAML.load(buffer, env=small_env(5))
    assert (loaded.sampler.reward_form, loaded.sampler.label_smoothing, loaded.sampler.discriminator_reset_every) == (
        "mean_logit",
        0.2,
        2,
    )
    assert loaded.sampler.discriminator.label_smoothing == 0.2
    for run in (model, loaded):
        run.learn(10**6, callback=StopTrainingOnMaxIterations(3), reset_num_timesteps=False)
    for (name, a), b in zip(model.policy.state_dict().items(), loaded.policy.state_dict().values()):
        assert th.equal(a, b), name
    for a, b in zip(model.sampler.discriminator.network.parameters(), loaded.sampler.discriminator.network.parameters()):
        assert th.equal(a, b)
    np.testing.assert_array_equal(model.sampler.last_task_rewards, loaded.sampler.last_task_rewards)
    # Rebuilt before training at iterations 2 and 4: Adam has taken only the 3 + 3 steps of iterations 4 and 5.
    for run in (model, loaded):
        steps = {int(state["step"]) for state in run.sampler.discriminator.optimizer.state.values()}
        assert run.n_iterations == 6 and steps == {6}


def test_history_holds_only_completed_iterations():
    sampler = MetaADR(n_particles=2, hidden_sizes=(8,))
    model = MAML("MlpPolicy", small_env(), sampler=sampler, meta_batch_size=4, fast_batch_size=2)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(2))
    # The third iteration sampled tasks before the callback cancelled it: they were never trained on.
    assert model.n_iterations == 2 and len(model.sampler.history) == 2


def test_meta_adr_wrapper_as_env_and_warmup():
    env = MetaADRTaskWrapper(small_env(), n_particles=2, rollout_length=2, warmup_iterations=2, hidden_sizes=(8,))
    model = MAML("MlpPolicy", env, meta_batch_size=4, fast_batch_size=2, seed=0)
    assert isinstance(model.sampler, MetaADR)
    model.learn(200)
    assert model.sampler.iteration >= 2 and model.sampler.discriminator is not None


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_particles": 1}, "n_particles"),
        ({"max_step_length": 0.0}, "max_step_length"),
        ({"temperature": -1.0}, "temperature"),
        ({"svpg_lr": 0.0}, "lr"),
        ({"discriminator_lr": 0.0}, "discriminator_lr"),
        ({"rollout_length": 0}, "rollout_length"),
        ({"reward_form": "logit"}, "reward_form must be one of 'log_probability', 'mean_logit', got 'logit'"),
        ({"label_smoothing": 1.0}, r"label_smoothing must be a number in \[0, 1\), got 1.0"),
        ({"label_smoothing": -0.1}, "label_smoothing"),
        ({"discriminator_reset_every": 0}, "discriminator_reset_every must be an integer >= 1"),
        ({"discriminator_reset_every": 2.5}, "discriminator_reset_every"),
    ],
)
def test_meta_adr_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MetaADR(**kwargs)


def test_discriminator_bad_arguments():
    with pytest.raises(ValueError, match="reward_form"):
        TransitionDiscriminator(6, reward_form="probability")
    with pytest.raises(ValueError, match="label_smoothing"):
        TransitionDiscriminator(6, label_smoothing=float("nan"))


def test_meta_adr_needs_a_box_task_space():
    with pytest.raises(ValueError, match="Box"):
        MetaADR().bind(spaces.Discrete(3))
    with pytest.raises(ValueError, match="flat"):
        MetaADR().bind(spaces.Box(0, 1, (2, 2)))
    sampler = MetaADR(n_particles=2)
    sampler.bind(spaces.Box(-1.0, 3.0, (2,)))  # a flat box binds: its bounds become the sampler's
    assert sampler.is_bound and sampler.task_space.shape == (2,)
    assert sampler.task_space.low.tolist() == [-1.0, -1.0] and sampler.task_space.high.tolist() == [3.0, 3.0]
    tasks = sampler.sample_tasks(4)
    assert tasks.shape == (4, 2) and np.all((tasks >= -1.0) & (tasks <= 3.0))


def test_curriculum_plots_and_csv(tmp_path):
    from sb3_meta.common.plotting import plot_curriculum, save_curriculum_csv

    model = MAML(
        "MlpPolicy",
        small_env(),
        sampler=MetaADR(n_particles=2, rollout_length=2, hidden_sizes=(8,)),
        meta_batch_size=4,
        fast_batch_size=2,
        seed=0,
    )
    model.learn(200)
    figure = plot_curriculum(model, path=tmp_path / "curriculum.png")
    assert (tmp_path / "curriculum.png").stat().st_size > 0 and len(figure.axes) == 2  # scatter + colour bar
    assert len(figure.axes[0].patches) == 1  # the training box
    one_d = [np.random.default_rng(i).uniform(0, 2, size=(5, 1)) for i in range(4)]
    plot_curriculum(one_d, task_space=spaces.Box(0.0, 2.0, (1,)), path=tmp_path / "curve.pdf")
    assert (tmp_path / "curve.pdf").exists()
    rows = save_curriculum_csv(model, tmp_path / "curriculum.csv").read_text().strip().splitlines()
    assert rows[0] == "iteration,task_0,task_1" and len(rows) == 1 + 4 * len(model.sampler.history)
    with pytest.raises(ValueError, match="No curriculum history"):
        plot_curriculum(MAML("MlpPolicy", small_env()))
