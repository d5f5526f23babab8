import json

from sb3_meta.cli import main
from tests.conftest import cli_train_args


def test_train_then_evaluate(tmp_path, capsys):
    run = tmp_path / "run"
    code = main(cli_train_args(run))
    assert code == 0
    assert {"model.zip", "progress.csv", "config.json"} <= {p.name for p in run.iterdir()}
    assert len((run / "progress.csv").read_text().strip().splitlines()) == 1 + 2
    assert json.loads((run / "config.json").read_text())["maml_kwargs"]["meta_batch_size"] == 2

    assert main(["evaluate", str(run), "--grid", "-1:1:1", "--episodes", "2"]) == 0
    assert len((run / "evaluation.csv").read_text().strip().splitlines()) == 1 + 9
    assert "in/post_mean" in capsys.readouterr().out

    figure = tmp_path / "fig2.png"
    files = [str(run / "evaluation.json"), str(run / "evaluation.csv")]
    assert main(["plot", *files, "--titles", "json", "csv", "--vmin", "-300", "--output", str(figure)]) == 0
    assert figure.stat().st_size > 0
    assert main(["plot", *files, "--titles", "only one"]) == 2
    assert "one per file" in capsys.readouterr().err


def test_evaluate_missing_run(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "nope")]) == 2
    assert "No saved model" in capsys.readouterr().err


def test_train_with_meta_adr_writes_the_curriculum(tmp_path):
    run = tmp_path / "adr"
    sampler_kwargs = '{"n_particles": 2, "hidden_sizes": [8]}'
    code = main(cli_train_args(run, "--sampler", "meta-adr", "--sampler-kwargs", sampler_kwargs, meta_batch_size=4))
    assert code == 0
    assert {"curriculum.csv", "curriculum.png", "model.zip"} <= {p.name for p in run.iterdir()}
    assert json.loads((run / "config.json").read_text())["sampler"] == "meta-adr"
