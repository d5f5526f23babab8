"""Sweeps of the package's tiny experiment: local pool, resume/skip, kill and restart, failures, bad configs."""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from sb3_meta import AdaptationResults, task_grid
from sb3_meta.cli import main
from sb3_meta.experiments import pool as pool_module
from sb3_meta.experiments.aggregate import Cell, summarise
from sb3_meta.experiments.config import ConfigError
from sb3_meta.experiments.costs import SECONDS_PER_ITERATION, describe_sweeps
from sb3_meta.experiments.pool import _pool_worker, core_slots
from sb3_meta.experiments.progress import Progress
from sb3_meta.experiments.run_folder import ERROR_FILE, FINISHED_FILE
from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import list_sweep_configs, load_sweep_config, package_config_dir
from sb3_meta.experiments.tables import comparison_rows
from sb3_meta.experiments.verdicts import judge_claims

REPORT_FILES = ["summary.csv", "summary.md", "tasks.csv", "claims.md", "report.md", "report.json", "heatmaps.png"]
REPORT_FILES += ["seeds_uniform.png", "seeds_meta-adr.png", "negative_adaptation_uniform.png", "curriculum_meta-adr.png"]
REPORT_FILES += ["comparison.csv", "comparison.md", "curriculum_health.csv", "curriculum_health.md"]


def _tiny() -> dict:
    return yaml.safe_load((package_config_dir() / "tiny.yaml").read_text())


def _write(path: pathlib.Path, data: dict) -> pathlib.Path:
    path.write_text(yaml.safe_dump(data))
    return path


def _evaluations(output: pathlib.Path) -> dict[str, str]:
    return {str(p.relative_to(output)): p.read_text() for p in sorted(output.glob("*/*/seed*/evaluation.json"))}


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """The tiny sweep run once, uninterrupted, with the CLI: its folder and printed output."""
    output = tmp_path_factory.mktemp("tiny") / "sweep"
    stdout = io.StringIO()
    sys_stdout, sys.stdout = sys.stdout, stdout
    try:
        code = main(["sweep", "tiny", "--output", str(output), "--workers", "2"])
    finally:
        sys.stdout = sys_stdout
    return output, code, stdout.getvalue()


def test_tiny_sweep_runs_the_grid_and_reports(tiny_sweep):
    output, code, printed = tiny_sweep
    assert code == 0, printed
    sweep = load_sweep_config("tiny")
    assert len(sweep.runs) == 8
    for run in sweep.runs:
        run_dir = output / run.relative_dir
        assert (run_dir / FINISHED_FILE).exists(), run.label
        assert json.loads((run_dir / "config.json").read_text())["seed"] == run.seed
    for name in REPORT_FILES:
        assert (output / "report" / name).exists(), name
    # Progress display: runs done/running/left and an ETA.
    assert "running" in printed and "left" in printed and "ETA" in printed and "8/8 done" in printed
    summary = (output / "report" / "summary.md").read_text()
    assert summary.count("\n") == 2 + 4  # header, rule, 2 distributions x 2 samplers
    report = (output / "report" / "report.md").read_text()
    assert "Converged:** a seed converged when" in report and "pm0.5: -2.0" in report
    # Each Meta-ADR run's curriculum checked (the tiny sweep's uniform runs record no proposals).
    health = list(csv.DictReader(open(output / "report" / "curriculum_health.csv")))
    assert sorted((row["distribution"], row["sampler"], row["seed"]) for row in health) == [
        (label, "meta-adr", seed) for label in sorted({run.distribution for run in sweep.runs}) for seed in ("0", "1")
    ]
    assert all(row["verdict"] for row in health) and "### Curricula, run by run" in report
    # report.json keeps each seed's value (for intervals), summary.csv one value per cell.
    for row in json.loads((output / "report" / "report.json").read_text())["summary"]:
        assert len(row["all_post_seeds"]) == row["seeds"] == 2
        assert row["all_post_mean"] == pytest.approx(sum(row["all_post_seeds"]) / 2)
    assert "_seeds" not in (output / "report" / "summary.csv").read_text()
    # The comparison over seeds: each meta-adr cell against uniform's cell of the same distribution.
    comparison = (output / "report" / "comparison.md").read_text()
    assert "P(> uniform)" in comparison and "### Comparison over seeds" in report
    rows = {
        (r["distribution"], r["sampler"], r["tasks"]): r for r in csv.DictReader(open(output / "report" / "comparison.csv"))
    }
    ours, theirs = rows[("pm0.5", "meta-adr", "all")], rows[("pm0.5", "uniform", "all")]
    assert float(ours["difference"]) == pytest.approx(float(ours["mean"]) - float(theirs["mean"]))
    assert 0.0 <= float(ours["probability_of_improvement"]) <= 1.0 and theirs["verdict"] == ""


