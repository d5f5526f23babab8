"""Experiment configs: a grid of runs (training distributions x samplers x seeds) from one base run config, read
and checked before anything runs.

An experiment config (YAML or JSON) is a base run config plus the axes of the grid::

    name: navigation-uniform
    description: Fig. 2 ...
    base:                       # a run config (sb3_meta.experiments.config.RunConfig), without seed
      env: sb3_meta/Navigation2D-v0
      iterations: 200
      evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, n_steps: 1}
    distributions:              # env kwargs merged into base.env_kwargs, one entry per training box
      - {label: pm0.3, env_kwargs: {task_low: -0.3, task_high: 0.3}}
    samplers:                   # a sampler name, or {label, sampler, sampler_kwargs, maml_kwargs, algorithm, reptile_kwargs}
      - uniform
    seeds: [0, 1, 2, 3, 4]
    resources: {cpus_per_run: 1}
    report: {...}               # see sb3_meta.experiments.report

A distribution may also name its own ``env``, ``evaluation``, ``learning_curves``, ``iterations`` and ``seeds`` (a
grid over several task families);
a sampler entry's ``maml_kwargs`` are merged into the base's (a method variant, e.g. ``n_inner_steps: 0`` for
joint training), and the sampler name ``preset`` takes the env family's preset sampler (uniform where it has none).

Every run of the grid is checked (as a :class:`~sb3_meta.experiments.config.RunConfig`) when the config is read,
and so are the report settings (:mod:`sb3_meta.experiments.report_config`). Run ``(distribution, sampler, seed)``
lives in ``OUTPUT/<distribution>/<sampler>/seed<seed>/`` (:attr:`SweepRun.relative_dir`).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources
import pathlib
import re
from dataclasses import dataclass, field
from typing import Any

from sb3_meta.experiments.config import ConfigError, RunConfig, expect_count, read_config_file, rename_old_keys
from sb3_meta.experiments.report_config import check_report_config
from sb3_meta.utils.checks import is_integer, is_number

#: the sampler name of an experiment config that stands for the env family's preset sampler
PRESET_SAMPLER = "preset"
_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
_TOP_LEVEL_KEYS = {"name", "description", "paper", "base", "distributions", "samplers", "seeds", "resources", "report"}


@dataclass(frozen=True)
class SweepRun:
    """
    One run of a sweep.

    :param distribution: label of its training distribution
    :param sampler: label of its sampler
    :param seed: its seed
    :param config: the full run config
    """

    distribution: str
    sampler: str
    seed: int
    config: RunConfig

    @property
    def relative_dir(self) -> pathlib.Path:
        """:return: the run's folder inside the sweep's output folder."""
        return pathlib.Path(self.distribution) / self.sampler / f"seed{self.seed}"

    @property
    def label(self) -> str:
        return f"{self.distribution}/{self.sampler}/seed{self.seed}"


@dataclass
class SweepConfig:
    """
    An experiment: a base run config and the axes of its grid (see the module docstring for the file format).

    :param name: the experiment's name (the package config's file name)
    :param source: the file it was read from
    :param description: what the experiment reproduces
    :param distributions: ``(label, env_kwargs, overrides)`` per training distribution (``overrides``: its own
        ``env``, ``evaluation``, ``learning_curves``, ``iterations`` or ``seeds``, if it names them)
    :param samplers: ``(label, sampler name, sampler_kwargs, run keys)`` per sampler (run keys: its ``maml_kwargs``
        and, where it names them, ``algorithm`` and ``reptile_kwargs``)
    :param seeds: the seeds (of the distributions that do not name their own)
    :param runs: every run of the grid, distributions varying slowest, then samplers, then seeds
    :param cpus_per_run: CPU cores (torch threads) one run uses (Ray's per-trial resources)
    :param gpus_per_run: GPUs one Ray trial asks for
    :param report: the report settings (:mod:`sb3_meta.experiments.report`)
    """

    name: str
    source: str
    description: str
    distributions: list[tuple[str, dict[str, Any], dict[str, Any]]]
    samplers: list[tuple[str, str, dict[str, Any], dict[str, Any]]]
    seeds: list[int]
    runs: list[SweepRun]
    cpus_per_run: int = 1
    gpus_per_run: float = 0.0
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        """:return: meta-iterations of the whole grid."""
        return sum(run.config.iterations for run in self.runs)


def package_config_dir() -> pathlib.Path:
    """:return: the folder of the experiment configs shipped with the package."""
    return pathlib.Path(str(importlib.resources.files("sb3_meta.experiments") / "configs"))


def list_sweep_configs() -> list[str]:
    """:return: the names of the package's experiment configs."""
    return sorted(path.stem for path in package_config_dir().glob("*.yaml"))


def resolve_config(name_or_path: str | pathlib.Path) -> pathlib.Path:
    """:return: the file of a package config name (``tiny``) or of a path to a YAML/JSON file."""
    path = pathlib.Path(name_or_path)
    if path.suffix in (".yaml", ".yml", ".json") or path.exists():
        return path
    packaged = package_config_dir() / f"{name_or_path}.yaml"
    if packaged.exists():
        return packaged
    raise ConfigError(
        str(name_or_path),
        "",
        f"neither a config file nor a package experiment config (known: {', '.join(list_sweep_configs())})",
    )


def _check_label(source: str, key: str, label: Any) -> str:
    if not isinstance(label, str) or not _LABEL.fullmatch(label):
        raise ConfigError(source, key, f"a label must be a folder-safe name (letters, digits, . _ + -), got {label!r}")
    return label


def _check_box(source: str, key: str, env_kwargs: dict[str, Any]) -> None:
    """Check ``task_low < task_high`` here, so the error names the axis entry rather than a run."""
    if "task_low" not in env_kwargs or "task_high" not in env_kwargs:
        return
    low, high = env_kwargs["task_low"], env_kwargs["task_high"]
    lows, highs = (v if isinstance(v, list) else [v] for v in (low, high))
    if not all(is_number(v) for v in [*lows, *highs]):
        raise ConfigError(
            source, f"{key}.env_kwargs", f"task_low and task_high must be numbers or lists of numbers, got {low!r}, {high!r}"
        )
    if len(lows) != len(highs) and len(lows) != 1 and len(highs) != 1:
        raise ConfigError(source, f"{key}.env_kwargs", f"task_low and task_high have different lengths: {low!r}, {high!r}")
    pairs = zip(lows * len(highs) if len(lows) == 1 else lows, highs * len(lows) if len(highs) == 1 else highs)
    if any(lo >= hi for lo, hi in pairs):
        raise ConfigError(
            source, f"{key}.env_kwargs", f"the box needs task_low < task_high in every dimension, got {low!r} and {high!r}"
        )


_DISTRIBUTION_KEYS = {"label", "env_kwargs", "env", "evaluation", "learning_curves", "iterations", "seeds"}
_DISTRIBUTION_OVERRIDES = ("env", "evaluation", "learning_curves", "iterations")
_OPTIONAL = ", ".join([*_DISTRIBUTION_OVERRIDES, "seeds"])


def _read_distributions(source: str, entries: Any) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    if not isinstance(entries, list) or not entries:
        raise ConfigError(source, "distributions", f"expected a non-empty list of {{label, env_kwargs}}, got {entries!r}")
    out = []
    for index, entry in enumerate(entries):
        key = f"distributions[{index}]"
        if not isinstance(entry, dict) or set(entry) - _DISTRIBUTION_KEYS or "label" not in entry:
            raise ConfigError(
                source,
                key,
                f"expected {{label: ..., env_kwargs: {{...}}}} (optional: {_OPTIONAL}), got {entry!r}",
            )
        label = _check_label(source, f"{key}.label", entry["label"])
        env_kwargs = entry.get("env_kwargs") or {}
        if not isinstance(env_kwargs, dict):
            raise ConfigError(source, f"{key}.env_kwargs", f"expected a mapping, got {env_kwargs!r}")
        _check_box(source, key, env_kwargs)
        # Old key names are renamed here, once per file, so that the runs' checks below meet only new ones.
        overrides = rename_old_keys(
            {name: copy.deepcopy(entry[name]) for name in _DISTRIBUTION_OVERRIDES if name in entry}, source, f"{key}."
        )
        if "seeds" in entry:
            overrides["seeds"] = _read_seeds(source, entry["seeds"], f"{key}.seeds")
        out.append((label, env_kwargs, overrides))
    return out


#: what a sampler entry may set besides its sampler: a method variant (``maml_kwargs``) or another meta-learner
_SAMPLER_ENTRY_KEYS = {"label", "sampler", "sampler_kwargs", "maml_kwargs", "algorithm", "reptile_kwargs"}


def _read_samplers(source: str, entries: Any) -> list[tuple[str, str, dict[str, Any], dict[str, Any]]]:
    if not isinstance(entries, list) or not entries:
        raise ConfigError(
            source,
            "samplers",
            f"expected a non-empty list of sampler names or {{label, sampler, sampler_kwargs}}, got {entries!r}",
        )
    out = []
    for index, entry in enumerate(entries):
        key = f"samplers[{index}]"
        if isinstance(entry, str):
            entry = {"sampler": entry}
        if not isinstance(entry, dict) or set(entry) - _SAMPLER_ENTRY_KEYS or "sampler" not in entry:
            raise ConfigError(
                source, key, f"expected a sampler name or {{{', '.join(sorted(_SAMPLER_ENTRY_KEYS))}}}, got {entry!r}"
            )
        label = _check_label(source, f"{key}.label", entry.get("label", entry["sampler"]))
        for name in ("sampler_kwargs", "maml_kwargs", "reptile_kwargs"):
            if not isinstance(entry.get(name) or {}, dict):
                raise ConfigError(source, f"{key}.{name}", f"expected a mapping, got {entry[name]!r}")
        run_keys = rename_old_keys({"maml_kwargs": entry.get("maml_kwargs") or {}}, source, f"{key}.")
        run_keys.update({name: entry[name] for name in ("algorithm", "reptile_kwargs") if name in entry})
        out.append((label, entry["sampler"], entry.get("sampler_kwargs") or {}, run_keys))
    return out


def _read_seeds(source: str, seeds: Any, key: str = "seeds") -> list[int]:
    if not isinstance(seeds, list) or not seeds:
        raise ConfigError(source, key, f"expected a non-empty list of integers, got {seeds!r}")
    for index, seed in enumerate(seeds):
        if not is_integer(seed) or not 0 <= seed < 2**32:
            raise ConfigError(source, f"{key}[{index}]", f"expected an integer in [0, 2**32 - 1], got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(source, key, f"seeds repeat: {seeds}")
    return [int(seed) for seed in seeds]


def _read_resources(source: str, resources: Any) -> tuple[int, float]:
    if not isinstance(resources, dict) or set(resources) - {"cpus_per_run", "gpus_per_run"}:
        raise ConfigError(source, "resources", f"expected {{cpus_per_run: int, gpus_per_run: number}}, got {resources!r}")
    cpus = resources.get("cpus_per_run", 1)
    gpus = resources.get("gpus_per_run", 0)
    cpus = expect_count(source, "resources.cpus_per_run", cpus)
    if not is_number(gpus) or gpus < 0:
        raise ConfigError(source, "resources.gpus_per_run", f"expected a number >= 0, got {gpus!r}")
    return cpus, float(gpus)


def _unique(source: str, key: str, labels: list[str]) -> None:
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise ConfigError(source, key, f"labels must be unique, {repeated[0]!r} repeats")


def _run_data(
    base: dict[str, Any],
    overrides: dict[str, Any],
    env_kwargs: dict[str, Any],
    sampler: str,
    sampler_kwargs: dict[str, Any],
    run_keys: dict[str, Any],
) -> dict[str, Any]:
    """:return: the run config of one (distribution, sampler) cell: the base, then the distribution's, then the sampler's"""
    run_data = copy.deepcopy(base)
    run_data.update({name: value for name, value in copy.deepcopy(overrides).items() if name != "seeds"})
    run_data["env_kwargs"] = {**(run_data.get("env_kwargs") or {}), **copy.deepcopy(env_kwargs)}
    for section in ("maml_kwargs", "reptile_kwargs"):
        if section in run_keys:
            run_data[section] = {**(run_data.get(section) or {}), **copy.deepcopy(run_keys[section])}
    if "algorithm" in run_keys:
        run_data["algorithm"] = run_keys["algorithm"]
    # The base may hold both algorithms' settings: each run keeps its own algorithm's.
    if run_data.get("algorithm", "maml") == "reptile" and not run_keys.get("maml_kwargs"):
        run_data.pop("maml_kwargs", None)
    if run_data.get("algorithm", "maml") == "maml" and not run_keys.get("reptile_kwargs"):
        run_data.pop("reptile_kwargs", None)
    if sampler != PRESET_SAMPLER:  # else RunConfig takes the family's preset sampler, as for a run config
        run_data.update(sampler=sampler, sampler_kwargs=copy.deepcopy(sampler_kwargs))
    return run_data


def sweep_config_from_dict(data: Any, source: str, name: str) -> SweepConfig:
    """
    Read and check an experiment config: the axes, then every run of the grid as a run config.

    :param data: the mapping read from the file
    :param source: the file, for error messages
    :param name: the experiment's name when the config gives none
    :raises ConfigError: naming ``source`` and the key (for a run: ``source [distribution/sampler/seed]: key``)
    """
    if not isinstance(data, dict):
        raise ConfigError(
            source, "<top level>", f"expected a mapping with base, distributions, samplers and seeds, got {data!r}"
        )
    unknown = sorted(set(data) - _TOP_LEVEL_KEYS)
    if unknown:
        raise ConfigError(source, unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_LEVEL_KEYS))})")
    for key in ("base", "distributions", "samplers", "seeds"):
        if key not in data:
            raise ConfigError(source, key, "missing (an experiment config needs base, distributions, samplers and seeds)")
    base = data["base"]
    if not isinstance(base, dict):
        raise ConfigError(source, "base", f"expected a run config mapping, got {base!r}")
    for key in ("seed", "sampler", "sampler_kwargs"):
        if key in base:
            raise ConfigError(source, f"base.{key}", "is set by the axes (seeds, samplers); remove it from base")
    base = rename_old_keys(base, source, "base.")
    distributions = _read_distributions(source, data["distributions"])
    samplers = _read_samplers(source, data["samplers"])
    seeds = _read_seeds(source, data["seeds"])
    _unique(source, "distributions", [label for label, _, _ in distributions])
    _unique(source, "samplers", [label for label, *_ in samplers])
    cpus, gpus = _read_resources(source, data.get("resources") or {})
    report = data.get("report") or {}
    if not isinstance(report, dict):
        raise ConfigError(source, "report", f"expected a mapping, got {report!r}")
    if "name" in base:
        raise ConfigError(source, "base.name", "is set per run (<experiment>/<distribution>/<sampler>/seed<seed>); remove it")
    experiment = str(data.get("name", name))
    runs = []
    for dist_label, env_kwargs, overrides in distributions:
        dist_seeds = overrides.get("seeds", seeds)
        for sampler_label, sampler, sampler_kwargs, run_keys in samplers:
            run_data = _run_data(base, overrides, env_kwargs, sampler, sampler_kwargs, run_keys)
            run_data["seed"] = dist_seeds[0]
            # Seeds change nothing else, so one check per (distribution, sampler) covers them all.
            config = RunConfig.from_dict(run_data, source=f"{source} [{dist_label}/{sampler_label}]")
            for seed in dist_seeds:
                run_name = f"{experiment}/{dist_label}/{sampler_label}/seed{seed}"
                runs.append(SweepRun(dist_label, sampler_label, seed, dataclasses.replace(config, seed=seed, name=run_name)))
    sweep = SweepConfig(
        name=experiment,
        source=source,
        description=str(data.get("description", "")),
        distributions=distributions,
        samplers=samplers,
        seeds=seeds,
        runs=runs,
        cpus_per_run=cpus,
        gpus_per_run=gpus,
        report=report,
    )
    check_report_config(report, source, [label for label, _, _ in distributions], runs[0].config.evaluation)
    return sweep


def load_sweep_config(name_or_path: str | pathlib.Path) -> SweepConfig:
    """Read and check an experiment config: a package config name (``tiny``) or a YAML/JSON path."""
    path = resolve_config(name_or_path)
    return sweep_config_from_dict(read_config_file(path), source=str(path), name=path.stem)


def default_output(sweep: SweepConfig) -> pathlib.Path:
    """:return: where a sweep writes when no output folder is given: ``runs/sweeps/<name>``."""
    return pathlib.Path("runs") / "sweeps" / sweep.name
