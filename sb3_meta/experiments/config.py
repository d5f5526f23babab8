"""A run is a config: env, sampler, MAML settings, seed, iterations and evaluation protocol, read from YAML/JSON.

Every check happens when the config is read, before anything runs or is written, and every error names the file
and the key, e.g. ``run.yaml: sampler_kwargs: unknown key 'n_particle' for sampler 'meta-adr' (known: ...)``.
"""

from __future__ import annotations

import copy
import inspect
import json
import pathlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_meta.common.results import task_grid
from sb3_meta.envs.task_space import get_task_env, unknown_env_message
from sb3_meta.maml.maml import MAML
from sb3_meta.maml.meta_algorithm import MetaAlgorithm
from sb3_meta.presets import find_preset, resolve_maml_kwargs, sampler_factories, sampler_kwargs_for
from sb3_meta.reptile.reptile import Reptile
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.utils.checks import is_integer
from sb3_meta.utils.deprecation import RenamedAttribute, rename_keys, renamed_kwargs

#: MAML arguments a run config may set (the others are the run's own keys or execution settings)
_NOT_MAML_KWARGS = {
    "self",
    "policy",
    "env",
    "sampler",
    "seed",
    "device",
    "threads",
    "verbose",
    "tensorboard_log",
    "_init_setup_model",
}
MAML_KWARGS = [name for name in inspect.signature(MAML.__init__).parameters if name not in _NOT_MAML_KWARGS]
#: the meta-learners a run config can name (``algorithm``)
ALGORITHMS: dict[str, type[MetaAlgorithm]] = {"maml": MAML, "reptile": Reptile}
#: renamed keys of a run config, by section: old name -> new name (the old names work for one release)
RENAMED_KEYS: dict[str, dict[str, str]] = {
    "maml_kwargs": {"num_inner_steps": "n_inner_steps"},
    "evaluation": {"num_steps": "n_steps"},
}


def _apply_preset(values: dict[str, Any], given: dict[str, Any]) -> None:
    """Fill what the config does not set from the env family's preset (the reference hyperparameters)."""
    preset = find_preset(values["env"])
    if preset is None:
        return
    values["maml_kwargs"] = {**copy.deepcopy(preset.maml), **values["maml_kwargs"]}
    values["env_kwargs"] = {**copy.deepcopy(preset.env_kwargs), **values["env_kwargs"]}
    if "sampler" not in given and preset.sampler is not None:
        values["sampler"] = preset.sampler
        values["sampler_kwargs"] = {**copy.deepcopy(preset.sampler_kwargs), **values["sampler_kwargs"]}
    elif "sampler" in given and isinstance(values["sampler"], str):
        merged = sampler_kwargs_for(values["env"], values["sampler"], values["sampler_kwargs"])
        # The family's defaults fill what a config leaves out (BoundaryADR's thresholds); a config that gives them
        # keeps its own settings, and the config.json of its runs, unchanged.
        if set(merged) - set(values["sampler_kwargs"]) - {"score"}:
            values["sampler_kwargs"] = merged