def test_comparison_rows_against_hand_computed_values():
    rows = [
        {"distribution": "d", "sampler": "uniform", "all_post_seeds": [0.0, 0.0, 0.0, 0.0, 0.0]},
        {"distribution": "d", "sampler": "teacher", "all_post_seeds": [1.0, 2.0, 3.0, 4.0, 50.0]},
    ]
    uniform, teacher = comparison_rows(rows)
    assert uniform["mean"] == 0.0 and "verdict" not in uniform
    assert teacher["mean"] == pytest.approx(12.0) and teacher["iqm"] == pytest.approx(3.0)  # the outlier seed cut
    assert teacher["probability_of_improvement"] == 1.0 and teacher["verdict"] == "better"
    assert teacher["difference_low"] > 0 and teacher["ci_low"] <= 12.0 <= teacher["ci_high"]
    assert comparison_rows([{**rows[1], "all_post_seeds": [1.0, 2.0]}])[0]["iqm"] != comparison_rows(rows)[1]["iqm"]


def test_second_run_does_no_work(tiny_sweep):
    output, _, _ = tiny_sweep
    models = {p: p.stat().st_mtime_ns for p in output.glob("*/*/seed*/model.zip")}
    outcome = run_sweep(load_sweep_config("tiny"), output, workers=2, report=False, stream=io.StringIO())
    assert outcome.trained == [] and outcome.failed == []
    assert all(result["status"] == "skipped" for result in outcome.results.values())
    assert {p: p.stat().st_mtime_ns for p in output.glob("*/*/seed*/model.zip")} == models


def _wait_for_a_checkpoint(process: subprocess.Popen, output: pathlib.Path, timeout: float = 60.0) -> None:
    """Wait until some run of the sweep ``process`` is between checkpoints (of iteration 1 or 2 of 3), or it ends."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        if list(output.glob("*/*/seed*/checkpoints/maml_[12]_iterations.zip")):
            return
        time.sleep(0.01)


def test_killed_sweep_restarts_to_identical_results(tiny_sweep, tmp_path):
    reference, _, _ = tiny_sweep
    output = tmp_path / "killed"
    command = [sys.executable, "-m", "sb3_meta.cli", "sweep", "tiny", "--output", str(output), "--no-report"]
    # A killed sweep cannot remove its multiprocessing socket folder (pymp-*): let it leave it in tmp_path.
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "TMPDIR": str(tmp_path)}
    )
    # Kill the sweep (SIGKILL to the parent) once some run is between checkpoints.
    _wait_for_a_checkpoint(process, output)
    assert process.poll() is None, "the sweep ended before it could be killed"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    for lock in output.glob("*/*/seed*/.lock"):  # the killed sweep's runs exit on their own within a second
        with open(lock) as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
    finished_before = len(list(output.glob(f"*/*/seed*/{FINISHED_FILE}")))
    assert finished_before < 8
    outcome = run_sweep(load_sweep_config("tiny"), output, workers=2, report=False, stream=io.StringIO())
    assert outcome.failed == []
    assert len(outcome.trained) == 8 - finished_before
    resumed = [json.loads(p.read_text())["resumed_from_iteration"] for p in output.glob(f"*/*/seed*/{FINISHED_FILE}")]
    assert any(iteration > 0 for iteration in resumed), "no run continued from a checkpoint"
    assert _evaluations(output) == _evaluations(reference)


def _default_sigint() -> None:
    """
    ``preexec_fn`` of a sweep the test interrupts: a shell's background job (pytest run with ``&``) starts with SIGINT
    ignored, which its children inherit, so without it the sweep would never see the test's SIGINT.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize(
    ("signal_number", "exit_code", "word"), [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]
)
def test_ctrl_c_or_sigterm_stops_the_runs_at_once(tmp_path, signal_number, exit_code, word):
    output = tmp_path / "interrupted"
    command = [sys.executable, "-m", "sb3_meta.cli", "sweep", "tiny", "--output", str(output), "--no-report"]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint
    )
    _wait_for_a_checkpoint(process, output)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.kill(process.pid, signal_number)  # to the parent only: it must stop its runs itself
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == exit_code and word in stderr and "Traceback" not in stderr
    for lock in output.glob("*/*/seed*/.lock"):  # no run process holds its folder any more
        with open(lock) as handle:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    assert len(list(output.glob(f"*/*/seed*/{FINISHED_FILE}"))) < 8


