"""A new user's frictions (issue 30): each fix, checked where a user would meet the friction."""

from __future__ import annotations

import csv
import importlib.util
import inspect
import math
from functools import partial

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import sb3_meta
from sb3_meta.cli import build_parser, main, run_config_from_args
from sb3_meta.envs.mujoco.base import compile_spec
from sb3_meta.envs.registration import METAWORLD_TASK_ENVS
from sb3_meta.envs.task_space import make_env
from sb3_meta.envs.vec_env_choice import make_task_vec_env
from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import load_sweep_config
from sb3_meta.experiments.tables import comparison_markdown, comparison_rows, write_csv
from sb3_meta.presets import BOUNDARY_ADR_THRESHOLDS, PRESETS, sampler_kwargs_for
from sb3_meta.samplers import BoundaryADR
from sb3_meta.utils.checks import check_bool, check_choice, check_count, check_finite_array, check_finite_number
from tests.vec_env_helpers import PointTaskEnv

#: every registered sb3-meta task id
SB3_META_IDS = sorted(name for name in gym.registry if name.startswith("sb3_meta/"))
#: every sb3-meta task family, the MuJoCo ones included; Meta-World's 50 are one class, checked on one of them where
#: metaworld is installed
FAMILIES = [
    name
    for name in SB3_META_IDS
    if name not in METAWORLD_TASK_ENVS or (name == "sb3_meta/MetaWorld-reach-v3" and importlib.util.find_spec("metaworld"))
]
#: bad values of each validated constructor argument of the families
BAD_VALUES: dict[str, list] = {
    "task_low": [np.nan, "0", True, [0.0, 0.0, 0.0]],
    "task_high": [np.inf, "1", [[1.0]]],
    "max_episode_steps": [0, -5, "100", 2.5, True],
    "action_scale": [0, -1.0, np.inf, "10", True],
    "legacy_observation": ["false", 1],
    "planar": ["yes", 0],
    "contact_forces_at": ["after", None],
    "maze_map": ["Nope", 3, [[1, 1]]],
    "start_cell": [(0.5, 1), "ab", (0, 0)],  # (0, 0) is a wall of every map
    "reward_type": ["sparse", None],
    "render_mode": ["movie"],
    "env_name": ["reach", "reach-v2", 3],
    "goal_observable": ["yes", 1],
    "width": [0, "480", 2.5],
    "height": [-1, None],
}


def _constructor(env_id: str):
    spec = gym.registry[env_id]
    # Not gym.make: it takes max_episode_steps for its own TimeLimit and never passes it to the env.
    return load_env_creator(spec.entry_point), dict(spec.kwargs)


