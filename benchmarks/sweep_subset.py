"""Write an experiment config that keeps only some distributions of another, with the same runs.

A sweep that spans sessions can need two commits at once: paper-mujoco's Ant-Velocity runs resume on the commit
they started on, while its Ant-Navigation and Humanoid runs must run on a later one. Two sweeps on one folder
never train the same run (each run folder is locked), so each commit runs a subset of the grid into the same
folder. This writes the subset with the installed package's config (so run it in the venv of the commit that will
run it) and checks that every kept run's config, its name included, equals the full config's, so that the subset
resumes the full sweep's run folders and its results are the full sweep's. The subset has no report settings: run
it with ``--no-report`` and write the report from the full config (``publish_sweep.py``).

    python benchmarks/sweep_subset.py paper-mujoco antvel-v0-3 antvel-v0-5 --output ../paper-mujoco-antvel.yaml
    taskset -c 0 sb3-meta sweep ../paper-mujoco-antvel.yaml --output benchmarks/in-progress/paper-mujoco --no-report
"""

from __future__ import annotations

import argparse
import pathlib

import yaml

from sb3_meta.experiments.config import read_config_file
from sb3_meta.experiments.sweep_config import load_sweep_config, resolve_config


def write_subset(config: str, labels: list[str], output: pathlib.Path) -> int:
    """
    :param config: a package experiment name or a config file
    :param labels: the distributions to keep
    :param output: the YAML file to write
    :return: how many runs the subset has
    :raises SystemExit: for a label the config does not have
    """
    path = resolve_config(config)
    data = read_config_file(path)
    known = [entry["label"] for entry in data["distributions"]]
    unknown = [label for label in labels if label not in known]
    if unknown:
        raise SystemExit(f"{path.name} has no distribution {', '.join(unknown)} (it has: {', '.join(known)})")
    data["name"] = data.get("name", path.stem)
    data["distributions"] = [entry for entry in data["distributions"] if entry["label"] in labels]
    # The report's figures and claims name every distribution; the full config writes the report.
    data.pop("report", None)
    output.write_text(
        f"# {', '.join(labels)} of {path.name}, written by benchmarks/sweep_subset.py\n"
        + yaml.safe_dump(data, sort_keys=False)
    )
    full = {run.label: run.config for run in load_sweep_config(path).runs}
    subset = load_sweep_config(output).runs
    different = [run.label for run in subset if run.config != full[run.label]]
    if different:
        output.unlink()
        raise SystemExit(f"the subset's runs {', '.join(different)} differ from {path.name}'s (nothing written)")
    return len(subset)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("config", help="a package experiment name or a config file")
    parser.add_argument("labels", nargs="+", help="the distributions to keep")
    parser.add_argument("--output", type=pathlib.Path, required=True, help="the YAML file to write")
    args = parser.parse_args()
    n_runs = write_subset(args.config, args.labels, args.output)
    print(f"{args.output}: {n_runs} runs, each equal to its run in {args.config}")


if __name__ == "__main__":
    main()
