"""Sweeps: a grid of runs (training distributions x samplers x seeds) from one experiment config, run by a local
process pool or by Ray Tune, resumable by folder.

An experiment config (YAML or JSON) is a base run config plus the axes of the grid::

    name: navigation-uniform
    description: Fig. 2 ...
    base:                       # a run config (sb3_meta.experiments.config.RunConfig), without seed
      env: sb3_meta/Navigation2D-v0
      iterations: 200
      evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, num_steps: 1}
    distributions:              # env kwargs merged into base.env_kwargs, one entry per training box
      - {label: pm0.3, env_kwargs: {task_low: -0.3, task_high: 0.3}}
    samplers:                   # a sampler name, or {label, sampler, sampler_kwargs, maml_kwargs}
      - uniform
    seeds: [0, 1, 2, 3, 4]
    resources: {cpus_per_run: 1}
    report: {...}               # see sb3_meta.experiments.report

A distribution may also name its own ``env``, ``evaluation`` and ``seeds`` (a grid over several task families);
a sampler entry's ``maml_kwargs`` are merged into the base's (a method variant, e.g. ``num_inner_steps: 0`` for
joint training), and the sampler name ``preset`` takes the env family's preset sampler (uniform where it has none).

Every run of the grid is checked (as a :class:`~sb3_meta.experiments.config.RunConfig`) when the config is read,
before anything runs. Run ``(distribution, sampler, seed)`` lives in ``OUTPUT/<distribution>/<sampler>/seed<seed>/``;
a folder holding ``summary.json`` is finished and skipped, any other one is resumed by
:func:`~sb3_meta.experiments.runner.train_run` from its last checkpoint.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources
import json
import multiprocessing
import os
import pathlib
import re
import shutil
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

from sb3_meta.experiments.config import ConfigError, RunConfig, read_config_file

#: the sampler name of an experiment config that stands for the env family's preset sampler
PRESET_SAMPLER = "preset"
#: the file whose presence marks a finished run (written last by ``train_run``)
FINISHED_FILE = "summary.json"
#: traceback of a run's last failure, in its folder
ERROR_FILE = "error.log"
#: the outcome of every run of the latest sweep, in the sweep's folder
STATUS_FILE = "sweep_status.json"
#: how long an interrupted sweep lets a run's process end after SIGTERM before killing it
_STOP_TIMEOUT_S = 10.0

#: seconds per meta-iteration of one run on one torch thread, per env, and where the figure comes from (``--list``)
SECONDS_PER_ITERATION: dict[str, tuple[float, str]] = {
    "sb3_meta/Navigation2D-v0": (
        2.2,
        "Navigation2D: measured, the navigation-uniform sweep on this 2-core machine, two runs side by side with "
        "one torch thread each: 383-523 s per run of 200 iterations and the 81-goal evaluation when nothing else ran "
        "(one run alone on two threads: about 1.1 s per iteration, the same throughput)",
    ),
    "sb3_meta/HalfCheetahDirection-v0": (
        11.5,
        "HalfCheetahDirection: measured with the mujoco.batch engine, the mujoco-standard sweep's first two MAML runs "
        "side by side on this 2-core machine, one torch thread and one physics thread each: median 11.4-11.7 s per "
        "iteration over iterations 1-60 (reference batch sizes, no early ends); joint-training (pretrained) runs collect "
        "one phase and cost less",
    ),
    "sb3_meta/HalfCheetahVelocity-v0": (
        11.5,
        "HalfCheetahVelocity: as HalfCheetahDirection measured (the same physics, batch sizes and episode lengths)",
    ),
    "sb3_meta/AntVelocity-v0": (
        36.0,
        "AntVelocity: from measured parts, with the mujoco.batch engine: 160,000 steps at its 1-thread rate of 5,264 "
        "steps/s (benchmarks/throughput.py, 30.4 s) plus the 1-thread inner and TRPO steps of 5.6 s; before the engine, "
        "41-44 s measured (benchmarks/configs/ant-velocity-short.yaml, two runs side by side); evaluation not counted",
    ),
    "sb3_meta/AntDirection-v0": (36.0, "AntDirection: as AntVelocity (the same Ant physics and batch sizes)"),
    "sb3_meta/AntNavigation-v0": (
        36.0,
        "AntNavigation: as AntVelocity (the same Ant physics and batch sizes); the 841-goal evaluation not counted",
    ),
    "sb3_meta/HumanoidDirection-v0": (
        53.5,
        "HumanoidDirection: from measured parts, for full-length episodes: 160,000 steps at the engine's 1-thread rate "
        "of 3,740 steps/s (benchmarks/throughput.py, 42.8 s) plus its 1-thread inner and TRPO steps (10.7 s); falling "
        "humanoids end episodes early and cost less (35-37 s measured before the engine in the first 3 iterations of "
        "benchmarks/configs/humanoid-direction-short.yaml, 54,000 steps per iteration)",
    ),
}
_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
_TOP_LEVEL_KEYS = {"name", "description", "paper", "base", "distributions", "samplers", "seeds", "resources", "report"}


def available_cores() -> int:
    """:return: the CPU cores this process may use."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def core_slots(cores: list[int], workers: int, threads: int) -> list[list[int]] | None:
    """
    Disjoint sets of ``threads`` cores, one per worker, to pin the sweep's runs to: two runs that share no core
    keep their caches and do not migrate (a few percent faster on the 2-core reference machine). Pinning changes
    no result.

    :param cores: the cores this process may use
    :return: ``None`` when ``workers x threads`` exceeds them (the runs then share all cores, unpinned)
    """
    if workers * threads > len(cores):
        return None
    return [cores[slot * threads : (slot + 1) * threads] for slot in range(workers)]


