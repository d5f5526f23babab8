"""Renamed names (issue 18, SB3's ``n_`` for counts): every old name still works, with a DeprecationWarning that
names the new one; models saved and run folders written with the old names load and resume without one."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import yaml

from sb3_meta import MAML, MetaEvalCallback, evaluate_adaptation, task_grid
from sb3_meta.cli import build_parser, main, run_config_from_args
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.evaluation import record_adaptation
from sb3_meta.experiments.config import ConfigError, EvaluationConfig, RunConfig, load_run_config
from sb3_meta.experiments.runner import train_run
from sb3_meta.experiments.sweep_config import load_sweep_config, package_config_dir
from sb3_meta.utils.deprecation import RenamedAttribute, rename_keys, renamed_kwargs
from tests.conftest import SMALL, cli_train_args, small_env

RENAMED = "sb3-meta renamed"


def _renamed_warnings(record: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, DeprecationWarning) and RENAMED in str(w.message)]


@pytest.fixture
def no_renamed_warning():
    """Turn this package's rename warnings into errors (what must load silently)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=RENAMED, category=DeprecationWarning)
        yield


# ------------------------------------------------------------------------------------------------------ the helper


def test_renamed_kwargs_maps_the_old_keyword_warns_at_the_caller_and_refuses_both():
    @renamed_kwargs(old_count="n_count")
    def count(n_count: int = 0) -> int:
        return n_count

    with pytest.warns(DeprecationWarning, match="'old_count' to 'n_count'.*use 'n_count'") as record:
        assert count(old_count=3) == 3
    assert record[0].filename == __file__  # the warning points at the code that used the old name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert count(n_count=2) == 2 and count(1) == 1
    with pytest.raises(TypeError, match="both 'old_count' and 'n_count'"):
        count(old_count=1, n_count=2)


