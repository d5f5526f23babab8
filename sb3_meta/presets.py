"""The reference (pytorch-maml-rl) hyperparameters of each task family, as named presets.

``preset_for(env_id)`` gives what to pass to :class:`~sb3_meta.MAML` and ``gym.make``::

    preset = preset_for("sb3_meta/AntVelocity-v0")
    env = gym.make("sb3_meta/AntVelocity-v0", **preset["env_kwargs"])
    model = MAML("MlpPolicy", env, sampler=preset["sampler"], **preset["maml_kwargs"])

Every MuJoCo family: meta-batch 40 tasks, 20 episodes per task, fast-lr 0.1, one inner step, (64, 64) tanh,
horizon 100 (the registered default), and the reference's action scaling ``action_scale=10`` (actions
clipped to [-10, 10] and divided by 10 into the env's range). The direction envs sample the reference's
{-1, +1}. Navigation2D: meta-batch 20, 20 episodes per task. Meta-World (``metaworld-<name>`` for
``sb3_meta/MetaWorld-<name>``): garage's MAML-TRPO on ML1 (``maml_trpo_metaworld_ml1_push.py``): meta-batch 20,
10 episodes per task, fast-lr 0.1, a (256, 256) tanh policy, Meta-World's own actions (no scaling) and its horizon
500.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch as th

from sb3_meta.envs.registration import METAWORLD_ENV_NAMES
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

    def sampler_kwargs_for(self, sampler: str, kwargs: dict[str, Any]) -> dict[str, Any]:
        """
        :param sampler: a sampler name in :func:`sampler_factories`
        :param kwargs: the arguments the user gave it
        :return: ``kwargs`` over this family's defaults for the sampler (:data:`SAMPLER_DEFAULTS`), a fresh copy;
            none are added where ``kwargs`` choose another ``score`` than the defaults', whose units they are in
        """
        defaults = copy.deepcopy(SAMPLER_DEFAULTS.get(sampler, {}).get(self.name, {}))
        if kwargs.get("score", defaults.get("score")) != defaults.get("score"):
            defaults = {}
        return {**defaults, **copy.deepcopy(kwargs)}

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


#: BoundaryADR's thresholds per preset, in post-adaptation returns of the preset's 100-step episodes, fixed from each
#: family's reward terms before any run (not tuned): a boundary shrinks where its tasks do no better than standing
#: still, and grows where they come about halfway to the task's best. With another horizon or score, give your own.
#: No preset for HalfCheetah- and Ant-Direction (the box's centre d = 0, where BoundaryADR starts, rewards no motion,
#: so no return tells an easy direction from a hard one there) nor for the mazes (the returns depend on maze_map and
#: the start cell).
BOUNDARY_ADR_THRESHOLDS: dict[str, dict[str, Any]] = {
    # The navigation-teachers sweep's values: -40 is about a trained policy's in-distribution return on the +-0.5
    # box, -80 about standing still at a goal 0.8 away.
    "navigation-2d": {"threshold_low": -80.0, "threshold_high": -40.0},
    # -|v - v*| a step: -100 is standing still at the centre speed 1 (random policies: -102 in mujoco-standard),
    # -50 a mean speed error of 0.5 (MAML after one inner step: -40.8 there).
    "half-cheetah-velocity": {"threshold_low": -100.0, "threshold_high": -50.0},
    # -|v - v*| + 1 and the survive bonus 0.05 a step: -45 is standing still at the centre speed 1.5, 55 a mean
    # speed error of 0.5.
    "ant-velocity": {"threshold_low": -45.0, "threshold_high": 55.0},
    # d . v and the survive bonus 0.05 a step: 5 is standing still, 55 a mean 0.5 m/s along the heading (MAML on
    # Ant-Direction after one inner step: 109.7 in mujoco-standard).
    "ant-direction-2d": {"threshold_low": 5.0, "threshold_high": 55.0},
    # 4 - ||xy - goal||_1 and the survive bonus 0.05 a step: 105 is a mean L1 distance of 3 (standing still at a goal
    # on the default box's edge), 305 a mean distance of 1.
    "ant-navigation": {"threshold_low": 105.0, "threshold_high": 305.0},
    # The survive bonus 5 a step until the humanoid falls, plus 1.25 d . v: 250 is a fall halfway through, 560 up
    # for the whole episode at about 0.5 m/s along the heading.
    "humanoid-direction": {"threshold_low": 250.0, "threshold_high": 560.0},
}
#: sampler name -> preset name -> defaults of the sampler's arguments for that family (see :meth:`Preset.sampler_kwargs_for`)
SAMPLER_DEFAULTS: dict[str, dict[str, dict[str, Any]]] = {
    "boundary-adr": {name: {**thresholds, "score": "post"} for name, thresholds in BOUNDARY_ADR_THRESHOLDS.items()}
}


def _mujoco(name: str, env_id: str, **extra: Any) -> Preset:
    return Preset(
        name=name, env_id=env_id, maml=copy.deepcopy(REFERENCE_MAML_KWARGS), env_kwargs={"action_scale": 10.0}, **extra
    )


_DIRECTIONS = {"sampler": "choice", "sampler_kwargs": {"tasks": [[-1.0], [1.0]]}}

#: garage's MAML-TRPO settings for Meta-World's ML1 (its example ``maml_trpo_metaworld_ml1_push.py``), in MAML's names;
#: its max-entropy bonus (0.01) has no counterpart in MAML-TRPO here
METAWORLD_MAML_KWARGS: dict[str, Any] = {
    **REFERENCE_MAML_KWARGS,
    "meta_batch_size": 20,
    "fast_batch_size": 10,
    "policy_kwargs": {"net_arch": [256, 256], "activation_fn": "tanh"},
}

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
        *(
            Preset(name=f"metaworld-{name}", env_id=f"sb3_meta/MetaWorld-{name}", maml=copy.deepcopy(METAWORLD_MAML_KWARGS))
            for name in METAWORLD_ENV_NAMES
        ),
    )
}


def find_preset(env_id_or_name: str) -> Preset | None:
    """:return: the preset of an env id (or a preset name), ``None`` if there is none"""
    if env_id_or_name in PRESETS:
        return PRESETS[env_id_or_name]
    return next((preset for preset in PRESETS.values() if preset.env_id == env_id_or_name), None)


def sampler_kwargs_for(env_id: str, sampler: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    :param env_id: the env id (or a preset name)
    :param sampler: a sampler name in :func:`sampler_factories`
    :param kwargs: the arguments the user gave the sampler
    :return: ``kwargs`` over the family preset's defaults for the sampler (:meth:`Preset.sampler_kwargs_for`), or a copy
        of ``kwargs`` for an env without a preset
    """
    preset = find_preset(env_id)
    return copy.deepcopy(kwargs) if preset is None else preset.sampler_kwargs_for(sampler, kwargs)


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
