"""The first hour at the command line: every user mistake is one line and exit code 2, nothing left on disk;
training prints compact lines and a summary."""

import pytest
from stable_baselines3.common import logger as sb3_logger

import sb3_meta
from sb3_meta.cli import main

TINY = ["--env-kwargs", '{"max_episode_steps": 5}', "--meta-batch-size", "2", "--fast-batch-size", "2", "--no-progress-bar"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--env", "sb3_meta/Nope-v0"], "--env: Cannot make env 'sb3_meta/Nope-v0': it is not registered"),
        (["train", "--sampler-kwargs", '{"n_particles": 3}'], "unknown key 'n_particles' for sampler 'uniform'"),
        (["train", "--sampler", "meta-adr", "--sampler-kwargs", '{"n_particle": 3}'], "unknown key 'n_particle'"),
        (["train", "--env-kwargs", '{"task_lo": 1}'], "--env-kwargs:"),
        (["train", "--iterations", "0"], "--iterations: expected an integer >= 1, got 0"),
        (["train", "--meta-batch-size", "0"], "--meta-batch-size must be an integer >= 1"),
        (["train", "--config", "missing.yaml"], "missing.yaml: no such config file"),
        (["evaluate", "not-a-model.zip"], "is not a saved model"),
        (["evaluate", "missing.zip"], "No saved model"),
        (["evaluate", "not-a-model.zip", "--env", "Nope-v0"], "Cannot make env 'Nope-v0': it is not registered"),
        (["evaluate", "not-a-model.zip", "--env-kwargs", '{"bogus": 1}'], "does not take these kwargs"),
        (["train", "--seed", "-1"], "--seed: must lie in [0, 2**32 - 1]"),
        (["train", "--sampler", "meta-adr", "--sampler-kwargs", '{"discriminator_updates": 2.5}'], "discriminator_updates"),
    ],
)
def test_user_mistakes_are_one_line_with_exit_code_2_and_leave_nothing(tmp_path, monkeypatch, capsys, argv, expected):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "not-a-model.zip").write_text("hello")
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith(f"sb3-meta {argv[0]}: error: ") and expected in err
    assert "Traceback" not in out + err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-model.zip"]


def test_tensorboard_without_tensorboard_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sb3_logger, "SummaryWriter", None)
    assert main(["train", "--tensorboard", *TINY]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install "sb3-meta[tensorboard]"' in err
    assert list(tmp_path.iterdir()) == []


def test_config_file_and_run_flags_together_is_an_error(tmp_path, capsys):
    config = tmp_path / "run.yaml"
    config.write_text("iterations: 2\n")
    assert main(["train", "--config", str(config), "--seed", "3"]) == 2
    assert "not both (--seed)" in capsys.readouterr().err


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 10)" in text and "(default: cpu)" in text and "the env family's preset" in text


def test_train_prints_compact_lines_and_a_summary(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = ["train", *TINY, "--iterations", "5", "--sampler", "meta-adr", "--run-dir", str(run_dir)]
    assert main([*args, "--print-freq", "2"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == f"Run folder: {run_dir}"
    assert [line.split()[1] for line in lines[1:4]] == ["2/5", "4/5", "5/5"]
    assert lines[4].startswith("Trained 5 meta-iterations; last iteration: post-adaptation return")
    assert "curriculum.csv" in lines[-1] and "model.zip" in lines[-1] and len(lines) == 6
    # The same command again finds the finished run and does nothing.
    assert main(args) == 0
    assert "already holds this finished run" in capsys.readouterr().out


def test_evaluate_to_a_folder_it_cannot_write_is_one_line(tmp_path, capsys):
    sb3_meta.MAML("MlpPolicy", "sb3_meta/Navigation2D-v0").save(tmp_path / "model.zip")
    argv = ["evaluate", str(tmp_path / "model.zip"), "--grid", "0:0:1", "--episodes", "1", "--output", "/proc/none/x"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Cannot write /proc/none/x.csv" in err and "Traceback" not in err