def test_rename_keys_keeps_the_order_and_warns_only_when_asked():
    with pytest.warns(DeprecationWarning, match=r"'b' to 'c' \(here\)"):
        assert list(rename_keys({"a": 1, "b": 2}, {"b": "c"}, "here")) == ["a", "c"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rename_keys({"b": 2}, {"b": "c"}, warn=False) == {"c": 2}


def test_renamed_attribute_reads_and_sets_the_new_one_or_is_read_only():
    class Box:
        old = RenamedAttribute[int]("new")
        frozen = RenamedAttribute[int]("new", settable=False)

        def __init__(self) -> None:
            self.new = 1

    box = Box()
    with pytest.warns(DeprecationWarning, match="'Box.old' to 'Box.new'"):
        box.old = 5
    with pytest.warns(DeprecationWarning, match="'Box.frozen' to 'Box.new'"):
        assert box.frozen == 5 and box.new == 5
    with pytest.raises(AttributeError, match="read-only"):
        box.frozen = 1


# ----------------------------------------------------------------------------------------------------- the model


def test_maml_num_inner_steps_keyword_and_attribute_still_work_and_warn(env, no_renamed_warning):
    with pytest.warns(DeprecationWarning, match="'num_inner_steps' to 'n_inner_steps' \\(MAML\\(\\)\\)"):
        model = MAML("MlpPolicy", env, seed=0, device="cpu", num_inner_steps=2, **SMALL)
    assert model.n_inner_steps == 2 and "num_inner_steps" not in model.__dict__
    with pytest.warns(DeprecationWarning, match="'MAML.num_inner_steps' to 'MAML.n_inner_steps'"):
        assert model.num_inner_steps == 2
    with pytest.warns(DeprecationWarning, match="'MAML.num_inner_steps' to 'MAML.n_inner_steps'"):
        model.num_inner_steps = 0  # tests of the maths set it
    assert model.n_inner_steps == 0
    with pytest.raises(TypeError, match="both 'num_inner_steps' and 'n_inner_steps'"):
        MAML("MlpPolicy", env, num_inner_steps=1, n_inner_steps=1)


def test_num_iterations_still_works_and_warns(env, no_renamed_warning):
    model = MAML("MlpPolicy", env, seed=0, device="cpu", **SMALL)
    model.learn(model.max_timesteps_per_iteration, callback=StopTrainingOnMaxIterations(1))
    with pytest.warns(DeprecationWarning, match="'MAML.num_iterations' to 'MAML.n_iterations'"):
        assert model.num_iterations == model.n_iterations == 1


def test_adapt_and_adapt_to_tasks_num_steps_still_work_and_warn(model, no_renamed_warning):
    task = np.array([0.3, -0.2])
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(MAML.adapt\\(\\)\\)"):
        same = model.adapt(task, num_steps=0)
    for name, param in same.state_dict().items():
        np.testing.assert_array_equal(param.numpy(), model.policy.state_dict()[name].numpy())
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(MAML.adapt_to_tasks\\(\\)\\)"):
        result = model.adapt_to_tasks(task[None], n_episodes=2, num_steps=1)
    assert result is not None and len(result[0]) == 1


def test_a_model_saved_before_the_rename_loads_silently(env, tmp_path, no_renamed_warning):
    model = MAML("MlpPolicy", env, seed=0, device="cpu", n_inner_steps=2, **SMALL)
    # What SB3's save pickled before the rename: the instance's __dict__, with the attribute's old name.
    model.__dict__["num_inner_steps"] = model.__dict__.pop("n_inner_steps")
    model.save(tmp_path / "old.zip")
    loaded = MAML.load(tmp_path / "old.zip", env=small_env(), device="cpu")
    assert loaded.n_inner_steps == 2 and "num_inner_steps" not in loaded.__dict__
    assert loaded.max_timesteps_per_iteration == SMALL["meta_batch_size"] * SMALL["fast_batch_size"] * 10 * 3
    loaded.save(tmp_path / "new.zip")  # saved again, under the new name only
    assert MAML.load(tmp_path / "new.zip", env=small_env(), device="cpu").n_inner_steps == 2
    with pytest.warns(DeprecationWarning, match="'num_inner_steps' to 'n_inner_steps' \\(MAML.load\\(\\)\\)"):
        assert MAML.load(tmp_path / "new.zip", env=small_env(), device="cpu", num_inner_steps=1).n_inner_steps == 1


# ------------------------------------------------------------------------------------------------- evaluation


def test_evaluation_num_steps_still_works_and_warns(model, tmp_path, no_renamed_warning):
    goals = task_grid(-1.0, 1.0, 1.0)
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(evaluate_adaptation\\(\\)\\)"):
        old = evaluate_adaptation(model, small_env(horizon=5), goals, n_episodes=2, num_steps=1, seed=0)
    new = evaluate_adaptation(model, small_env(horizon=5), goals, n_episodes=2, n_steps=1, seed=0)
    np.testing.assert_array_equal(old.post_mean, new.post_mean)
    assert new.info["n_steps"] == 1
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(MetaEvalCallback\\(\\)\\)"):
        callback = MetaEvalCallback(small_env(), goals, num_steps=2, verbose=0)
    assert callback.n_steps == 2
    with pytest.warns(DeprecationWarning, match="'MetaEvalCallback.num_steps' to 'MetaEvalCallback.n_steps'"):
        assert callback.num_steps == 2
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(record_adaptation\\(\\)\\)"):
        # The keyword is renamed before anything else: fps=0 then stops it (or the [video] extra's absence).
        with pytest.raises((ValueError, ImportError)):
            record_adaptation(model, [0.1, 0.1], tmp_path / "a.mp4", num_steps=1, fps=0)


# --------------------------------------------------------------------------------------------- configs and CLI

OLD_RUN = {
    "env": "sb3_meta/Navigation2D-v0",
    "env_kwargs": {"max_episode_steps": 5},
    "maml_kwargs": {"meta_batch_size": 2, "fast_batch_size": 2, "num_inner_steps": 1},
    "iterations": 1,
    "evaluation": {"low": -1.0, "high": 1.0, "step": 1.0, "n_episodes": 2, "num_steps": 1, "seed": 0},
}


def _new_names(data: dict) -> dict:
    new = json.loads(json.dumps(data))
    new["maml_kwargs"]["n_inner_steps"] = new["maml_kwargs"].pop("num_inner_steps")
    new["evaluation"]["n_steps"] = new["evaluation"].pop("num_steps")
    return new


def test_a_run_config_with_the_old_keys_reads_with_one_warning_per_key(tmp_path, no_renamed_warning):
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(OLD_RUN))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        config = load_run_config(path)
    messages = _renamed_warnings(record)
    assert len(messages) == 2
    assert f"'num_inner_steps' to 'n_inner_steps' ({path}: maml_kwargs)" in messages[0]
    assert f"'num_steps' to 'n_steps' ({path}: evaluation)" in messages[1]
    assert config == RunConfig.from_dict(_new_names(OLD_RUN), source=str(path))
    assert config.to_dict()["maml_kwargs"]["n_inner_steps"] == 1 and config.to_dict()["evaluation"]["n_steps"] == 1
    both = {**OLD_RUN, "maml_kwargs": {**OLD_RUN["maml_kwargs"], "n_inner_steps": 1}}
    with pytest.raises(ConfigError, match="maml_kwargs: give 'n_inner_steps' only"):
        RunConfig.from_dict(both, source="both.yaml")
    assert config.evaluation is not None
    with pytest.warns(DeprecationWarning, match="'EvaluationConfig.num_steps' to 'EvaluationConfig.n_steps'"):
        assert config.evaluation.num_steps == 1
    with pytest.warns(DeprecationWarning, match="'num_steps' to 'n_steps' \\(EvaluationConfig\\(\\)\\)"):
        assert EvaluationConfig(tasks=[[0.0, 0.0]], num_steps=2).n_steps == 2


