"""benchmarks/sweep_subset.py: a config with some distributions of another runs the same runs into the same folder."""

from __future__ import annotations

import io
import pathlib
import sys

import pytest

from sb3_meta.experiments.run_folder import run_state
from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import load_sweep_config

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
from sweep_subset import write_subset  # noqa: E402


def test_two_subsets_run_the_full_sweeps_runs_into_one_folder(tmp_path):
    output = tmp_path / "sweep"
    for label in ("pm0.5", "pm1.0"):
        subset = tmp_path / f"{label}.yaml"
        assert write_subset("tiny", [label], subset) == 4
        run_sweep(load_sweep_config(subset), output, workers=1, report=False, stream=io.StringIO())
    full = load_sweep_config("tiny")
    assert all(run_state(output / run.relative_dir) == "finished" for run in full.runs)
    outcome = run_sweep(full, output, workers=1, report=False, stream=io.StringIO())
    assert {result["status"] for result in outcome.results.values()} == {"skipped"}


def test_an_unknown_distribution_is_named_with_the_known_ones(tmp_path):
    with pytest.raises(SystemExit, match="has no distribution pm9 .*pm0.5, pm1.0"):
        write_subset("tiny", ["pm0.5", "pm9"], tmp_path / "subset.yaml")
    assert not (tmp_path / "subset.yaml").exists()
