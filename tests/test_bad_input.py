"""Bad input gives a clear ValueError and changes nothing."""

import zipfile

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import sb3_meta
from sb3_meta import MAML, MetaADR, Uniform, UniformTaskWrapper, evaluate_adaptation, task_grid
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.results import AdaptationResults, merge_results
from sb3_meta.envs import TaskEnv
from sb3_meta.evaluation import MetaEvalCallback
from sb3_meta.experiments.config import ConfigError, RunConfig
from tests.conftest import small_env


class DiscreteTaskEnv(TaskEnv):
    def __init__(self):
        super().__init__(-1.0, 1.0, (1,))
        self.observation_space = spaces.Box(-1, 1, (1,))
        self.action_space = spaces.Discrete(2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"meta_batch_size": 0}, "meta_batch_size"),
        ({"fast_batch_size": 0}, "fast_batch_size"),
        ({"fast_batch_size": 2.5}, "fast_batch_size"),
        ({"fast_lr": 0.0}, "fast_lr"),
        ({"fast_lr": -1.0}, "fast_lr"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"n_inner_steps": -1}, "n_inner_steps"),
        ({"gamma": 1.5}, "gamma"),
        ({"line_search_shrinking_factor": 1.0}, "line_search_shrinking_factor"),
        ({"sampler": "uniform"}, "TaskSampler"),
        ({"first_order": "false"}, "first_order must be True or False"),
        ({"normalize_advantage": "no"}, "normalize_advantage must be True or False"),
        ({"gamma": "0.9"}, "gamma must be a finite number"),
        ({"cg_damping": "x"}, "cg_damping must be a finite number"),
        ({"policy_kwargs": {"net_arch": [0]}}, r"policy_kwargs\['net_arch'\]"),
        ({"policy_kwargs": {"net_arch": 64}}, r"policy_kwargs\['net_arch'\]"),
        ({"policy_kwargs": {"activation_fn": "tanh"}}, "torch.nn.Module class"),
        ({"policy_kwargs": {"log_std_init": float("nan")}}, "log_std_init"),
        ({"policy_kwargs": {"bogus": 1}}, "Unknown policy_kwargs"),
        ({"policy_kwargs": [1]}, "policy_kwargs must be a dict"),
        ({"seed": -1}, "seed must be None or an integer"),
        ({"seed": 1.5}, "seed must be None or an integer"),
        ({"device": "foo"}, "device must be"),
        ({"vec_env_cls": "foo"}, "vec_env_cls must be a TaskVecEnv subclass"),
    ],
)
def test_bad_hyperparameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MAML("MlpPolicy", small_env(), **kwargs)


def test_unknown_policy():
    with pytest.raises(ValueError, match="Unknown policy"):
        MAML("CnnPolicy", small_env())


def test_env_without_task_protocol():
    with pytest.raises(ValueError, match="not a task environment"):
        MAML("MlpPolicy", "Pendulum-v1")


def test_unknown_env_id():
    with pytest.raises(ValueError, match="Cannot make env"):
        MAML("MlpPolicy", "sb3_meta/DoesNotExist-v0")


def test_non_box_action_space():
    with pytest.raises(ValueError, match="Box"):
        MAML("MlpPolicy", DiscreteTaskEnv())


def test_no_env():
    with pytest.raises(ValueError, match="needs a task env"):
        MAML("MlpPolicy", None)


def test_wrapper_and_sampler_together():
    with pytest.raises(ValueError, match="either the wrapper or"):
        MAML("MlpPolicy", UniformTaskWrapper(small_env()), sampler=Uniform())


def test_sampler_box_errors():
    with pytest.raises(ValueError, match="both"):
        Uniform(low=0.0)
    with pytest.raises(ValueError, match="low=1.0 must be strictly below high=0.0"):  # the sampler's names, not the env's
        UniformTaskWrapper(small_env(), low=1.0, high=0.0)
    with pytest.raises(ValueError, match="shape"):
        UniformTaskWrapper(small_env(), low=[0, 0, 0], high=[1, 1, 1])


def test_wrong_task_shapes(model):
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    with pytest.raises(ValueError, match="shape"):
        model.adapt([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="NaN"):
        model.adapt([np.nan, 0.2])
    with pytest.raises(ValueError, match="shape"):
        evaluate_adaptation(model, small_env(), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="empty"):
        evaluate_adaptation(model, small_env(), np.zeros((0, 2)))
    assert all((before[k] == v).all() for k, v in model.policy.state_dict().items())


def test_evaluate_needs_a_maml_model():
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match=r"needs a sb3_meta model \(MAML, Reptile\), got PPO"):
        evaluate_adaptation(PPO("MlpPolicy", "Pendulum-v1"), small_env(), np.zeros((1, 2)))


def test_set_env_with_wrong_spaces(model):
    with pytest.raises(ValueError):
        model.set_env(gym.make("Pendulum-v1"))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"fast_lr": -1.0}, "fast_lr"),
        ({"n_inner_steps": -1}, "n_inner_steps"),
        ({"first_order": "no"}, "first_order"),
        ({"sampler": "x"}, "TaskSampler"),
        ({"bogus": 1}, "unknown keyword arguments"),
    ],
)
def test_load_checks_what_it_overrides(tmp_path, kwargs, message):
    MAML("MlpPolicy", small_env()).save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match=message):
        MAML.load(tmp_path / "m.zip", env=small_env(), **kwargs)
    assert MAML.load(tmp_path / "m.zip", env=small_env(), fast_lr=0.2).fast_lr == 0.2