def test_a_sweep_config_with_the_old_keys_warns_once_per_key_not_per_run(tmp_path, no_renamed_warning):
    data = yaml.safe_load((package_config_dir() / "tiny.yaml").read_text())
    data["base"]["maml_kwargs"]["num_inner_steps"] = 1
    data["base"]["evaluation"]["num_steps"] = data["base"]["evaluation"].pop("n_steps")
    data["distributions"][1]["evaluation"] = {**data["base"]["evaluation"], "n_episodes": 3}
    data["samplers"][1]["maml_kwargs"] = {"num_inner_steps": 0}
    path = tmp_path / "old.yaml"
    path.write_text(yaml.safe_dump(data))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        sweep = load_sweep_config(path)
    messages = _renamed_warnings(record)
    assert len(messages) == 4, messages  # 8 runs, 4 old keys in the file
    assert any(f"({path}: samplers[1].maml_kwargs)" in m for m in messages)
    assert any(f"({path}: distributions[1].evaluation)" in m for m in messages)
    runs = {run.label: run.config for run in sweep.runs}
    assert runs["pm0.5/uniform/seed0"].maml_kwargs["n_inner_steps"] == 1
    assert runs["pm0.5/meta-adr/seed0"].maml_kwargs["n_inner_steps"] == 0
    assert runs["pm1.0/uniform/seed1"].evaluation.n_steps == 1 and runs["pm1.0/uniform/seed1"].evaluation.n_episodes == 3
    assert all("num_inner_steps" not in c.maml_kwargs for c in runs.values())


def test_a_run_folder_written_with_the_old_keys_resumes_silently(tmp_path, no_renamed_warning):
    config = RunConfig.from_dict({**_new_names(OLD_RUN), "iterations": 2, "checkpoint_freq": 1}, source="run.yaml")
    run_dir = tmp_path / "run"
    train_run(config, run_dir)
    # The folder as the package wrote it before the rename: config.json and checkpoints with the old names.
    saved = json.loads((run_dir / "config.json").read_text())
    saved["maml_kwargs"]["num_inner_steps"] = saved["maml_kwargs"].pop("n_inner_steps")
    saved["evaluation"]["num_steps"] = saved["evaluation"].pop("n_steps")
    (run_dir / "config.json").write_text(json.dumps(saved, indent=2))
    assert train_run(config, run_dir)["skipped"]  # finished: the same run
    (run_dir / "summary.json").unlink()
    for checkpoint in sorted((run_dir / "checkpoints").glob("*.zip")):
        model = MAML.load(checkpoint, env=config.make_env(), device="cpu")
        model.__dict__["num_inner_steps"] = model.__dict__.pop("n_inner_steps")
        model.save(checkpoint)
    summary = train_run(config, run_dir)  # not finished: resumed from its last checkpoint
    assert summary["resumed_from_iteration"] == 2 and summary["iterations"] == 2
    rewritten = json.loads((run_dir / "config.json").read_text())
    assert rewritten["maml_kwargs"]["n_inner_steps"] == 1 and "num_steps" not in rewritten["evaluation"]


def test_cli_num_inner_steps_flag_is_a_hidden_deprecated_alias(tmp_path, capsys, no_renamed_warning):
    parser = build_parser()
    args = parser.parse_args(cli_train_args(tmp_path / "new", "--n-inner-steps", "0"))
    assert run_config_from_args(args).maml_kwargs["n_inner_steps"] == 0
    with pytest.warns(DeprecationWarning, match="'--num-inner-steps' to '--n-inner-steps'"):
        args = parser.parse_args(cli_train_args(tmp_path / "old", "--num-inner-steps", "0"))
    assert run_config_from_args(args).maml_kwargs["n_inner_steps"] == 0
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    train_help = capsys.readouterr().out
    assert "--n-inner-steps" in train_help and "--num-inner-steps" not in train_help
    with pytest.warns(DeprecationWarning, match="'--num-inner-steps' to '--n-inner-steps'"):
        assert main(cli_train_args(tmp_path / "run", "--num-inner-steps", "0", iterations=1)) == 0
    assert json.loads((tmp_path / "run" / "config.json").read_text())["maml_kwargs"]["n_inner_steps"] == 0
