"""What a meta-algorithm's callbacks find in ``self.locals``: the documented keys, defined once.

SB3 hands callbacks the algorithm's local variables; a meta-algorithm hands them these keys only (the tables of
``docs/callbacks.md`` list them with what they hold). :class:`StepLocals` at every vectorised step
(``on_step``), :class:`RolloutEndLocals` at ``on_rollout_end``, both with the meta-iteration's
:class:`IterationLocals`; ``total_timesteps`` at ``on_training_start`` and at every step.
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np


class IterationLocals(TypedDict):
    """The meta-iteration's keys, in every callback event of it."""

    #: the meta-iteration's tasks, ``[meta_batch_size, *task_shape]``
    tasks: np.ndarray
    #: each sub-env's task, ``[meta_batch_size * fast_batch_size, *task_shape]``
    env_tasks: np.ndarray
    #: 0-based, over the model's whole training
    meta_iteration: int


class StepLocals(IterationLocals):
    """The keys of every vectorised step (``on_step``), SB3's own names first."""

    new_obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    infos: list[dict[str, Any]]
    #: the real transitions of this step, which ``num_timesteps`` counts
    n_transitions: int
    #: ``"pre_adaptation"`` or ``"post_adaptation"``
    phase: str
    #: the inner step the pre-adaptation episodes are collected for (0-based; ``None`` after adaptation)
    inner_step: int | None
    #: ``learn``'s target, as SB3's progress bar reads it
    total_timesteps: int


class RolloutEndLocals(IterationLocals):
    """The keys of ``on_rollout_end``: the iteration's episodes and adaptation."""

    #: the episodes the meta-policy collected (the first inner step's)
    pre_episodes: Any
    #: the episodes the adapted policies collected
    post_episodes: Any
    #: their advantages ``[n_tasks, n_episodes, horizon]``
    post_advantages: Any
    #: the inner steps (episodes, advantages, starting parameters)
    inner_steps: list[Any]
    #: the task-batched adapted parameters
    adapted_params: dict[str, Any]


#: the keys of every step (``on_step``)
STEP_KEYS = frozenset(StepLocals.__annotations__) | frozenset(IterationLocals.__annotations__)
#: the keys of ``on_rollout_end``
ROLLOUT_END_KEYS = frozenset(RolloutEndLocals.__annotations__) | frozenset(IterationLocals.__annotations__)