def _pin_to_cores(cores: list[int] | None) -> None:
    if cores is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cores)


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
        ``env``, ``evaluation`` or ``seeds``, if it names them)
    :param samplers: ``(label, sampler name, sampler_kwargs, maml_kwargs)`` per sampler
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

    def estimated_hours(self, cores: int | None = None) -> tuple[float | None, str]:
        """:return: :func:`estimate_hours` of this grid on ``cores`` cores (default: this machine's)."""
        return estimate_hours(self.runs[0].config.env, self.iterations, self.cpus_per_run, cores)


def estimate_hours(env: str, iterations: int, cpus_per_run: int = 1, cores: int | None = None) -> tuple[float | None, str]:
    """
    :param env: the env id of the runs
    :param iterations: meta-iterations of all runs together
    :param cpus_per_run: cores one run uses
    :param cores: cores running runs side by side (default: this machine's)
    :return: estimated wall-clock hours (``None`` for an env with no measurement in :data:`SECONDS_PER_ITERATION`)
        and where the seconds per iteration come from; evaluation and start-up are not counted
    """
    cores = cores or available_cores()
    if env not in SECONDS_PER_ITERATION:
        return None, f"no measured seconds per iteration for {env}"
    seconds, where = SECONDS_PER_ITERATION[env]
    return iterations * seconds / max(cores // cpus_per_run, 1) / 3600, f"{seconds} s/iteration: {where}"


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


def _fail(source: str, key: str, message: str) -> ConfigError:
    return ConfigError(source, key, message)


def _check_label(source: str, key: str, label: Any) -> str:
    if not isinstance(label, str) or not _LABEL.fullmatch(label):
        raise _fail(source, key, f"a label must be a folder-safe name (letters, digits, . _ + -), got {label!r}")
    return label


def _check_box(source: str, key: str, env_kwargs: dict[str, Any]) -> None:
    """Check ``task_low < task_high`` here, so the error names the axis entry rather than a run."""
    if "task_low" not in env_kwargs or "task_high" not in env_kwargs:
        return
    low, high = env_kwargs["task_low"], env_kwargs["task_high"]
    lows, highs = (v if isinstance(v, list) else [v] for v in (low, high))
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in [*lows, *highs]):
        raise _fail(
            source, f"{key}.env_kwargs", f"task_low and task_high must be numbers or lists of numbers, got {low!r}, {high!r}"
        )
    if len(lows) != len(highs) and len(lows) != 1 and len(highs) != 1:
        raise _fail(source, f"{key}.env_kwargs", f"task_low and task_high have different lengths: {low!r}, {high!r}")
    pairs = zip(lows * len(highs) if len(lows) == 1 else lows, highs * len(lows) if len(highs) == 1 else highs)
    if any(lo >= hi for lo, hi in pairs):
        raise _fail(
            source, f"{key}.env_kwargs", f"the box needs task_low < task_high in every dimension, got {low!r} and {high!r}"
        )


