"""The reference (pytorch-maml-rl) hyperparameters of each task family, as named presets.

``preset_for(env_id)`` gives what to pass to :class:`~sb3_meta.MAML` and ``gym.make``::

    preset = preset_for("sb3_meta/AntVelocity-v0")
    env = gym.make("sb3_meta/AntVelocity-v0", **preset["env_kwargs"])
    model = MAML("MlpPolicy", env, sampler=preset["sampler"], **preset["maml_kwargs"])

Every MuJoCo family: meta-batch 40 tasks, 20 episodes per task, fast-lr 0.1, one inner step, (64, 64) tanh,
horizon 100 (the registered default), and the reference's action scaling ``action_scale=10`` (actions
clipped to [-10, 10] and divided by 10 into the env's range). The direction envs sample the reference's
{-1, +1}. Navigation2D: meta-batch 20, 20 episodes per task.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch as th

from sb3_meta.samplers.alp_gmm import ALPGMM
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.boundary_adr import BoundaryADR
from sb3_meta.samplers.choice import Choice
from sb3_meta.samplers.meta_adr import MetaADR
from sb3_meta.samplers.prioritized import PrioritizedTasks
from sb3_meta.samplers.uniform import Uniform

#: activation names a JSON config may use in policy_kwargs
ACTIVATIONS: dict[str, type[th.nn.Module]] = {"tanh": th.nn.Tanh, "relu": th.nn.ReLU}


def sampler_factories() -> dict[str, Callable[..., TaskSampler]]:
    """:return: the samplers a preset or a run config can name, name -> factory taking their ``sampler_kwargs``"""
    return {
        "uniform": Uniform,
        "meta-adr": MetaADR,
        "meta-adr-adr-defaults": MetaADR.adr_defaults,
        "choice": Choice,
        "alp-gmm": ALPGMM,
        "boundary-adr": BoundaryADR,
        "prioritized": PrioritizedTasks,
    }


def resolve_maml_kwargs(maml_kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    :param maml_kwargs: MAML keyword arguments in their JSON form (``policy_kwargs.activation_fn`` a name)
    :return: a fresh copy with the activation name turned into its class (see :data:`ACTIVATIONS`)
    :raises ValueError: for an activation name not in :data:`ACTIVATIONS`
    """
    kwargs = copy.deepcopy(maml_kwargs)
    policy_kwargs = kwargs.get("policy_kwargs") or {}
    activation = policy_kwargs.get("activation_fn") if isinstance(policy_kwargs, dict) else None
    if isinstance(activation, str):
        if activation not in ACTIVATIONS:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        policy_kwargs["activation_fn"] = ACTIVATIONS[activation]
    return kwargs


#: pytorch-maml-rl's shared MAML-TRPO settings (its configs), in MAML's argument names
REFERENCE_MAML_KWARGS: dict[str, Any] = {
    "meta_batch_size": 40,
    "fast_batch_size": 20,
    "fast_lr": 0.1,
    "n_inner_steps": 1,
    "first_order": False,
    "gamma": 0.99,
    "gae_lambda": 1.0,
    "target_kl": 0.01,
    "cg_max_steps": 10,
    "cg_damping": 1e-5,
    "line_search_shrinking_factor": 0.8,
    "line_search_max_iter": 15,
    "policy_kwargs": {"net_arch": [64, 64], "activation_fn": "tanh"},
}


