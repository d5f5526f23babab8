"""Reptile with SB3's on-policy algorithms as the inner learner: the meta-update, resume, evaluation, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback

import sb3_meta
from sb3_meta import MetaADR, Reptile, StopTrainingOnMaxIterations, evaluate_adaptation
from sb3_meta.reptile import reptile_direction

INNER = {"n_steps": 20, "batch_size": 20, "n_epochs": 2}


def _env():
    return sb3_meta.envs.Navigation2DEnv(max_episode_steps=10)


def _model(**kwargs) -> Reptile:
    settings = {"inner_kwargs": INNER, "n_inner_updates": 2, "meta_batch_size": 3, "n_episodes": 4, "seed": 0, "threads": 1}
    return Reptile("MlpPolicy", _env(), **{**settings, **kwargs})


def _params(model: Reptile) -> dict[str, th.Tensor]:
    return {name: value.detach().clone() for name, value in model.policy.named_parameters()}


def _learn(model: Reptile, iterations: int, *callbacks: BaseCallback, reset: bool = True) -> Reptile:
    return model.learn(10**7, callback=[StopTrainingOnMaxIterations(iterations), *callbacks], reset_num_timesteps=reset)


def test_the_direction_by_hand():
    theta = {"w": th.tensor([1.0, 2.0]), "b": th.tensor([0.5])}
    adapted = [{"w": th.tensor([3.0, 2.0]), "b": th.tensor([1.5])}, {"w": th.tensor([1.0, 0.0]), "b": th.tensor([0.5])}]
    direction = reptile_direction(theta, adapted)
    # mean of (2, 0) and (0, -2) is (1, -1); mean of 1 and 0 is 0.5
    assert th.equal(direction["w"], th.tensor([1.0, -1.0])) and th.equal(direction["b"], th.tensor([0.5]))
    with pytest.raises(ValueError, match="at least one task"):
        reptile_direction(theta, [])


class AdaptedRecorder(BaseCallback):
    """The meta-parameters at each rollout start and the adapted parameters at its end."""

    def __init__(self) -> None:
        super().__init__()
        self.theta: list[dict[str, th.Tensor]] = []
        self.adapted: list[list[dict[str, th.Tensor]]] = []

    def _on_rollout_start(self) -> None:
        self.theta.append({k: v.detach().clone() for k, v in self.model.policy.named_parameters()})

    def _on_rollout_end(self) -> None:
        self.adapted.append(self.locals["adapted_params"])

    def _on_step(self) -> bool:
        return True


def test_one_meta_step_is_theta_plus_epsilon_times_the_mean_difference():
    model = _model(meta_step_size=0.3)
    recorder = AdaptedRecorder()
    _learn(model, 1, recorder)
    theta, adapted = recorder.theta[0], recorder.adapted[0]
    assert len(adapted) == 3 and not th.equal(adapted[0]["log_std"], adapted[1]["log_std"])  # each task its own
    for name, value in _params(model).items():
        expected = theta[name] + 0.3 * th.stack([a[name] - theta[name] for a in adapted]).mean(dim=0)
        th.testing.assert_close(value, expected, rtol=0, atol=1e-6)


def test_a_zero_step_size_leaves_theta_unchanged():
    model = _model(meta_step_size=0.0)
    before = _params(model)
    _learn(model, 2)
    assert model.n_iterations == 2
    assert all(th.equal(value, before[name]) for name, value in _params(model).items())


@pytest.mark.parametrize("sampler", [None, "meta-adr"])
def test_stop_save_load_continue_equals_an_uninterrupted_run(tmp_path, sampler):
    def make():
        return _model(sampler=MetaADR(n_particles=2, rollout_length=1) if sampler else None)

    straight = _learn(make(), 4)
    stopped = _learn(make(), 2)
    stopped.save(tmp_path / "reptile.zip")
    resumed = Reptile.load(tmp_path / "reptile.zip", env=_env())
    _learn(resumed, 2, reset=False)
    assert resumed.n_iterations == 4 and resumed.num_timesteps == straight.num_timesteps
    for name, value in _params(straight).items():
        assert th.equal(value, _params(resumed)[name]), name


def test_evaluation_adapts_with_the_inner_algorithm():
    model = _learn(_model(), 1)
    tasks = np.array([[0.2, -0.1], [-0.3, 0.3]])
    results = evaluate_adaptation(model, _env(), tasks, n_episodes=3, n_steps=1, seed=0)
    assert results.pre_mean.shape == (2,) and np.all(np.isfinite(results.post_mean))
    assert not np.allclose(results.pre_mean, results.post_mean)  # the adapted policies act differently
    unadapted = evaluate_adaptation(model, _env(), tasks, n_episodes=3, n_steps=0, seed=0)
    assert np.all(np.isfinite(unadapted.post_mean))
    policy = model.adapt([0.2, -0.1])
    action, _ = policy.predict(np.zeros(2, dtype=np.float32), deterministic=True)
    assert action.shape == (2,)


@pytest.mark.parametrize("inner", [A2C, "trpo"])
def test_other_on_policy_inner_algorithms_train(inner):
    kwargs = {"n_steps": 20} if inner is A2C else {"n_steps": 20, "batch_size": 20}
    model = _learn(_model(inner_algorithm=inner, inner_kwargs=kwargs), 1)
    assert model.n_iterations == 1


def test_a_meta_optimizer_steps_on_the_meta_gradient_and_its_state_is_saved(tmp_path):
    model = _learn(_model(meta_optimizer_class=th.optim.Adam, meta_step_size=0.01), 2)
    assert model.meta_optimizer is not None and model.meta_optimizer.state
    model.save(tmp_path / "adam.zip")
    loaded = Reptile.load(tmp_path / "adam.zip", env=_env())
    step = next(iter(loaded.meta_optimizer.state.values()))["step"]
    assert float(step) == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"inner_algorithm": "dreamer"}, "Unknown inner algorithm 'dreamer'"),
        ({"inner_algorithm": SAC}, "does not take off-policy inner algorithms such as SAC"),
        ({"inner_algorithm": "td3"}, "off-policy"),
        ({"n_inner_updates": 0}, "n_inner_updates must be an integer >= 1"),
        ({"meta_step_size": -0.1}, "meta_step_size must be >= 0"),
        ({"inner_kwargs": {"n_step": 20}}, "PPO does not take 'n_step'"),
        ({"inner_kwargs": {"seed": 3}}, "may not set 'seed'"),
        ({"meta_optimizer_class": "adam"}, "meta_optimizer_class must be a torch.optim.Optimizer class"),
    ],
)
def test_bad_arguments_are_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message) as error:
        _model(**kwargs)
    assert "\n" not in str(error.value)


def test_ppo_by_class_or_name():
    assert _model(inner_algorithm=PPO).inner_algorithm is PPO and _model(inner_algorithm="PPO").inner_algorithm is PPO


REPTILE_KWARGS = {"inner_algorithm": "ppo", "inner_kwargs": {"n_steps": 10, "batch_size": 10, "n_epochs": 1}, "n_episodes": 2}


def test_a_run_config_names_reptile_and_its_inner_algorithm(tmp_path):
    from sb3_meta.experiments.config import ConfigError, RunConfig
    from sb3_meta.experiments.runner import train_run

    data = {
        "env": "sb3_meta/Navigation2D-v0",
        "env_kwargs": {"max_episode_steps": 5},
        "algorithm": "reptile",
        "reptile_kwargs": {**REPTILE_KWARGS, "meta_batch_size": 2},
        "iterations": 2,
        "checkpoint_freq": 1,
        "evaluation": {"tasks": [[0.1, 0.1]], "n_episodes": 2, "n_steps": 1},
    }
    config = RunConfig.from_dict(data)
    assert isinstance(config.make_model(), Reptile) and config.to_dict()["algorithm"] == "reptile"
    summary = train_run(config, tmp_path / "run")
    assert summary["iterations"] == 2 and "post_mean" in str(summary["evaluation"])
    assert "algorithm" not in RunConfig.from_dict({"env": "sb3_meta/Navigation2D-v0"}).to_dict()  # MAML's as before
    with pytest.raises(ConfigError, match="reptile_kwargs: Reptile: n_inner_updates must be"):
        RunConfig.from_dict({**data, "reptile_kwargs": {"n_inner_updates": 0}})
    with pytest.raises(ConfigError, match="maml_kwargs: are MAML's arguments"):
        RunConfig.from_dict({**data, "maml_kwargs": {"fast_lr": 0.2}})
    with pytest.raises(ConfigError, match="unknown algorithm 'pearl'"):
        RunConfig.from_dict({**data, "algorithm": "pearl"})


def test_a_sweep_compares_maml_and_reptile_and_reports_them(tmp_path):
    import io

    import yaml

    from sb3_meta.experiments.report import write_report
    from sb3_meta.experiments.sweep import run_sweep
    from sb3_meta.experiments.sweep_config import load_sweep_config, package_config_dir

    data = yaml.safe_load((package_config_dir() / "tiny.yaml").read_text())
    data.update(name="tiny-reptile", seeds=[0], distributions=data["distributions"][:1])
    data["samplers"] = [
        "uniform",
        {
            "label": "reptile",
            "sampler": "uniform",
            "algorithm": "reptile",
            "reptile_kwargs": {**REPTILE_KWARGS, "meta_batch_size": 2},
        },
    ]
    data["report"] = {
        "claims": [
            {
                "claim": "Reptile is better",
                "kind": "better",
                "sampler": "reptile",
                "baseline": "uniform",
                "metric": "all_post_mean",
            }
        ]
    }
    path = tmp_path / "tiny-reptile.yaml"
    path.write_text(yaml.safe_dump(data))
    sweep = load_sweep_config(path)
    assert [run.config.algorithm for run in sweep.runs] == ["maml", "reptile"]
    run_sweep(sweep, tmp_path / "out", workers=1, stream=io.StringIO())
    files = write_report(sweep, tmp_path / "out", stream=io.StringIO())
    assert "claims.md" in files and "reptile" in (tmp_path / "out" / "report" / "summary.md").read_text()


def test_the_command_line_trains_reptile(tmp_path, capsys):
    import json

    from sb3_meta.cli import main

    args = ["train", "--algorithm", "reptile", "--reptile-kwargs", json.dumps(REPTILE_KWARGS), "--meta-batch-size", "2"]
    args += [
        "--env-kwargs",
        '{"max_episode_steps": 5}',
        "--iterations",
        "1",
        "--run-dir",
        str(tmp_path / "r"),
        "--no-progress-bar",
    ]
    assert main(args) == 0
    assert json.loads((tmp_path / "r" / "config.json").read_text())["reptile_kwargs"]["meta_batch_size"] == 2
    assert main([*args[:-3], "--fast-lr", "0.2", "--run-dir", str(tmp_path / "s"), "--no-progress-bar"]) == 2
    assert "--fast-lr is a MAML setting" in capsys.readouterr().err


def test_meta_eval_callback_evaluates_reptile():
    from sb3_meta import MetaEvalCallback

    callback = MetaEvalCallback(_env(), [[0.1, 0.1]], eval_freq=1, n_episodes=2, n_steps=1, verbose=0)
    _learn(_model(), 2, callback)
    assert len(callback.post_returns) >= 2
