"""benchmarks/publish_sweep.py: finished runs' results into the results folder, no models, the report beside them."""

from __future__ import annotations

import io
import pathlib
import sys

from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import load_sweep_config

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
from publish_sweep import publish  # noqa: E402


def test_publish_copies_finished_runs_without_models_and_empties_the_state_when_done(tmp_path):
    sweep = load_sweep_config("tiny")
    in_progress = tmp_path / "in-progress" / "tiny"
    run_sweep(sweep, in_progress, workers=1, report=False, stream=io.StringIO())
    results = tmp_path / "results" / "tiny"
    assert publish("tiny", in_progress, results) == (8, 8)
    published = sorted(p.name for p in (results / "sweep" / sweep.runs[0].relative_dir).iterdir())
    assert "model.zip" not in published and "checkpoints" not in published and "evaluation.json" in published
    assert (results / "report" / "report.md").exists() and not (results / "sweep" / "report").exists()
    assert not in_progress.exists()  # every run finished: the running state is gone