@pytest.mark.parametrize("delay", [0.0, 1.0])
def test_ctrl_c_while_the_runs_start_prints_no_traceback(tmp_path, delay):
    # A terminal's Ctrl-C goes to its whole process group: the sweep, and the fork server and run processes it starts,
    # which import the package for seconds after the sweep's first line. Only the sweep may answer it.
    output = tmp_path / "early"
    command = [sys.executable, "-m", "sb3_meta.cli", "sweep", "tiny", "--output", str(output), "--no-report"]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a process group of its own, as a terminal's command has
        preexec_fn=_default_sigint,
    )
    assert process.stdout.readline().startswith("[sweep] tiny:")
    time.sleep(delay)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    # Nor a run's KeyboardInterrupt, nor the resource tracker's warning about the semaphores of killed runs.
    assert "sb3-meta sweep: interrupted" in stderr and "Traceback" not in stderr and "leaked" not in stderr, stderr


def test_a_failing_run_is_logged_and_the_others_go_on(tmp_path, capsys):
    data = _tiny()
    data["distributions"] = data["distributions"][:1]
    data["samplers"] = ["uniform"]
    data["report"] = {}
    config = _write(tmp_path / "two.yaml", data)
    output = tmp_path / "out"
    # A folder holding another run's config makes train_run refuse that run.
    (output / "pm0.5" / "uniform" / "seed0").mkdir(parents=True)
    (output / "pm0.5" / "uniform" / "seed0" / "config.json").write_text(json.dumps({"env": "another"}))
    code = main(["sweep", str(config), "--output", str(output), "--no-report"])
    captured = capsys.readouterr()
    assert code == 1
    assert "pm0.5/uniform/seed0" in captured.err and "failed" in captured.err
    assert "holds another run" in (output / "pm0.5" / "uniform" / "seed0" / ERROR_FILE).read_text()
    assert "Traceback" in (output / "pm0.5" / "uniform" / "seed0" / ERROR_FILE).read_text()
    assert (output / "pm0.5" / "uniform" / "seed1" / FINISHED_FILE).exists()


def _bad(data: dict, *path_and_value) -> dict:
    *keys, value = path_and_value
    target = data
    for key in keys[:-1]:
        target = target[key]
    if value is KeyError:
        del target[keys[-1]]
    else:
        target[keys[-1]] = value
    return data


@pytest.mark.parametrize(
    "change, key",
    [
        (("base", "env", "sb3_meta/NoSuchEnv-v0"), "env"),
        (("samplers", ["no-such-sampler"]), "sampler"),
        (("colour", "red"), "colour"),
        (("base", "learning_rate", 0.1), "learning_rate"),
        (("seeds", ["zero"]), "seeds[0]"),
        (("base", "iterations", "many"), "iterations"),
        (("distributions", 0, "env_kwargs", "task_low", 0.5), "distributions[0].env_kwargs"),
        (("distributions", []), "distributions"),
        (("seeds", []), "seeds"),
        (("base", "evaluation", "step", -1.0), "evaluation"),
        (("report", "converged_threshold", {"pm0.5": -1.0}), "report.converged_threshold"),
    ],
)
def test_bad_configs_fail_before_any_run_naming_file_and_key(tmp_path, capsys, change, key):
    config = _write(tmp_path / "bad.yaml", _bad(_tiny(), *change))
    with pytest.raises(ConfigError) as error:
        load_sweep_config(config)
    assert str(config) in str(error.value) and key in str(error.value)
    assert main(["sweep", str(config), "--output", str(tmp_path / "out")]) == 2
    assert str(config) in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_list_names_every_experiment_with_its_size(capsys):
    names = list_sweep_configs()
    for name in ("tiny", "navigation-uniform", "navigation-meta-adr", "ant-navigation", "ant-velocity", "humanoid-direction"):
        assert name in names
    rows = {row["name"]: row for row in describe_sweeps()}
    assert rows["tiny"]["runs"] == 8 and rows["tiny"]["iterations"] == 24
    assert rows["navigation-uniform"]["runs"] == 20 and rows["navigation-uniform"]["iterations"] == 4000
    assert rows["navigation-meta-adr"]["runs"] == 40
    assert main(["sweep", "--list"]) == 0
    printed = capsys.readouterr().out
    assert all(name in printed for name in names) and "s/iteration" in printed


