"""Experiments: run configs, one-folder resumable runs, sweeps over grids of runs, and their reports."""
