"""What a new user meets in the first hour: argparse mistakes in one line, reports of empty folders, bounds of the
wrong shape, the list of task families."""

import csv
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import torch as th

from sb3_meta import MAML, Uniform
from sb3_meta.cli import describe_task_envs, main
from sb3_meta.envs import Navigation2DEnv
from sb3_meta.envs.registration import METAWORLD_TASK_ENVS

ROOT = Path(__file__).resolve().parents[1]
TINY_RUN = ["--env-kwargs", '{"max_episode_steps": 5}', "--meta-batch-size", "2", "--fast-batch-size", "2"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--sampler", "metaadr"], "argument --sampler: invalid choice: 'metaadr'"),
        (["train", "--env-kwargs", "{bad"], "argument --env-kwargs: expected a JSON object"),
        (["sweep", "--workers", "two"], "argument --workers: invalid int value: 'two'"),
        (["no-such-command"], "invalid choice: 'no-such-command'"),
    ],
)
def test_argparse_mistakes_are_one_line_pointing_to_help(capsys, argv, expected):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "see 'sb3-meta" in err and "--help'" in err
    assert "usage:" not in err


def test_report_of_a_folder_without_finished_runs_fails_naming_it(tmp_path, capsys):
    assert main(["sweep", "tiny", "--report", "--output", str(tmp_path / "empty")]) == 1
    err = capsys.readouterr().err
    assert str(tmp_path / "empty") in err and "no finished run" in err
    assert not (tmp_path / "empty" / "report").exists()


def test_a_one_element_bound_on_a_two_dimensional_task_space_names_both_shapes():
    env = Navigation2DEnv()
    with pytest.raises(ValueError, match=r"task_low must be .* of shape \(2,\), got shape \(1,\)"):
        MAML("MlpPolicy", env, sampler=Uniform([-1.0], [1.0]))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        Navigation2DEnv(task_low=[-1.0, -1.0, -1.0], task_high=1.0)
    model = MAML("MlpPolicy", env, sampler=Uniform(-1.0, 1.0))  # a scalar still broadcasts, as in gymnasium's Box
    assert model.sampler.task_space.shape == (2,)
    assert list(model.sampler.task_space.low) == [-1.0, -1.0]


def test_envs_lists_every_family_with_its_sizes(capsys):
    rows = {row["id"]: row for row in describe_task_envs()}
    assert rows["sb3_meta/Navigation2D-v0"] == {
        "id": "sb3_meta/Navigation2D-v0",
        "horizon": "100",
        "preset": "navigation-2d",
        "task": "(2,) in [-0.5, 0.5]",
        "observation": "2",
        "action": "2",
        "extra": "-",
    }
    pytest.importorskip("mujoco")
    ant = rows["sb3_meta/AntVelocity-v0"]
    assert (ant["task"], ant["observation"], ant["action"], ant["extra"]) == ("(1,) in [0, 3]", "105", "8", "mujoco")
    assert rows["sb3_meta/HumanoidDirection-v0"]["observation"] == "348"
    assert len(rows) == 10 + len(METAWORLD_TASK_ENVS)
    reach = rows["sb3_meta/MetaWorld-reach-v3"]
    assert (reach["horizon"], reach["preset"]) == ("500", "metaworld-reach-v3") and reach["extra"].startswith("metaworld")
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert all(env_id in out for env_id in rows) and "half-cheetah-velocity" in out


def _progress(run_dir):
    rows = list(csv.DictReader((run_dir / "progress.csv").open()))
    return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in rows]


def test_ctrl_c_prints_the_command_that_continues_the_run_to_the_same_end(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["train", *TINY_RUN, "--iterations", "4", "--checkpoint-freq", "1", "--threads", "1", "--seed", "3"]
    assert main([*args, "--run-dir", str(tmp_path / "whole")]) == 0
    capsys.readouterr()
    calls = {"n": 0}
    # internals are the point: Ctrl-C inside the third meta-iteration, where no public hook reaches
    real = MAML._meta_iteration

    def interrupted_third(self, callback):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, callback)

    monkeypatch.setattr(MAML, "_meta_iteration", interrupted_third)
    assert main(args) == 130  # no --run-dir: a new timestamped folder, which the printed command names
    out, err = capsys.readouterr()
    printed_dir = out.splitlines()[0].removeprefix("Run folder: ")
    command = err.splitlines()[-1].strip()
    assert command == shlex.join(["sb3-meta", *args, "--run-dir", printed_dir])
    monkeypatch.setattr(MAML, "_meta_iteration", real)
    assert main(shlex.split(command)[1:]) == 0
    out = capsys.readouterr().out.splitlines()
    # Said at the start of the resumed run, right after the run folder, not after its training.
    assert out[1] == "Resumed from the checkpoint of iteration 1 (of 4)."
    assert _progress(tmp_path / printed_dir) == _progress(tmp_path / "whole")
    whole = MAML.load(tmp_path / "whole" / "model.zip").policy.state_dict()
    resumed = MAML.load(tmp_path / printed_dir / "model.zip").policy.state_dict()
    assert all(th.equal(value, resumed[name]) for name, value in whole.items())


def test_progress_csv_starts_with_the_iteration_and_returns_in_a_stable_order(tmp_path):
    headers = []
    for name in ("a", "b"):
        assert main(["train", *TINY_RUN, "--iterations", "2", "--sampler", "meta-adr", "--run-dir", str(tmp_path / name)]) == 0
        headers.append((tmp_path / name / "progress.csv").read_text().splitlines()[0].split(","))
    assert headers[0] == headers[1]
    assert headers[0][:3] == ["train/n_updates", "rollout/pre_adaptation_return", "rollout/post_adaptation_return"]
    assert headers[0][3:] == sorted(headers[0][3:])


def test_no_progress_bar_animation_when_stdout_is_not_a_terminal(tmp_path):
    # capsys' stdout is not a terminal, as a log file is not: the periodic lines report progress, no bar is drawn.
    result = subprocess.run(
        [sys.executable, "-m", "sb3_meta.cli", "train", *TINY_RUN, "--iterations", "2", "--print-freq", "1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "\r" not in result.stdout + result.stderr and "━" not in result.stdout + result.stderr
    assert [line.split()[1] for line in result.stdout.splitlines()[1:3]] == ["1/2", "2/2"]


def test_importing_the_mazes_prints_no_adroit_notice():
    pytest.importorskip("gymnasium_robotics")
    code = "import gymnasium as gym, sb3_meta; gym.make('sb3_meta/PointMaze-v0').close()"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "Adroit" not in result.stderr


def test_evaluate_closes_with_every_file_it_wrote(tmp_path, capsys):
    assert main(["train", *TINY_RUN, "--iterations", "1", "--run-dir", str(tmp_path / "run"), "--verbose", "0"]) == 0
    assert main(["evaluate", str(tmp_path / "run"), "--grid", "-0.5:0.5:0.5", "--episodes", "2"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    stem = tmp_path / "run" / "evaluation"
    assert last == f"Wrote {stem}.csv, {stem}.json, {stem}_heatmap.png"
    assert all(
        pathlib_path.exists() for pathlib_path in (Path(f"{stem}.csv"), Path(f"{stem}.json"), Path(f"{stem}_heatmap.png"))
    )