def test_first_eta_counts_every_core_the_runs_use(tmp_path):
    # Before any iteration the ETA is the config's estimate: one run on two threads as fast as two on one each.
    sweep = load_sweep_config("navigation-uniform")
    one_core, two_cores = (Progress(sweep, sweep.runs, tmp_path, cores, io.StringIO()).eta() for cores in (1, 2))
    seconds = SECONDS_PER_ITERATION["sb3_meta/Navigation2D-v0"][0]
    assert two_cores == pytest.approx(sweep.iterations * seconds / 2, abs=1.0)
    assert one_core == pytest.approx(2 * two_cores, abs=2.0)


def test_report_only_aggregates(tiny_sweep, capsys):
    output, _, _ = tiny_sweep
    assert main(["sweep", "tiny", "--output", str(output), "--report"]) == 0
    printed = capsys.readouterr().out
    assert "8 runs aggregated" in printed and "converged" in printed


def test_judge_claims_partial_runs_and_distributions_without_tasks():
    def row(distribution, sampler, out_post, seeds=5):
        per_seed = [out_post + spread for spread in (-0.2, -0.1, 0.0, 0.1, 0.2)[:seeds]]
        return {
            "distribution": distribution,
            "sampler": sampler,
            "seeds": seeds,
            "out_post_mean": out_post,
            "out_post_seeds": per_seed,
        }

    claim = {"claim": "better out", "kind": "better", "sampler": "adr", "baseline": "uniform", "metric": "out_post_mean"}
    rows = [
        row("a", "uniform", -10.0),
        row("a", "adr", -5.0),
        row("b", "uniform", float("nan")),
        row("b", "adr", float("nan")),
    ]
    (judged,) = judge_claims([claim], rows)
    assert judged["verdict"] == "reproduced" and "b: no evaluation task to compare on" in judged["measured"]
    (partial,) = judge_claims([claim], [*rows, row("c", "uniform", -3.0), row("c", "adr", -1.0, seeds=0)])
    assert partial["verdict"] == "reproduced so far (2 of 3 distributions run)"
    assert "1 distribution(s) not run yet" in partial["measured"]
    (none,) = judge_claims([claim], rows[2:])
    assert none["verdict"] == "no evaluation task to compare on"


def test_better_needs_the_interval_of_the_difference_above_zero():
    def row(sampler, seeds):
        return {
            "distribution": "a",
            "sampler": sampler,
            "seeds": len(seeds),
            "in_post_mean": sum(seeds) / len(seeds),
            "in_post_seeds": seeds,
        }

    claim = {"claim": "better in", "kind": "better", "sampler": "adr", "baseline": "uniform", "metric": "in_post_mean"}
    # Higher mean, but the seeds overlap: not significant, so not reproduced.
    (overlapping,) = judge_claims([claim], [row("uniform", [-30.0, -20.0, -10.0]), row("adr", [-28.0, -18.0, -6.0])])
    assert overlapping["verdict"] == "not reproduced" and "not significant" in overlapping["measured"]
    (apart,) = judge_claims([claim], [row("uniform", [-30.0, -29.0, -31.0]), row("adr", [-10.0, -11.0, -9.0])])
    assert (
        apart["verdict"] == "reproduced"
        and ": better" in apart["measured"]
        and "significantly better on 1 of 1" in apart["measured"]
    )
    (single,) = judge_claims([claim], [row("uniform", [-30.0]), row("adr", [-10.0])])
    assert single["verdict"] == "not reproduced" and "fewer than 3 seeds" in single["measured"]
    (pair,) = judge_claims([claim], [row("uniform", [-30.0, -29.0]), row("adr", [-10.0, -11.0])])
    assert pair["verdict"] == "not reproduced" and "fewer than 3 seeds" in pair["measured"]