_DISTRIBUTION_KEYS = {"label", "env_kwargs", "env", "evaluation", "seeds"}


def _read_distributions(source: str, entries: Any) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    if not isinstance(entries, list) or not entries:
        raise _fail(source, "distributions", f"expected a non-empty list of {{label, env_kwargs}}, got {entries!r}")
    out = []
    for index, entry in enumerate(entries):
        key = f"distributions[{index}]"
        if not isinstance(entry, dict) or set(entry) - _DISTRIBUTION_KEYS or "label" not in entry:
            raise _fail(
                source, key, f"expected {{label: ..., env_kwargs: {{...}}}} (optional: env, evaluation, seeds), got {entry!r}"
            )
        label = _check_label(source, f"{key}.label", entry["label"])
        env_kwargs = entry.get("env_kwargs") or {}
        if not isinstance(env_kwargs, dict):
            raise _fail(source, f"{key}.env_kwargs", f"expected a mapping, got {env_kwargs!r}")
        _check_box(source, key, env_kwargs)
        overrides = {name: copy.deepcopy(entry[name]) for name in ("env", "evaluation") if name in entry}
        if "seeds" in entry:
            overrides["seeds"] = _read_seeds(source, entry["seeds"], f"{key}.seeds")
        out.append((label, env_kwargs, overrides))
    return out


def _read_samplers(source: str, entries: Any) -> list[tuple[str, str, dict[str, Any], dict[str, Any]]]:
    if not isinstance(entries, list) or not entries:
        raise _fail(
            source,
            "samplers",
            f"expected a non-empty list of sampler names or {{label, sampler, sampler_kwargs}}, got {entries!r}",
        )
    out = []
    for index, entry in enumerate(entries):
        key = f"samplers[{index}]"
        if isinstance(entry, str):
            entry = {"sampler": entry}
        allowed = {"label", "sampler", "sampler_kwargs", "maml_kwargs"}
        if not isinstance(entry, dict) or set(entry) - allowed or "sampler" not in entry:
            raise _fail(
                source, key, f"expected a sampler name or {{label, sampler, sampler_kwargs, maml_kwargs}}, got {entry!r}"
            )
        label = _check_label(source, f"{key}.label", entry.get("label", entry["sampler"]))
        for name in ("sampler_kwargs", "maml_kwargs"):
            if not isinstance(entry.get(name) or {}, dict):
                raise _fail(source, f"{key}.{name}", f"expected a mapping, got {entry[name]!r}")
        out.append((label, entry["sampler"], entry.get("sampler_kwargs") or {}, entry.get("maml_kwargs") or {}))
    return out


