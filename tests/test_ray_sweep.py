"""The tiny sweep as a real Ray Tune run on a local Ray (ray.init(num_cpus=2)), and its resume."""

from __future__ import annotations

import io
import json
import signal

import pytest

from sb3_meta.experiments.run_folder import FINISHED_FILE
from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import load_sweep_config

ray = pytest.importorskip("ray")
pytest.importorskip("ray.tune")


@pytest.fixture(scope="module")
def local_ray(tmp_path_factory):
    # Ray's session folder (logs, sockets) in the test's temporary folder, not a /tmp/ray that outlives the tests.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _temp_dir=str(tmp_path_factory.mktemp("ray")))
    try:
        yield
    finally:
        ray.shutdown()
    assert not ray.is_initialized()


def test_tiny_sweep_with_ray_tune(local_ray, tmp_path):
    sweep = load_sweep_config("tiny")
    output = tmp_path / "ray"
    # One run finished beforehand by the local pool: the Ray sweep skips it and writes the others beside it.
    finished = sweep.runs[0]
    partial = load_sweep_config("tiny")
    partial.runs = [finished]
    run_sweep(partial, output, workers=1, report=False, stream=io.StringIO())
    stream = io.StringIO()
    handler = signal.getsignal(signal.SIGINT)
    outcome = run_sweep(sweep, output, ray_address="auto", stream=stream)
    assert outcome.failed == [], stream.getvalue()
    assert signal.getsignal(signal.SIGINT) is handler  # Tune's own handler is gone: Ctrl-C raises KeyboardInterrupt again
    assert sorted(outcome.trained) == sorted(run.label for run in sweep.runs[1:])
    assert outcome.results[finished.label]["status"] == "skipped"
    for run in sweep.runs:
        assert (output / run.relative_dir / FINISHED_FILE).exists()
        assert json.loads((output / run.relative_dir / "config.json").read_text())["seed"] == run.seed
    for name in ("summary.csv", "summary.md", "heatmaps.png", "seeds_meta-adr.png", "curriculum_meta-adr.png"):
        assert (output / "report" / name).exists()
    assert "8/8 done" not in stream.getvalue() and "7/7 done" in stream.getvalue()
    # Run again: nothing to do, no trial started.
    again = run_sweep(sweep, output, ray_address="auto", report=False, stream=io.StringIO())
    assert again.trained == [] and again.failed == []