def test_one_seed_has_no_spread_over_seeds():
    # One seed's std over seeds is undefined: no "± 0.00" in the summary, and no seed-spread verdict.
    tasks = task_grid(-1.0, 1.0, 1.0)
    result = AdaptationResults(
        tasks, np.full(9, -30.0), np.ones(9), np.full(9, -10.0), np.ones(9), np.ones(9, dtype=bool), info={"seed": 0}
    )
    row = summarise(Cell("a", "adr", [0], [result], [], []), {})
    assert row["in_post_mean"] == -10.0 and math.isnan(row["in_post_std"]) and math.isnan(row["task_seed_std"])
    two = summarise(Cell("a", "uniform", [0, 1], [result, result], [], []), {})
    assert two["in_post_std"] == 0.0 and two["task_seed_std"] == 0.0
    claim = {"claim": "less spread", "kind": "lower_seed_std", "sampler": "adr", "baseline": "uniform"}
    (judged,) = judge_claims([claim], [row, two])
    assert judged["verdict"] == "needs two seeds or more" and "a: one seed" in judged["measured"]


def test_progress_says_evaluating_once_every_iteration_is_done(tmp_path):
    sweep = load_sweep_config("tiny")
    run = sweep.runs[0]
    stream = io.StringIO()
    progress = Progress(sweep, [run], tmp_path, 1, stream)
    (tmp_path / run.relative_dir).mkdir(parents=True)
    (tmp_path / run.relative_dir / "progress.csv").write_text("iteration\n" + "1\n" * run.config.iterations)
    progress.running.add(run.label)
    progress.update(force=True)
    assert "evaluating the last runs" in stream.getvalue() and "ETA" not in stream.getvalue()


def test_core_slots_are_disjoint_and_fit_the_allowed_cores():
    assert core_slots([0, 1], 2, 1) == [[0], [1]]
    assert core_slots([4, 5, 6, 7], 2, 2) == [[4, 5], [6, 7]]
    assert core_slots([0, 1, 2], 1, 2) == [[0, 1]]
    assert core_slots([0, 1], 2, 2) is None  # more threads than cores: the runs share them, unpinned


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="core pinning is Linux-only")
def test_a_pool_worker_runs_on_its_slot(tmp_path, monkeypatch):
    allowed = sorted(os.sched_getaffinity(0))
    seen = {}

    def fake_execute_run(config, run_dir, threads, parent_alive=None):
        seen["cores"] = sorted(os.sched_getaffinity(0))
        return {"status": "finished", "seconds": 0.0}

    monkeypatch.setattr(pool_module, "execute_run", fake_execute_run)
    try:
        _pool_worker({}, str(tmp_path), 1, str(tmp_path / "result.json"), None, [allowed[-1]])
    finally:
        os.sched_setaffinity(0, allowed)
    assert seen["cores"] == [allowed[-1]]
    assert json.loads((tmp_path / "result.json").read_text())["status"] == "finished"


def test_a_grid_over_task_families_and_method_variants(tmp_path):
    # Distributions may name their own env, evaluation and seeds; a sampler entry may change MAML's settings, and
    # "preset" takes each family's preset sampler.
    data = _tiny()
    data["distributions"] = [
        {"label": "nav", "env_kwargs": {"task_low": -0.5, "task_high": 0.5}},
        {
            "label": "cheetah",
            "env": "sb3_meta/HalfCheetahDirection-v0",
            "env_kwargs": {"max_episode_steps": 5},
            "evaluation": {"tasks": [[-1.0], [1.0]], "n_episodes": 2, "n_steps": 1},
            "seeds": [7],
        },
    ]
    data["samplers"] = [
        {"label": "maml", "sampler": "preset"},
        {"label": "joint", "sampler": "preset", "maml_kwargs": {"n_inner_steps": 0}},
    ]
    data.pop("report")
    sweep = load_sweep_config(_write(tmp_path / "families.yaml", data))
    runs = {str(run.relative_dir): run.config for run in sweep.runs}
    assert sorted(runs) == sorted(
        ["nav/maml/seed0", "nav/maml/seed1", "nav/joint/seed0", "nav/joint/seed1", "cheetah/maml/seed7", "cheetah/joint/seed7"]
    )
    cheetah, joint = runs["cheetah/maml/seed7"], runs["cheetah/joint/seed7"]
    assert cheetah.env == "sb3_meta/HalfCheetahDirection-v0" and cheetah.sampler == "choice"
    assert cheetah.sampler_kwargs == {"tasks": [[-1.0], [1.0]]}
    assert cheetah.maml_kwargs["n_inner_steps"] == 1 and joint.maml_kwargs["n_inner_steps"] == 0
    assert cheetah.evaluation.tasks == [[-1.0], [1.0]] and runs["nav/maml/seed0"].evaluation.step == 1.0
    assert runs["nav/maml/seed0"].sampler == "uniform" and runs["nav/maml/seed0"].env == "sb3_meta/Navigation2D-v0"
    row = describe_sweeps([str(tmp_path / "families.yaml")])[0]
    assert row["runs"] == 6 and row["env"] == "sb3_meta/Navigation2D-v0, sb3_meta/HalfCheetahDirection-v0"
    data["distributions"][1]["seeds"] = [7, 7]
    with pytest.raises(ConfigError, match=r"distributions\[1\].seeds"):
        load_sweep_config(_write(tmp_path / "bad.yaml", data))
    data["distributions"][1]["seeds"] = [7]
    data["samplers"][1]["maml_kwargs"] = {"n_inner_steps": -1}
    with pytest.raises(ConfigError, match="n_inner_steps"):
        load_sweep_config(_write(tmp_path / "bad.yaml", data))