def _read_seeds(source: str, seeds: Any, key: str = "seeds") -> list[int]:
    if not isinstance(seeds, list) or not seeds:
        raise _fail(source, key, f"expected a non-empty list of integers, got {seeds!r}")
    for index, seed in enumerate(seeds):
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise _fail(source, f"{key}[{index}]", f"expected an integer, got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise _fail(source, key, f"seeds repeat: {seeds}")
    return list(seeds)


def _read_resources(source: str, resources: Any) -> tuple[int, float]:
    if not isinstance(resources, dict) or set(resources) - {"cpus_per_run", "gpus_per_run"}:
        raise _fail(source, "resources", f"expected {{cpus_per_run: int, gpus_per_run: number}}, got {resources!r}")
    cpus = resources.get("cpus_per_run", 1)
    gpus = resources.get("gpus_per_run", 0)
    if isinstance(cpus, bool) or not isinstance(cpus, int) or cpus < 1:
        raise _fail(source, "resources.cpus_per_run", f"expected an integer >= 1, got {cpus!r}")
    if isinstance(gpus, bool) or not isinstance(gpus, (int, float)) or gpus < 0:
        raise _fail(source, "resources.gpus_per_run", f"expected a number >= 0, got {gpus!r}")
    return cpus, float(gpus)


def _unique(source: str, key: str, labels: list[str]) -> None:
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise _fail(source, key, f"labels must be unique, {repeated[0]!r} repeats")


def sweep_config_from_dict(data: Any, source: str, name: str) -> SweepConfig:
    """
    Read and check an experiment config: the axes, then every run of the grid as a run config.

    :param data: the mapping read from the file
    :param source: the file, for error messages
    :param name: the experiment's name when the config gives none
    :raises ConfigError: naming ``source`` and the key (for a run: ``source [distribution/sampler/seed]: key``)
    """
    if not isinstance(data, dict):
        raise _fail(source, "<top level>", f"expected a mapping with base, distributions, samplers and seeds, got {data!r}")
    unknown = sorted(set(data) - _TOP_LEVEL_KEYS)
    if unknown:
        raise _fail(source, unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_LEVEL_KEYS))})")
    for key in ("base", "distributions", "samplers", "seeds"):
        if key not in data:
            raise _fail(source, key, "missing (an experiment config needs base, distributions, samplers and seeds)")
    base = data["base"]
    if not isinstance(base, dict):
        raise _fail(source, "base", f"expected a run config mapping, got {base!r}")
    for key in ("seed", "sampler", "sampler_kwargs"):
        if key in base:
            raise _fail(source, f"base.{key}", "is set by the axes (seeds, samplers); remove it from base")
    distributions = _read_distributions(source, data["distributions"])
    samplers = _read_samplers(source, data["samplers"])
    seeds = _read_seeds(source, data["seeds"])
    _unique(source, "distributions", [label for label, _, _ in distributions])
    _unique(source, "samplers", [label for label, *_ in samplers])
    cpus, gpus = _read_resources(source, data.get("resources") or {})
    report = data.get("report") or {}
    if not isinstance(report, dict):
        raise _fail(source, "report", f"expected a mapping, got {report!r}")
    if "name" in base:
        raise _fail(source, "base.name", "is set per run (<experiment>/<distribution>/<sampler>/seed<seed>); remove it")
    experiment = str(data.get("name", name))
    runs = []
    for dist_label, env_kwargs, overrides in distributions:
        dist_seeds = overrides.get("seeds", seeds)
        for sampler_label, sampler, sampler_kwargs, maml_kwargs in samplers:
            run_data = copy.deepcopy(base)
            run_data.update({name: value for name, value in copy.deepcopy(overrides).items() if name != "seeds"})
            run_data["env_kwargs"] = {**(run_data.get("env_kwargs") or {}), **copy.deepcopy(env_kwargs)}
            run_data["maml_kwargs"] = {**(run_data.get("maml_kwargs") or {}), **copy.deepcopy(maml_kwargs)}
            run_data["seed"] = dist_seeds[0]
            if sampler != PRESET_SAMPLER:  # else RunConfig takes the family's preset sampler, as for a run config
                run_data.update(sampler=sampler, sampler_kwargs=copy.deepcopy(sampler_kwargs))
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
    from sb3_meta.experiments.report import check_report_config  # the report module imports this one

    check_report_config(sweep)
    return sweep


def load_sweep_config(name_or_path: str | pathlib.Path) -> SweepConfig:
    """Read and check an experiment config: a package config name (``tiny``) or a YAML/JSON path."""
    path = resolve_config(name_or_path)
    return sweep_config_from_dict(read_config_file(path), source=str(path), name=path.stem)


def default_output(sweep: SweepConfig) -> pathlib.Path:
    """:return: where a sweep writes when no output folder is given: ``runs/sweeps/<name>``."""
    return pathlib.Path("runs") / "sweeps" / sweep.name


def run_state(run_dir: pathlib.Path) -> str:
    """:return: ``"finished"`` (has ``summary.json``), ``"started"`` (a folder without it) or ``"new"``."""
    if (run_dir / FINISHED_FILE).exists():
        return "finished"
    return "started" if run_dir.exists() else "new"


