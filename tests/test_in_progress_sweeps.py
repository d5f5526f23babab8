"""A sweep that spans sessions (benchmarks/in-progress/<sweep>/) must still resume with this code: every committed
run folder's config.json equals what the package config now makes of that run (else train_run refuses the folder)."""

from __future__ import annotations

import json
import pathlib

from sb3_meta.experiments.config import rename_old_keys
from sb3_meta.experiments.sweep_config import load_sweep_config

IN_PROGRESS = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "in-progress"
SWEEPS = sorted(path.name for path in IN_PROGRESS.iterdir() if path.is_dir()) if IN_PROGRESS.is_dir() else []


def test_committed_run_folders_match_the_package_config():
    # One test over every sweep in progress (none once the last one is published and its folder emptied).
    for name in SWEEPS:
        sweep = load_sweep_config(name)
        checked = 0
        for run in sweep.runs:
            path = IN_PROGRESS / name / run.relative_dir / "config.json"
            if path.exists():
                saved = rename_old_keys(json.loads(path.read_text()), str(path), warn=False)
                saved.pop("version", None)
                saved.setdefault("learning_curves", None)
                assert saved == run.config.to_dict(), f"{name}: {run.label}"
                checked += 1
        assert checked, f"benchmarks/in-progress/{name} holds no run folder of the {name} config"