def test_a_run_another_sweep_holds_or_finished_is_counted_as_such_never_as_failed(tiny_sweep, tmp_path):
    from sb3_meta.experiments.run_execution import ELSEWHERE, execute_run

    reference, _, _ = tiny_sweep
    run = load_sweep_config("tiny").runs[0]
    held = tmp_path / "held"
    held.mkdir()
    with open(held / ".lock", "w") as lock:  # another sweep's run process holds the folder
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = execute_run(run.config.to_dict(), str(held), 1, lock_timeout=0.2)
    assert result["status"] == ELSEWHERE and "another process" in result["reason"]
    assert not (held / ERROR_FILE).exists() and not (held / "progress.csv").exists()


def test_two_sweeps_on_one_folder_train_every_run_once_and_report_no_failure(tmp_path):
    output = tmp_path / "shared"
    command = [sys.executable, "-m", "sb3_meta.cli", "sweep", "tiny", "--output", str(output), "--no-report", "--workers", "1"]
    first, second = (subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2))
    outputs = [process.communicate(timeout=600) for process in (first, second)]
    assert [first.returncode, second.returncode] == [0, 0], outputs
    counts = []
    for stdout, stderr in outputs:
        assert "FAILED" not in stdout + stderr
        summary = next(line for line in stdout.splitlines() if " trained, " in line)
        trained, already = int(summary.split()[1]), int(summary.split(" already finished")[0].split()[-1])
        elsewhere = (
            int(summary.split(" finished or held by another sweep")[0].split()[-1]) if "another sweep" in summary else 0
        )
        counts.append((trained, already, elsewhere))
    assert sum(trained for trained, _, _ in counts) == 8  # every run trained once, by one of the two
    assert all(sum(count) == 8 for count in counts)
    assert len(list(output.glob(f"*/*/seed*/{FINISHED_FILE}"))) == 8


def test_paper_mujoco_distributions_name_their_own_env_iterations_seeds_and_curves():
    sweep = load_sweep_config("paper-mujoco")
    by_distribution: dict[str, list] = {}
    for run in sweep.runs:
        by_distribution.setdefault(run.distribution, []).append(run)
    assert [len(runs) for runs in by_distribution.values()] == [10, 10, 4, 4, 4, 4]
    ant_velocity, navigation, humanoid = (
        by_distribution[label][0].config for label in ("antvel-v0-5", "antnav-pm3", "humanoid-deg0-180")
    )
    assert (ant_velocity.iterations, navigation.iterations, humanoid.iterations) == (200, 100, 60)
    assert ant_velocity.learning_curves is not None and ant_velocity.learning_curves.every == 10
    assert navigation.learning_curves is None and navigation.env == "sb3_meta/AntNavigation-v0"
    assert humanoid.env_kwargs["task_high"] == 3.141593 and len(humanoid.evaluation.tasks) == 12
    assert describe_sweeps(["paper-mujoco"])[0]["iterations"] == 20 * 200 + 4 * 100 + 12 * 60