@dataclass(frozen=True)
class Preset:
    """
    One family's settings, JSON-friendly (:meth:`to_config`); :meth:`maml_kwargs` and :meth:`make_sampler` build
    the objects.

    :param name: short name, e.g. "ant-velocity"
    :param env_id: the gymnasium id it is for
    :param maml: MAML keyword arguments (``policy_kwargs["activation_fn"]`` as a name: "tanh" or "relu")
    :param env_kwargs: ``gym.make`` keyword arguments
    :param sampler: sampler name in :func:`sampler_factories` (``None``: MAML's default, uniform over the task space)
    :param sampler_kwargs: its arguments
    """

    name: str
    env_id: str
    maml: dict[str, Any]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    sampler: str | None = None
    sampler_kwargs: dict[str, Any] = field(default_factory=dict)

    def maml_kwargs(self) -> dict[str, Any]:
        """:return: keyword arguments for :class:`~sb3_meta.MAML` (a fresh copy, activation as a class)"""
        return resolve_maml_kwargs(self.maml)

    def make_sampler(self) -> TaskSampler | None:
        """:return: a new sampler of this preset, or ``None`` for MAML's default"""
        if self.sampler is None:
            return None
        return sampler_factories()[self.sampler](**copy.deepcopy(self.sampler_kwargs))

    def to_config(self) -> dict[str, Any]:
        """:return: the preset as plain JSON-serialisable data (for a run's ``config.json``)"""
        return {
            "name": self.name,
            "env_id": self.env_id,
            "maml_kwargs": copy.deepcopy(self.maml),
            "env_kwargs": copy.deepcopy(self.env_kwargs),
            "sampler": self.sampler,
            "sampler_kwargs": copy.deepcopy(self.sampler_kwargs),
        }


def _mujoco(name: str, env_id: str, **extra: Any) -> Preset:
    return Preset(
        name=name, env_id=env_id, maml=copy.deepcopy(REFERENCE_MAML_KWARGS), env_kwargs={"action_scale": 10.0}, **extra
    )


_DIRECTIONS = {"sampler": "choice", "sampler_kwargs": {"tasks": [[-1.0], [1.0]]}}

#: presets by name
PRESETS: dict[str, Preset] = {
    preset.name: preset
    for preset in (
        Preset(
            name="navigation-2d",
            env_id="sb3_meta/Navigation2D-v0",
            maml={**copy.deepcopy(REFERENCE_MAML_KWARGS), "meta_batch_size": 20},
        ),
        _mujoco("half-cheetah-velocity", "sb3_meta/HalfCheetahVelocity-v0"),
        _mujoco("half-cheetah-direction", "sb3_meta/HalfCheetahDirection-v0", **_DIRECTIONS),
        _mujoco("ant-velocity", "sb3_meta/AntVelocity-v0"),
        _mujoco("ant-direction", "sb3_meta/AntDirection-v0", **_DIRECTIONS),
        _mujoco("ant-direction-2d", "sb3_meta/AntDirection2D-v0"),
        _mujoco("ant-navigation", "sb3_meta/AntNavigation-v0"),
        _mujoco("humanoid-direction", "sb3_meta/HumanoidDirection-v0"),
        # No reference exists for the mazes: the MuJoCo settings, without action scaling (the maze agents are
        # meant to move at full range within 100 steps).
        Preset(name="point-maze", env_id="sb3_meta/PointMaze-v0", maml=copy.deepcopy(REFERENCE_MAML_KWARGS)),
        Preset(name="ant-maze", env_id="sb3_meta/AntMaze-v0", maml=copy.deepcopy(REFERENCE_MAML_KWARGS)),
    )
}


def find_preset(env_id_or_name: str) -> Preset | None:
    """:return: the preset of an env id (or a preset name), ``None`` if there is none"""
    if env_id_or_name in PRESETS:
        return PRESETS[env_id_or_name]
    return next((preset for preset in PRESETS.values() if preset.env_id == env_id_or_name), None)


def preset_for(env_id: str) -> dict[str, Any]:
    """
    :param env_id: a registered sb3-meta env id (or a preset name)
    :return: ``{"name", "maml_kwargs", "env_kwargs", "sampler", "config"}``: MAML keyword arguments, ``gym.make``
        keyword arguments, a new sampler (``None``: uniform over the env's task space) and the JSON form
    :raises ValueError: if no preset exists for ``env_id``
    """
    preset = find_preset(env_id)
    if preset is None:
        known = ", ".join(sorted(p.env_id for p in PRESETS.values()))
        raise ValueError(f"No preset for {env_id!r}; presets exist for {known}.")
    return {
        "name": preset.name,
        "maml_kwargs": preset.maml_kwargs(),
        "env_kwargs": copy.deepcopy(preset.env_kwargs),
        "sampler": preset.make_sampler(),
        "config": preset.to_config(),
    }