def test_a_sampler_bound_to_another_box_is_refused():
    sampler = Uniform()
    MAML("MlpPolicy", small_env(), sampler=sampler)
    MAML("MlpPolicy", small_env(), sampler=sampler)  # the same box: its state carries over, as the caller meant
    with pytest.raises(ValueError, match="bound to the task box"):
        MAML("MlpPolicy", sb3_meta.envs.Navigation2DEnv(-2.0, 2.0, max_episode_steps=10), sampler=sampler)


def test_evaluation_checks_the_env_against_the_model():
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2)
    with pytest.raises(ValueError, match="Cannot make env"):
        evaluate_adaptation(model, "Nope-v0", [[0.0, 0.0]], n_episodes=1)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate_adaptation(model, None, [[0.0, 0.0]], n_episodes=1.5)
    with pytest.raises(ValueError, match="n_episodes"):
        model.adapt([0.0, 0.0], n_episodes=1.5)
    line = DiscreteTaskEnv()
    line.action_space = model.action_space
    line.observation_space = model.observation_space
    with pytest.raises(ValueError, match=r"tasks have shape \(1,\)"):
        evaluate_adaptation(model, line, [[0.0]], n_episodes=1)


def test_non_finite_episodes_are_named_before_the_baseline_fit():
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2)
    with pytest.raises(ValueError, match=r"task 0 .* non-finite rewards"):
        model.adapt([1e300, 0.0])


def test_learn_checks_its_counts():
    model = MAML("MlpPolicy", small_env(), meta_batch_size=2, fast_batch_size=2)
    with pytest.raises(ValueError, match="log_interval"):
        model.learn(1, log_interval=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        model.learn("100")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"discriminator_updates": 2.5}, "discriminator_updates"),
        ({"discriminator_batch_size": 0}, "discriminator_batch_size"),
        ({"hidden_sizes": (0,)}, "hidden_sizes"),
        ({"discriminator_hidden_sizes": (-5,)}, "discriminator_hidden_sizes"),
        ({"normalize_advantage": "no"}, "normalize_advantage"),
        ({"discriminator_lr": "x"}, "discriminator_lr"),
        ({"warmup_iterations": 1.5}, "warmup_iterations"),
    ],
)
def test_meta_adr_checks_its_arguments_before_training(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MetaADR(**kwargs)


def test_task_grid_refuses_grids_too_large_to_build():
    with pytest.raises(ValueError, match="1e\\+12 tasks"):
        task_grid(0.0, 1.0, 1e-6)
    with pytest.raises(ValueError, match="dim must be an integer"):
        task_grid(0.0, 1.0, 0.5, dim=1.5)


def test_a_run_config_with_non_finite_evaluation_tasks_fails_before_training():
    data = {"env": "sb3_meta/Navigation2D-v0", "evaluation": {"tasks": [[0.0, 0.0], [float("nan"), 0.0]]}}
    with pytest.raises(ConfigError, match=r"evaluation\.tasks.*task 1 \[nan, 0\.0\] is not finite"):
        RunConfig.from_dict(data, source="run.yaml")


def test_results_files_of_another_shape_are_named(tmp_path):
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "ragged.json").write_text(
        '{"task_0": [1, 2], "pre_mean": [1], "pre_std": [1], "post_mean": [1], "post_std": [1], "in_distribution": [1]}'
    )
    with pytest.raises(ValueError, match="expected a JSON object of columns"):
        AdaptationResults.load(tmp_path / "list.json")
    with pytest.raises(ValueError, match="columns differ in length"):
        AdaptationResults.load(tmp_path / "ragged.json")


def test_a_run_config_with_a_seed_numpy_cannot_take_fails_naming_it():
    with pytest.raises(ConfigError, match="seed: must lie in"):
        RunConfig.from_dict({"env": "sb3_meta/Navigation2D-v0", "seed": -1}, source="run.yaml")


def test_sampler_bounds_and_eval_callback_arguments_are_named():
    with pytest.raises(ValueError, match="Uniform: low=1 must be strictly below high=-1"):
        Uniform(1, -1)
    with pytest.raises(ValueError, match="Cannot make env 'Nope-v0'"):
        MetaEvalCallback("Nope-v0", [[0.0, 0.0]])
    with pytest.raises(ValueError, match="MetaEvalCallback: n_episodes must be an integer >= 1"):
        MetaEvalCallback(small_env(), [[0.0, 0.0]], n_episodes=0)


def test_load_names_an_unknown_device(tmp_path):
    MAML("MlpPolicy", small_env()).save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match="device must be"):
        MAML.load(tmp_path / "m.zip", env=small_env(), device="foo")


def test_load_names_a_path_of_another_type_and_a_corrupted_data_member(tmp_path):
    MAML("MlpPolicy", small_env()).save(tmp_path / "m.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as saved, zipfile.ZipFile(tmp_path / "bad.zip", "w") as bad:
        for name in saved.namelist():
            bad.writestr(name, b"not json" if name == "data" else saved.read(name))
    with pytest.raises(ValueError, match="the file is corrupted"):
        MAML.load(tmp_path / "bad.zip", env=small_env())
    with pytest.raises(ValueError, match="needs a file path or an open binary file"):
        MAML.load(123)


def test_counts_and_discounts_of_callbacks_and_particles_are_checked():
    with pytest.raises(ValueError, match="max_iterations must be an integer"):
        StopTrainingOnMaxIterations(1.5)
    with pytest.raises(ValueError, match="svpg_gamma"):
        MetaADR(svpg_gamma="x")


def test_merge_results_names_what_it_was_given():
    with pytest.raises(ValueError, match="at least one AdaptationResults \\(and nothing else\\)"):
        merge_results([1, 2])