def _own_arguments(env_id: str) -> list[str]:
    creator, _ = _constructor(env_id)
    names: list[str] = []
    # A constructor that passes *args on to its base's (AntDirectionEnv's, adding planar to MujocoTaskEnv's) takes
    # the base's arguments too.
    for constructor in [vars(cls)["__init__"] for cls in creator.__mro__ if "__init__" in vars(cls)]:
        parameters = list(inspect.signature(constructor).parameters.values())[1:]
        names += [p.name for p in parameters if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        if all(p.kind is not p.VAR_POSITIONAL for p in parameters):
            return names
    return names


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# --- 1. sb3-meta train --sampler boundary-adr ---


@pytest.mark.parametrize("env_id", ["sb3_meta/Navigation2D-v0", "sb3_meta/HalfCheetahVelocity-v0"])
def test_boundary_adr_from_the_command_line_takes_the_presets_thresholds(env_id):
    args = build_parser().parse_args(["train", "--env", env_id, "--sampler", "boundary-adr"])
    config = run_config_from_args(args)
    preset = next(p for p in PRESETS.values() if p.env_id == env_id)
    assert config.sampler_kwargs == {**BOUNDARY_ADR_THRESHOLDS[preset.name], "score": "post"}
    assert isinstance(config.make_sampler(), BoundaryADR)


def test_every_preset_threshold_pair_makes_a_sampler_for_its_family():
    for name, thresholds in BOUNDARY_ADR_THRESHOLDS.items():
        kwargs = sampler_kwargs_for(PRESETS[name].env_id, "boundary-adr", {})
        assert kwargs["threshold_low"] < kwargs["threshold_high"] and kwargs == {**thresholds, "score": "post"}
        BoundaryADR(**kwargs)


def test_boundary_adr_given_values_override_the_preset_and_another_score_drops_it():
    env_id = "sb3_meta/Navigation2D-v0"
    assert sampler_kwargs_for(env_id, "boundary-adr", {"threshold_high": -30.0})["threshold_low"] == -80.0
    assert sampler_kwargs_for(env_id, "boundary-adr", {"score": "gain"}) == {"score": "gain"}
    assert sampler_kwargs_for("my_module:MyEnv-v0", "boundary-adr", {}) == {}


@pytest.mark.parametrize(
    "argv",
    [
        ["--env", "sb3_meta/HalfCheetahDirection-v0", "--sampler", "boundary-adr"],  # no preset thresholds
        ["--sampler", "boundary-adr", "--sampler-kwargs", '{"score": "gain"}'],  # the preset's are returns
    ],
)
def test_boundary_adr_without_thresholds_is_one_line_naming_the_flag_with_an_example(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    assert main(["train", *argv]) == 2
    err = _one_line_error(capsys)
    assert "--sampler-kwargs" in err and '{"threshold_low": -80.0, "threshold_high": -40.0}' in err
    assert "positional" not in err and list(tmp_path.iterdir()) == []


# --- 2. flags named as flags; nothing made before the check ---


@pytest.mark.parametrize(
    "argv, flag, python_name",
    [
        (["train", "--workers", "0"], "--workers", "n_workers"),
        (["train", "--meta-batch-size", "0"], "--meta-batch-size", "meta_batch_size"),
        (["train", "--fast-batch-size", "0"], "--fast-batch-size", "fast_batch_size"),
        (["train", "--n-inner-steps", "-1"], "--n-inner-steps", "n_inner_steps"),
        (["train", "--fast-lr", "0"], "--fast-lr", "fast_lr"),
        (["train", "--target-kl", "nan"], "--target-kl", "target_kl"),
        (["train", "--print-freq", "0"], "--print-freq", "print_freq"),
        (["evaluate", "model.zip", "--episodes", "0"], "--episodes", "n_episodes"),
        (["evaluate", "model.zip", "--steps", "-1"], "--steps", "n_steps"),
        (["video", "model.zip", "--task", "0", "0", "--output", "v.mp4", "--fps", "0"], "--fps", "Need"),
        (["video", "model.zip", "--task", "0", "0", "--output", "v.mp4", "--size", "8", "8"], "--size", "Need"),
        (["video", "model.zip", "--task", "0", "0", "--output", "v.mp4", "--post-episodes", "0"], "--post-episodes", "Need"),
    ],
)
def test_a_bad_flag_value_names_the_flag(tmp_path, monkeypatch, capsys, argv, flag, python_name):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = _one_line_error(capsys)
    assert err.startswith(f"sb3-meta {argv[0]}: error: {flag} must be ") and python_name not in err
    assert list(tmp_path.iterdir()) == []


def test_a_bad_grid_or_colour_scale_names_its_flags(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as grid:  # argparse's own one-line error, as for any malformed value
        main(["evaluate", "model.zip", "--grid", "-2:2:0"])
    assert grid.value.code == 2 and "--grid needs finite LOW <= HIGH and STEP > 0" in _one_line_error(capsys)
    assert main(["plot", "results.json", "--vmin", "5", "--vmax", "1"]) == 2
    assert "--vmin must be at most --vmax, got --vmin 5 and --vmax 1" in _one_line_error(capsys)
    assert list(tmp_path.iterdir()) == []


def test_sweep_with_bad_workers_leaves_no_folder(tmp_path, capsys):
    output = tmp_path / "sweep"
    assert main(["sweep", "tiny", "--workers", "0", "--output", str(output)]) == 2
    assert "--workers must be an integer >= 1, got 0" in _one_line_error(capsys)
    with pytest.raises(ValueError, match="run_sweep: workers must be an integer >= 1"):
        run_sweep(load_sweep_config("tiny"), output, workers=0)
    assert not output.exists()


# --- 3. the comparison table says why an interval is missing ---


def test_a_difference_without_interval_says_why_in_markdown_and_csv(tmp_path):
    rows = [
        {"distribution": "d", "sampler": "uniform", "all_post_seeds": [0.0, 1.0, 2.0]},
        {"distribution": "d", "sampler": "teacher", "all_post_seeds": [1.44]},
    ]
    comparison = comparison_rows(rows)
    markdown = comparison_markdown(comparison)
    note = "no interval: 1 seed, needs 3"
    assert f"| 0.44 ({note}) |" in markdown and "0.44 -" not in markdown
    write_csv(tmp_path / "comparison.csv", comparison)
    uniform, teacher = csv.DictReader(open(tmp_path / "comparison.csv"))
    assert teacher["difference_note"] == teacher["ci_note"] == note and math.isnan(float(teacher["difference_low"]))
    assert uniform["ci_note"] == "" and float(uniform["ci_low"]) <= 1.0


# --- 4. no settotalmass warning from the MuJoCo families ---


def test_half_cheetah_compiles_without_the_settotalmass_warning(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)  # MuJoCo also logs its warnings to MUJOCO_LOG.TXT in the working folder
    for env_id in ("sb3_meta/HalfCheetahVelocity-v0", "sb3_meta/HalfCheetahDirection-v0"):
        gym.make(env_id).close()
    out, err = capfd.readouterr()
    assert "settotalmass" not in out + err


def test_compile_spec_equals_the_deprecated_compiler_attribute_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = gym.make("sb3_meta/HalfCheetahVelocity-v0").unwrapped.fullpath
    spec = mujoco.MjSpec.from_file(path)
    assert spec.compiler.settotalmass == 14.0  # gymnasium's half_cheetah.xml: the case this is for
    ours, reference = compile_spec(spec), mujoco.MjModel.from_xml_path(path)
    fields = [name for name in dir(reference) if not name.startswith("_")]
    arrays = [name for name in fields if isinstance(getattr(reference, name), np.ndarray)]
    assert len(arrays) > 100
    for name in arrays:
        np.testing.assert_array_equal(getattr(ours, name), getattr(reference, name), err_msg=name)
    for name in ("meanmass", "meaninertia", "meansize", "extent", "center"):
        np.testing.assert_array_equal(getattr(ours.stat, name), getattr(reference.stat, name), err_msg=name)


# --- 5. the env id typo message ---


def test_an_env_id_typo_suggests_the_full_id_in_one_clean_line():
    with pytest.raises(ValueError) as error:
        make_env("sb3_meta/Navigation2d-v0")
    assert str(error.value) == (
        "Cannot make env 'sb3_meta/Navigation2d-v0': it is not registered; did you mean 'sb3_meta/Navigation2D-v0'?"
    )
    with pytest.raises(ValueError, match="did you mean 'sb3_meta/Navigation2D-v0'"):
        make_env("Navigation2D-v0")
    with pytest.raises(ValueError, match="`sb3-meta envs` lists") as far:
        make_env("sb3_meta/DoesNotExist-v0")
    assert "did you mean" not in str(far.value) and "import sb3_meta" not in str(far.value)


def test_the_import_hint_comes_only_when_sb3_metas_envs_are_not_registered(monkeypatch):
    for env_id in SB3_META_IDS:
        monkeypatch.delitem(gym.registry, env_id)
    with pytest.raises(ValueError, match="`import sb3_meta` first") as error:
        make_env("sb3_meta/Navigation2D-v0")
    assert "\n" not in str(error.value) and "?." not in str(error.value)


# --- 6. every constructor argument of every family, one shared validator ---


def test_every_family_is_covered_and_every_own_argument_has_bad_values():
    assert len(FAMILIES) >= 10 and "sb3_meta/AntMaze-v0" in FAMILIES
    missing = {env_id: sorted(set(_own_arguments(env_id)) - set(BAD_VALUES)) for env_id in FAMILIES}
    assert not any(missing.values()), missing


@pytest.mark.parametrize(
    "env_id, argument", [(env_id, argument) for env_id in FAMILIES for argument in _own_arguments(env_id)]
)
def test_a_bad_constructor_argument_is_one_line_naming_it(env_id, argument):
    creator, registered = _constructor(env_id)
    for value in BAD_VALUES[argument]:
        with pytest.raises(ValueError) as error:
            creator(**{**registered, argument: value})
        message = str(error.value)
        assert argument in message and "\n" not in message, (value, message)


@pytest.mark.parametrize(
    "check, args, message",
    [
        (check_count, ("n", 0), "Owner: n must be an integer >= 1, got 0."),
        (check_count, ("n", 2.0), "Owner: n must be an integer >= 1, got 2.0."),
        (partial(check_count, least=2, why="pairs"), ("n", 1), "Owner: n must be an integer >= 2 (pairs), got 1."),
        (check_bool, ("flag", "false"), "Owner: flag must be True or False, got 'false' (str)."),
        (check_finite_number, ("x", float("nan")), "Owner: x must be a finite number, got nan."),
        (partial(check_finite_number, above=0, why="s"), ("t", 0), "Owner: t must be a finite number > 0 (s), got 0."),
        (check_choice, ("mode", 1, ("a", "b")), "Owner: mode must be one of 'a', 'b', got 1."),
        (
            check_finite_array,
            ("low", [1.0], (2,)),
            "Owner: low must be a finite number or an array of shape (2,), got shape (1,).",
        ),
    ],
)
def test_the_shared_checks_name_the_argument_and_the_fix(check, args, message):
    with pytest.raises(ValueError) as error:
        check(*args, owner="Owner")
    assert str(error.value) == message
    assert check_count("n", np.int64(3), least=0) == 3 and check_finite_array("low", 2, (2,)).tolist() == [2.0, 2.0]


def test_vec_env_kwargs_an_in_process_env_ignores_are_refused_or_warned(monkeypatch):
    with pytest.raises(ValueError, match=r"vec_env_kwargs \['start_method'\] would be ignored: Navigation2DEnv"):
        make_task_vec_env(sb3_meta.envs.Navigation2DEnv(), vec_env_kwargs={"start_method": "spawn"})
    with pytest.raises(ValueError, match=r"\['timeout'\] would be ignored: n_workers=1"):
        make_task_vec_env(PointTaskEnv(), n_workers=1, vec_env_kwargs={"timeout": 5.0})
    with pytest.raises(ValueError, match="mujoco.batch engine"):
        make_task_vec_env(gym.make("sb3_meta/HalfCheetahVelocity-v0"), vec_env_kwargs={"start_method": "spawn"})
    # The automatic choice depends on the machine: on one core it steps in-process, and says the kwargs went unused.
    monkeypatch.setattr("sb3_meta.envs.vec_env_choice.available_cores", lambda: 1)
    with pytest.warns(UserWarning, match=r"vec_env_kwargs \['start_method'\] are ignored"):
        make_task_vec_env(PointTaskEnv(), vec_env_kwargs={"start_method": "spawn"})


def test_a_run_config_naming_boundary_adr_takes_the_presets_thresholds_unless_it_gives_them():
    from sb3_meta.experiments.config import RunConfig

    taken = RunConfig.from_dict({"env": "sb3_meta/Navigation2D-v0", "sampler": "boundary-adr"})
    assert (taken.sampler_kwargs["threshold_low"], taken.sampler_kwargs["threshold_high"]) == (-80.0, -40.0)
    own = {"threshold_low": -90.0, "threshold_high": -30.0}
    given = RunConfig.from_dict({"env": "sb3_meta/Navigation2D-v0", "sampler": "boundary-adr", "sampler_kwargs": own})
    assert given.sampler_kwargs == own  # a config that gives them keeps its own text (and its runs' config.json)


def test_a_run_configs_env_typo_suggests_the_full_id():
    from sb3_meta.experiments.config import ConfigError, RunConfig

    with pytest.raises(ConfigError, match="did you mean 'sb3_meta/Navigation2D-v0'"):
        RunConfig.from_dict({"env": "sb3_meta/Navigation2d-v0"})


def test_ctrl_c_while_the_command_imports_the_package_is_one_line():
    import signal
    import subprocess
    import sys
    import time

    def default_sigint() -> None:  # a shell's background job (pytest run with &) starts with SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    process = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, sb3_meta_launcher; sys.argv = ['sb3-meta', 'envs']; sys.exit(sb3_meta_launcher.main())",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    time.sleep(0.3)  # the package's imports take seconds: the signal arrives while they run
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert "Traceback" not in err and err.strip() == "sb3-meta: interrupted while starting; nothing was run."