def _iterations_done(run_dir: pathlib.Path, iterations: int) -> int:
    """:return: meta-iterations a run has logged (for the ETA; approximate for a resumed run)."""
    if (run_dir / FINISHED_FILE).exists():
        return iterations
    progress = run_dir / "progress.csv"
    if not progress.exists():
        return 0
    with open(progress, "rb") as handle:
        rows = sum(1 for _ in handle) - 1
    return min(max(rows, 0), iterations)


def _exit_with_parent(parent_alive: Any) -> None:
    """
    Exit when the sweep process is gone (killed), so that no orphan run goes on writing into its folder: the sweep
    holds the only write end of ``parent_alive``, so reading it ends when the sweep dies. (Watching the parent pid
    is not enough: a fork server's children have the server as parent, and it lives as long as they do.)
    """
    try:
        parent_alive.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)


class RunHeld(RuntimeError):
    """Another process (another sweep on the same folder) holds the run folder's lock."""


def _lock_run_dir(run_dir: pathlib.Path, timeout: float = 10.0) -> Any:
    """
    Hold an exclusive lock on the run folder for this process's life (released by the OS when it dies), so that
    two sweeps on one folder never train the same run at once. A killed sweep's runs exit within a second
    (:func:`_exit_with_parent`), so a short wait lets a restarted sweep take them over.

    :raises RunHeld: when the lock is still held after ``timeout`` seconds
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        return None
    handle = open(run_dir / ".lock", "w")
    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return handle
        except BlockingIOError:
            if time.monotonic() > deadline:
                handle.close()
                raise RunHeld(f"{run_dir} is being trained by another process (its .lock is held)") from None
            time.sleep(0.2)


#: the status of a run that another sweep on the same folder finished or is training
ELSEWHERE = "elsewhere"


def execute_run(
    config: dict[str, Any], run_dir: str, threads: int, parent_alive: Any = None, lock_timeout: float = 10.0
) -> dict[str, Any]:
    """
    Train one run in its folder (resuming or skipping it as ``train_run`` does), in the calling process; every
    error is caught, its traceback written to ``run_dir/error.log``.

    :param config: the run config as a dict (:meth:`RunConfig.to_dict`)
    :param run_dir: the run folder
    :param threads: torch threads of the run
    :param parent_alive: the read end of a pipe whose write end the sweep holds: the process exits when it closes
    :param lock_timeout: seconds to wait for a run folder another process holds
    :return: ``{"status": "finished" | "elsewhere" | "failed", "seconds": ..., "error": ...}``;
        ``"elsewhere"``: another sweep on the same folder finished the run or is training it
    """
    if parent_alive is not None:
        threading.Thread(target=_exit_with_parent, args=(parent_alive,), daemon=True).start()
    import torch as th

    from sb3_meta.experiments.runner import train_run

    th.set_num_threads(threads)
    path = pathlib.Path(run_dir)
    start = time.perf_counter()
    if (path / FINISHED_FILE).exists():  # the sweep starts only unfinished runs: another one finished it since
        return {"status": ELSEWHERE, "seconds": 0.0, "reason": "finished by another process"}
    try:
        path.mkdir(parents=True, exist_ok=True)
        try:
            lock = _lock_run_dir(path, lock_timeout)
        except RunHeld:
            return {"status": ELSEWHERE, "seconds": time.perf_counter() - start, "reason": "being trained by another process"}
        try:
            if (path / FINISHED_FILE).exists():  # finished by another sweep while we waited for the lock
                return {"status": ELSEWHERE, "seconds": 0.0, "reason": "finished by another process"}
            # The run's share of the cores steps its sub-envs too (1: in its own process, no oversubscription).
            train_run(RunConfig.from_dict(config, source=str(path / "config.json")), path, n_workers=threads)
        finally:
            if lock is not None:
                lock.close()
    except BaseException as error:  # a run must never take the sweep down with it
        text = traceback.format_exc()
        (path / ERROR_FILE).write_text(text)
        if isinstance(error, KeyboardInterrupt):
            raise
        return {"status": "failed", "seconds": time.perf_counter() - start, "error": f"{type(error).__name__}: {error}"}
    (path / ERROR_FILE).unlink(missing_ok=True)
    return {"status": "finished", "seconds": time.perf_counter() - start}


def _pool_worker(
    config: dict[str, Any], run_dir: str, threads: int, result_path: str, parent_alive: Any, cores: list[int] | None
) -> None:
    _pin_to_cores(cores)
    result = execute_run(config, run_dir, threads, parent_alive=parent_alive)
    tmp = f"{result_path}.tmp"
    pathlib.Path(tmp).write_text(json.dumps(result))
    os.replace(tmp, result_path)


class Progress:
    """
    The progress display: one line per change, ``done/running/left``, failures, elapsed time and an ETA from the
    meta-iterations completed in this sweep so far.

    :param runs: the runs to do (finished ones excluded)
    :param output: the sweep folder
    :param cores: cores the sweep's runs use together (runs side by side x torch threads each), for the first ETA
    :param stream: where lines go
    """

    def __init__(self, sweep: SweepConfig, runs: list[SweepRun], output: pathlib.Path, cores: int, stream: TextIO) -> None:
        self.runs = runs
        self.output = output
        self.stream = stream
        self.total = len(runs)
        self.skipped = len(sweep.runs) - len(runs)
        self.done = 0
        self.failed: list[str] = []
        self.running: set[str] = set()
        self.start = time.perf_counter()
        self._start_iterations = self._iterations()
        self._last_line = ""
        # SECONDS_PER_ITERATION is per run on one thread; a run on t threads is about t times as fast (measured
        # for Navigation2D: 2.2 s on one thread with two runs side by side, 1.1 s on two threads alone).
        estimate = estimate_hours(sweep.runs[0].config.env, sweep.iterations, 1, cores)[0]
        self._prior_seconds = None if estimate is None else estimate * 3600 * self.total / max(len(sweep.runs), 1)

    def _iterations(self) -> int:
        return sum(_iterations_done(self.output / run.relative_dir, run.config.iterations) for run in self.runs)

    def eta(self) -> float | None:
        """:return: seconds left, from this sweep's rate of meta-iterations (before any: the config's estimate)."""
        done = self._iterations() - self._start_iterations
        total = sum(run.config.iterations for run in self.runs)
        elapsed = time.perf_counter() - self.start
        if done > 0:
            return max(total - self._start_iterations - done, 0) * elapsed / done
        return None if self._prior_seconds is None else max(self._prior_seconds - elapsed, 0.0)

    def _eta_text(self, eta: float | None) -> str:
        if eta is None or self.done + len(self.failed) >= self.total:
            return ""
        if eta < 1.0 and self.running:
            # Every iteration is done; what is left is evaluation, which the iteration rate does not measure.
            return ", evaluating the last runs"
        return f", ETA {_duration(eta)}"

    def update(self, force: bool = False) -> None:
        left = self.total - self.done - len(self.failed) - len(self.running)
        eta = self.eta()
        line = (
            f"[sweep] {self.done}/{self.total} done, {len(self.running)} running, {left} left"
            + (f", {len(self.failed)} failed" if self.failed else "")
            + (f" ({self.skipped} finished before)" if self.skipped else "")
            + f", elapsed {_duration(time.perf_counter() - self.start)}"
            + self._eta_text(eta)
        )
        core = line.split(", elapsed")[0]
        if force or core != self._last_line:
            print(line, file=self.stream, flush=True)
            self._last_line = core


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"


def _run_local(
    runs: list[SweepRun], output: pathlib.Path, workers: int, threads: int, progress: Progress, print_every: float = 30.0
) -> dict[str, dict[str, Any]]:
    """Run with at most ``workers`` processes (one per run, so a crashed process fails only its run)."""
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        # Import the package once in the fork server, not once per run (torch._dynamo: torch's optimisers load
        # it on first use, seconds per process).
        context.set_forkserver_preload(["sb3_meta.experiments.runner", "torch._dynamo"])
    # Result files of this sweep alone: another sweep on the same folder starts the same runs and must neither
    # delete nor overwrite them.
    results_dir = output / ".sweep" / f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
    results_dir.mkdir(parents=True, exist_ok=True)
    pending = list(runs)
    slots = core_slots(sorted(os.sched_getaffinity(0)), workers, threads) if hasattr(os, "sched_getaffinity") else None
    free_slots = list(range(workers))
    active: dict[str, tuple[Any, pathlib.Path, Any, int]] = {}
    results: dict[str, dict[str, Any]] = {}
    last_print = time.monotonic()
    try:
        while pending or active:
            while pending and len(active) < workers:
                run = pending.pop(0)
                result_path = results_dir / (run.label.replace("/", "__") + ".json")
                result_path.unlink(missing_ok=True)
                parent_alive, alive_writer = context.Pipe(duplex=False)
                slot = free_slots.pop(0)
                process = context.Process(  # type: ignore[attr-defined]
                    target=_pool_worker,
                    args=(
                        run.config.to_dict(),
                        str(output / run.relative_dir),
                        threads,
                        str(result_path),
                        parent_alive,
                        slots[slot] if slots else None,
                    ),
                    name=f"sweep-{run.label}",
                )
                process.start()
                parent_alive.close()
                active[run.label] = (process, result_path, alive_writer, slot)
                progress.running.add(run.label)
                progress.update()
            time.sleep(0.05)
            for label, (process, result_path, alive_writer, slot) in list(active.items()):
                if process.is_alive():
                    continue
                process.join()
                alive_writer.close()
                free_slots.append(slot)
                if result_path.exists():
                    result = json.loads(result_path.read_text())
                else:
                    result = {"status": "failed", "error": f"the run's process died (exit code {process.exitcode})"}
                results[label] = result
                del active[label]
                progress.running.discard(label)
                if result["status"] == "failed":
                    progress.failed.append(label)
                else:
                    progress.done += 1
                progress.update()
            if time.monotonic() - last_print > print_every:
                progress.update(force=True)
                last_print = time.monotonic()
    except BaseException:
        shutil.rmtree(results_dir, ignore_errors=True)
        # Ctrl-C (or an error here): stop the runs now, since multiprocessing would wait for them at exit; each
        # resumes from its last checkpoint when the sweep is started again.
        for process, _, _, _ in active.values():
            process.terminate()
        for process, _, alive_writer, _ in active.values():
            process.join(timeout=_STOP_TIMEOUT_S)
            if process.is_alive():
                process.kill()
                process.join()
            alive_writer.close()
        raise
    shutil.rmtree(results_dir, ignore_errors=True)
    return results


@dataclass
class SweepOutcome:
    """
    What a sweep did.

    :param output: its folder
    :param results: per run label, ``{"status": "finished" | "skipped" | "elsewhere" | "failed", ...}``
    :param seconds: wall time
    :param report: the report's files (empty when no report was made)
    """

    output: pathlib.Path
    results: dict[str, dict[str, Any]]
    seconds: float
    report: dict[str, pathlib.Path] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [label for label, result in self.results.items() if result["status"] == "failed"]

    @property
    def trained(self) -> list[str]:
        return [label for label, result in self.results.items() if result["status"] == "finished"]

    @property
    def elsewhere(self) -> list[str]:
        """The runs another sweep on the same folder finished or is training."""
        return [label for label, result in self.results.items() if result["status"] == ELSEWHERE]


def run_sweep(
    sweep: SweepConfig,
    output: str | pathlib.Path | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
    report: bool = True,
    stream: TextIO | None = None,
) -> SweepOutcome:
    """
    Run every unfinished run of the grid (finished ones are skipped, started ones resumed), then write the report.

    :param sweep: the experiment
    :param output: the sweep folder (default ``runs/sweeps/<name>``)
    :param workers: runs side by side (default: cores // cpus_per_run); each gets cores // workers torch threads
    :param ray_address: run each run as a Ray Tune trial: ``"local"`` (a Ray instance on this machine),
        ``"auto"`` (the cluster this machine belongs to) or an address (``host:port``, ``ray://...``)
    :param report: write the report (:func:`sb3_meta.experiments.report.write_report`) at the end
    :param stream: where progress lines go (default stdout)
    :return: what happened to each run; the report is written even when some runs failed
    """
    stream = stream or sys.stdout
    output = pathlib.Path(output) if output is not None else default_output(sweep)
    output = output.resolve()
    output.mkdir(parents=True, exist_ok=True)
    cores = available_cores()
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}.")
    workers = workers or max(cores // sweep.cpus_per_run, 1)
    todo = [run for run in sweep.runs if run_state(output / run.relative_dir) != "finished"]
    start = time.perf_counter()
    results: dict[str, dict[str, Any]] = {
        run.label: {"status": "skipped", "seconds": 0.0} for run in sweep.runs if run not in todo
    }
    threads = max(cores // workers, 1)
    cores_used = min(workers, len(todo)) * threads if ray_address is None else len(todo) * sweep.cpus_per_run
    progress = Progress(sweep, todo, output, max(cores_used, 1), stream)
    print(
        f"[sweep] {sweep.name}: {len(sweep.runs)} runs, {len(todo)} to do, in {output}"
        + ("" if ray_address else f" ({workers} worker{'s' if workers > 1 else ''} x {threads} torch threads)"),
        file=stream,
        flush=True,
    )
    if todo:
        progress.update(force=True)
        if ray_address is not None:
            from sb3_meta.experiments.ray_backend import run_with_ray

            results.update(run_with_ray(sweep, todo, output, ray_address, progress, workers=workers))
        else:
            results.update(_run_local(todo, output, min(workers, len(todo)), threads, progress))
    seconds = time.perf_counter() - start
    outcome = SweepOutcome(output, results, seconds)
    _write_status(sweep, outcome)
    for label in outcome.failed:
        error_file = output / label / ERROR_FILE
        print(f"[sweep] FAILED {label}: {results[label].get('error', '')} (traceback: {error_file})", file=stream)
    for label in outcome.elsewhere:
        print(f"[sweep] {label}: {results[label].get('reason', 'done by another sweep')}", file=stream)
    print(
        f"[sweep] {len(outcome.trained)} trained, {len(sweep.runs) - len(todo)} already finished, "
        + (f"{len(outcome.elsewhere)} finished or held by another sweep, " if outcome.elsewhere else "")
        + f"{len(outcome.failed)} failed in {_duration(seconds)}",
        file=stream,
        flush=True,
    )
    if report:
        from sb3_meta.experiments.report import write_report

        outcome.report = write_report(sweep, output, stream=stream)
    return outcome


def _write_status(sweep: SweepConfig, outcome: SweepOutcome) -> None:
    payload = {
        "name": sweep.name,
        "source": sweep.source,
        "seconds": outcome.seconds,
        "runs": {label: outcome.results.get(label, {}) for label in (run.label for run in sweep.runs)},
    }
    (outcome.output / STATUS_FILE).write_text(json.dumps(payload, indent=2))


def describe_sweeps(names: Sequence[str] | None = None, cores: int | None = None) -> list[dict[str, Any]]:
    """
    Size of package experiment configs, read without checking their runs (which would build every env).

    :return: per config: name, runs, iterations, env, estimated hours and their basis, description
    """
    rows = []
    for name in names or list_sweep_configs():
        path = resolve_config(name)
        data = read_config_file(path)
        base = data.get("base", {})
        cpus = int((data.get("resources") or {}).get("cpus_per_run", 1))
        per_env: dict[str, int] = {}  # the grid's runs by env (a distribution may name its own env and seeds)
        for distribution in data.get("distributions", []):
            env = str(distribution.get("env", base.get("env", RunConfig.env)))
            n_runs = len(data.get("samplers", [])) * len(distribution.get("seeds", data.get("seeds", [])))
            per_env[env] = per_env.get(env, 0) + n_runs
        runs = sum(per_env.values())
        iterations = runs * int(base.get("iterations", RunConfig.iterations))
        estimates = [
            estimate_hours(env, n * int(base.get("iterations", RunConfig.iterations)), cpus, cores)
            for env, n in per_env.items()
        ]
        known = [hours for hours, _ in estimates if hours is not None]
        hours = sum(known) if len(known) == len(estimates) else None
        rows.append(
            {
                "name": str(data.get("name", path.stem)),
                "runs": runs,
                "iterations": iterations,
                "env": ", ".join(per_env) or str(base.get("env", RunConfig.env)),
                "hours": hours,
                "basis": "; ".join(dict.fromkeys(basis for _, basis in estimates)),
                "description": str(data.get("description", "")).strip(),
            }
        )
    return rows