class ConfigError(ValueError):
    """
    A run or sweep config that cannot run; the message names the file and the key.

    :param source: the file (or other origin) of the config
    :param key: the offending key
    :param message: what is wrong and how to fix it
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")
        self.source, self.key, self.message = source, key, message


def _expect(source: str, key: str, value: Any, kind: type | tuple[type, ...], what: str) -> Any:
    if isinstance(value, bool) and kind in (int, float, (int, float)):
        raise ConfigError(source, key, f"expected {what}, got {value!r}")
    if not isinstance(value, kind):
        raise ConfigError(source, key, f"expected {what}, got {value!r} ({type(value).__name__})")
    return value


def expect_count(source: str, key: str, value: Any, least: int = 1) -> int:
    """
    The config-file form of :func:`~sb3_meta.utils.checks.check_count`, for every count a config file gives.

    :param source: the file (or other origin) of the config
    :param key: the key the value was given as
    :param value: the value to check
    :param least: the smallest allowed value
    :return: ``value`` as an ``int``
    :raises ConfigError: unless ``value`` is an integer ``>= least`` (``bool`` and ``2.0`` are not)
    """
    if not is_integer(value) or value < least:
        raise ConfigError(source, key, f"expected an integer >= {least}, got {value!r}")
    return int(value)


@dataclass
class EvaluationConfig:
    """
    How the final policy is evaluated: ``n_episodes`` episodes per task before adaptation, ``n_steps`` inner steps,
    ``n_episodes`` fresh episodes after, on a grid ``{low, low + step, ..., high}`` per task dimension or on ``tasks``.

    :param low: grid lower corner (scalar or per dimension)
    :param high: grid upper corner
    :param step: grid spacing
    :param tasks: explicit tasks ``[[...], ...]`` instead of a grid
    :param n_episodes: episodes per task and phase
    :param n_steps: inner steps
    :param seed: seed of the evaluation
    """

    low: float | list[float] | None = None
    high: float | list[float] | None = None
    step: float | list[float] | None = None
    tasks: list[list[float]] | None = None
    n_episodes: int = 20
    n_steps: int = 1
    seed: int = 0

    #: deprecated alias of ``n_steps``
    num_steps = RenamedAttribute[int]("n_steps")

    def task_array(self, task_dim: int) -> np.ndarray:
        """:return: ``[n, task_dim]`` evaluation tasks."""
        if self.tasks is not None:
            return np.asarray(self.tasks, dtype=np.float64).reshape(len(self.tasks), -1)
        return task_grid(self.low, self.high, self.step, dim=task_dim)  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, data: Any, source: str, task_dim: int, key: str = "evaluation") -> EvaluationConfig:
        _expect(source, key, data, dict, "a mapping with grid (low, high, step) or tasks, n_episodes, n_steps, seed")
        data = rename_old_keys({"evaluation": data}, source)["evaluation"]
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(source, f"{key}.{unknown[0]}", f"unknown key (known: {', '.join(sorted(known))})")
        config = cls(**data)
        _expect(source, f"{key}.seed", config.seed, int, "an integer")
        counts = {"n_episodes": 1, "n_steps": 0, **({"every": 1} if "every" in known else {})}
        for name, least in counts.items():
            expect_count(source, f"{key}.{name}", getattr(config, name), least)
        grid = [v is not None for v in (config.low, config.high, config.step)]
        if config.tasks is not None and any(grid):
            raise ConfigError(source, key, "give either a grid (low, high and step) or tasks, not both")
        if config.tasks is None and not all(grid):
            raise ConfigError(source, key, "give a grid (all of low, high and step) or a list of tasks")
        try:
            tasks = config.task_array(task_dim)
        except (ValueError, TypeError) as error:
            raise ConfigError(source, key, f"bad evaluation tasks: {error}") from None
        if not np.all(np.isfinite(tasks)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(tasks), axis=1))[0])
            raise ConfigError(source, f"{key}.tasks", f"task {bad} {tasks[bad].tolist()} is not finite (NaN or inf)")
        if tasks.size == 0 or tasks.shape[1] != task_dim:
            raise ConfigError(
                source, key, f"the evaluation grid is empty or not {task_dim}-dimensional (got shape {tasks.shape})"
            )
        return config


# The dataclass's own __init__, taking the old keyword too (a decorator above @dataclass would see no __init__).
EvaluationConfig.__init__ = renamed_kwargs(num_steps="n_steps")(EvaluationConfig.__init__)  # type: ignore[method-assign]


@dataclass
class LearningCurvesConfig(EvaluationConfig):
    """
    Evaluation during training, for per-task learning curves: the protocol of :class:`EvaluationConfig`, run on
    the policy after every ``every`` meta-iterations (iteration 0, the untrained policy, included), written to the
    run folder's ``learning_curves.csv``.

    :param every: meta-iterations between evaluations
    """

    every: int = 10


def rename_old_keys(data: Any, source: str, prefix: str = "", warn: bool = True) -> Any:
    """
    Give the renamed keys of a run config (:data:`RENAMED_KEYS`) their new names.

    :param data: a run config mapping (anything else is returned as it is, for the checks to reject)
    :param source: the file, for the messages
    :param prefix: where the run config sits in the file (e.g. ``"base."`` in an experiment config)
    :param warn: warn once per old key (``False`` for a run folder's ``config.json``, which the package wrote)
    :return: a shallow copy of ``data`` with the sections that hold old keys renamed
    :raises ConfigError: if a section has both an old key and its new name
    """
    if not isinstance(data, dict):
        return data
    out = dict(data)
    for section, renames in RENAMED_KEYS.items():
        values = out.get(section)
        if not isinstance(values, dict):
            continue
        for old, new in renames.items():
            if old in values and new in values:
                raise ConfigError(source, f"{prefix}{section}", f"give {new!r} only ({old!r} is its old name)")
        # stacklevel: a config has no line of Python to point to; this names the file and key instead.
        out[section] = rename_keys(values, renames, f"{source}: {prefix}{section}", warn=warn)
    return out


@dataclass
class RunConfig:
    """
    One training run, fully described: its outputs all land in one folder (see
    :func:`sb3_meta.experiments.runner.train_run`).

    :param env: task env id (registered, or ``module:EnvId``)
    :param env_kwargs: env constructor kwargs (e.g. ``task_low``/``task_high``, the training box)
    :param sampler: sampler name (see :func:`sb3_meta.presets.sampler_factories`)
    :param sampler_kwargs: sampler constructor kwargs
    :param maml_kwargs: MAML constructor kwargs; the env family's preset fills what is not given
    :param algorithm: the meta-learner, ``"maml"`` or ``"reptile"``
    :param reptile_kwargs: Reptile's constructor kwargs (with ``algorithm: reptile``; the inner algorithm by name,
        e.g. ``{inner_algorithm: ppo, inner_kwargs: {n_steps: 200}, n_inner_updates: 2}``)
    :param seed: seed of the run
    :param iterations: meta-iterations to train
    :param evaluation: evaluation of the final policy (``None``: none)
    :param checkpoint_freq: meta-iterations between checkpoints (exact resume points)
    :param name: label of the run (defaults to the env name)
    :param learning_curves: evaluation during training, every ``learning_curves.every`` meta-iterations
        (``None``: none)
    """

    env: str = "sb3_meta/Navigation2D-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    sampler: str = "uniform"
    sampler_kwargs: dict[str, Any] = field(default_factory=dict)
    maml_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    iterations: int = 100
    evaluation: EvaluationConfig | None = None
    checkpoint_freq: int = 10
    name: str | None = None
    learning_curves: LearningCurvesConfig | None = None
    algorithm: str = "maml"
    reptile_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def algorithm_class(self) -> type[MetaAlgorithm]:
        """:return: the run's meta-learner class (what ``load`` of its checkpoints needs)"""
        return ALGORITHMS[self.algorithm]

    def make_env(self) -> gym.Env:
        """:return: a new instance of the run's task env."""
        return gym.make(self.env, **self.env_kwargs)

    def make_sampler(self) -> TaskSampler:
        """:return: a new, untrained instance of the run's sampler."""
        return sampler_factories()[self.sampler](**copy.deepcopy(self.sampler_kwargs))

    def make_model(
        self, device: str = "cpu", tensorboard_log: str | None = None, n_workers: int | None = None
    ) -> MetaAlgorithm:
        """
        :param n_workers: collection worker processes when the config does not set them (results do not depend on it)
        :return: a new model of this run (MAML or Reptile)
        """
        common = {"sampler": self.make_sampler(), "seed": self.seed, "device": device, "tensorboard_log": tensorboard_log}
        if self.algorithm == "reptile":
            kwargs = {"n_workers": n_workers, **resolve_maml_kwargs(self.reptile_kwargs)}
            return Reptile("MlpPolicy", self.make_env(), **common, **kwargs)
        kwargs = {"n_workers": n_workers, **resolve_maml_kwargs(self.maml_kwargs)}
        if find_preset(self.env) is not None:
            # The preset's settings are in this config already (config.json records them); the same line as Python's.
            return MAML.from_preset(self.env, env_kwargs=self.env_kwargs, **common, **kwargs)
        return MAML("MlpPolicy", self.make_env(), **common, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """:return: the config as plain JSON types (what ``config.json`` holds)."""
        data = {
            "env": self.env,
            "env_kwargs": self.env_kwargs,
            "sampler": self.sampler,
            "sampler_kwargs": self.sampler_kwargs,
            "maml_kwargs": self.maml_kwargs,
            "seed": self.seed,
            "iterations": self.iterations,
            "evaluation": None if self.evaluation is None else dict(self.evaluation.__dict__),
            "checkpoint_freq": self.checkpoint_freq,
            "name": self.name,
            "learning_curves": None if self.learning_curves is None else dict(self.learning_curves.__dict__),
        }
        if self.algorithm != "maml":  # a MAML run's config.json stays as it was before Reptile existed
            data.update(algorithm=self.algorithm, reptile_kwargs=self.reptile_kwargs)
        return json.loads(json.dumps(data))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<config>") -> RunConfig:
        """
        Read and check a run config.

        :param data: the mapping (from YAML/JSON)
        :param source: where it came from, for error messages (a file name)
        :raises ConfigError: naming ``source`` and the key, for anything that cannot run
        """
        _expect(source, "<top level>", data, dict, "a mapping of run settings")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(source, unknown[0], f"unknown key (known: {', '.join(sorted(known))})")
        data = rename_old_keys(data, source)
        values = {**cls().__dict__, **copy.deepcopy(data)}
        _expect(source, "env", values["env"], str, "an env id string")
        _expect(source, "algorithm", values["algorithm"], str, f"an algorithm name ({', '.join(ALGORITHMS)})")
        if values["algorithm"] not in ALGORITHMS:
            raise ConfigError(
                source, "algorithm", f"unknown algorithm {values['algorithm']!r} (known: {', '.join(ALGORITHMS)})"
            )
        for key in ("env_kwargs", "sampler_kwargs", "maml_kwargs", "reptile_kwargs"):
            if values[key] is None:
                values[key] = {}
            _expect(source, key, values[key], dict, "a mapping")
        _expect(source, "seed", values["seed"], int, "an integer")
        if not 0 <= values["seed"] < 2**32:
            raise ConfigError(source, "seed", f"must lie in [0, 2**32 - 1], got {values['seed']}")
        for key in ("iterations", "checkpoint_freq"):
            expect_count(source, key, values[key])
        if values["name"] is not None:
            _expect(source, "name", values["name"], str, "a string")
        _apply_preset(values, data)
        env = make_checked_env(source, values["env"], values["env_kwargs"])
        task_dim = int(np.prod(get_task_env(env).task_space.shape))
        _check_sampler(source, values["sampler"], values["sampler_kwargs"], env)
        if values["algorithm"] == "reptile":
            if data.get("maml_kwargs"):
                raise ConfigError(source, "maml_kwargs", "are MAML's arguments: a Reptile run takes reptile_kwargs")
            values["maml_kwargs"] = {}  # the preset's MAML settings do not apply
            _check_reptile_kwargs(source, values["reptile_kwargs"], env)
        else:
            if data.get("reptile_kwargs"):
                raise ConfigError(source, "reptile_kwargs", "are Reptile's arguments: set algorithm: reptile, or drop them")
            _check_maml_kwargs(source, values["maml_kwargs"], env)
        env.close()
        if values["evaluation"] is not None and not isinstance(values["evaluation"], EvaluationConfig):
            values["evaluation"] = EvaluationConfig.from_dict(values["evaluation"], source, task_dim)
        curves = values["learning_curves"]
        if curves is not None and not isinstance(curves, LearningCurvesConfig):
            values["learning_curves"] = LearningCurvesConfig.from_dict(curves, source, task_dim, key="learning_curves")
        return cls(**values)


def make_checked_env(source: str, env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """:return: the task env ``gym.make(env_id, **env_kwargs)``; :raises ConfigError: naming ``source`` and the key at fault"""
    if ":" not in env_id and env_id not in gym.registry:
        raise ConfigError(source, "env", unknown_env_message(env_id))
    try:
        env = gym.make(env_id, **env_kwargs)
    except TypeError as error:
        raise ConfigError(source, "env_kwargs", f"{env_id} does not take these kwargs: {error}") from None
    except ValueError as error:
        raise ConfigError(source, "env_kwargs", str(error)) from None
    except (gym.error.Error, ModuleNotFoundError, ImportError) as error:
        raise ConfigError(source, "env", f"cannot make {env_id!r}: {error}") from None
    try:
        get_task_env(env)
    except ValueError:
        raise ConfigError(
            source, "env", f"{env_id!r} is not a task env (it needs task_space, set_task and get_task)"
        ) from None
    return env


def _unknown_kwargs(factory: Callable[..., Any], kwargs: dict[str, Any]) -> tuple[list[str], list[str]]:
    parameters = inspect.signature(factory).parameters
    owner = getattr(factory, "__self__", None)  # a classmethod preset such as MetaADR.adr_defaults(**overrides)
    if isinstance(owner, type) and any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        parameters = inspect.signature(owner).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return [], sorted(parameters)
    known = sorted(name for name in parameters if name != "self")
    return sorted(set(kwargs) - set(known)), known


def _check_sampler(source: str, name: str, kwargs: dict[str, Any], env: gym.Env) -> None:
    factories = sampler_factories()
    _expect(source, "sampler", name, str, f"a sampler name ({', '.join(factories)})")
    if name not in factories:
        raise ConfigError(source, "sampler", f"unknown sampler {name!r} (known: {', '.join(factories)})")
    unknown, known = _unknown_kwargs(factories[name], kwargs)
    if unknown:
        raise ConfigError(
            source, "sampler_kwargs", f"unknown key {unknown[0]!r} for sampler {name!r} (known: {', '.join(known)})"
        )
    try:
        sampler = factories[name](**copy.deepcopy(kwargs))
        sampler.bind(get_task_env(env).task_space)
    except (TypeError, ValueError) as error:
        raise ConfigError(source, "sampler_kwargs", str(error)) from None


def _check_maml_kwargs(source: str, kwargs: dict[str, Any], env: gym.Env) -> None:
    unknown = sorted(set(kwargs) - set(MAML_KWARGS))
    if unknown:
        raise ConfigError(source, "maml_kwargs", f"unknown key {unknown[0]!r} (known: {', '.join(MAML_KWARGS)})")
    try:
        MAML("MlpPolicy", env, _init_setup_model=False, **resolve_maml_kwargs(kwargs)).env.close()  # type: ignore[union-attr]
    except (TypeError, ValueError) as error:
        raise ConfigError(source, "maml_kwargs", str(error)) from None


def _check_reptile_kwargs(source: str, kwargs: dict[str, Any], env: gym.Env) -> None:
    known = [name for name in inspect.signature(Reptile.__init__).parameters if name not in _NOT_MAML_KWARGS]
    unknown = sorted(set(kwargs) - set(known))
    if unknown:
        raise ConfigError(source, "reptile_kwargs", f"unknown key {unknown[0]!r} (known: {', '.join(known)})")
    try:
        Reptile("MlpPolicy", env, _init_setup_model=False, **resolve_maml_kwargs(kwargs))
    except (TypeError, ValueError) as error:
        raise ConfigError(source, "reptile_kwargs", str(error)) from None


def load_run_config(path: str | pathlib.Path) -> RunConfig:
    """
    Read a run config from a ``.yaml``/``.yml`` or ``.json`` file.

    :raises ConfigError: for a missing or unreadable file or a config that cannot run (naming the file and key)
    """
    return RunConfig.from_dict(read_config_file(path), source=str(path))


def read_config_file(path: str | pathlib.Path) -> Any:
    """:return: the parsed content of a YAML or JSON config file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(str(path), "", "no such config file")
    text = path.read_text()
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            return yaml.safe_load(text)
        return json.loads(text)
    except Exception as error:
        kind = "YAML" if path.suffix in (".yaml", ".yml") else "JSON"
        raise ConfigError(str(path), "", f"not valid {kind}: {error}") from None
