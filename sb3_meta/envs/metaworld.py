"""Meta-World's ML1 environments as sb3-meta task families (``sb3_meta/MetaWorld-<name>``), on mujoco 4.

Install: metaworld 3.1.1 pins ``mujoco==3.3.0``, which no extra can override, so it is installed without its
dependencies beside sb3-meta's mujoco (:data:`MISSING_METAWORLD` gives the command). Importing this module imports
metaworld and applies the one fix it needs on mujoco 4 (:func:`apply_mujoco4_fix`); ``import sb3_meta`` does neither,
as the families are registered by name.

The task is the env's continuous task vector, Meta-World's ``rand_vec``, in Meta-World's own box
(``_random_reset_space``): e.g. reach-v3's object xyz and goal xyz, 6 values, the object's z of zero width. Every
sampler of the package draws from that box. The goal is hidden from the observation as in ML1.

**Tasks Meta-World's reset rejects.** 21 of the 50 envs redraw, at reset, a task vector whose object and goal (its
first and second xyz triple) are closer in x-y than a threshold (0.1 to 0.25 m): 5% of reach-v3's and push-v3's box,
about 60% of box-close-v3's, coffee-pull-v3's, coffee-push-v3's and disassemble-v3's. A set task is never redrawn at
random here (a sampler would be credited with another task's returns): it is moved to the nearest task the reset
accepts, the two points pushed apart in x-y along their difference in 1 mm steps (zero-width coordinates stay), which
may leave the box by a few centimetres. ``info["task"]`` holds the task played; :meth:`MetaWorldTaskEnv.get_task` the
task set. Tasks outside the box are played as given, as in every family; Meta-World's physics makes some meaningless:
the hand's mocap target is clipped to the env's hand box, so a goal beyond it cannot be reached, and an object placed
off the table (x-y) or away from its resting height (z, a zero-width dimension in most boxes) falls or sinks at reset.

**The ML1 protocol.** :func:`ml1_tasks` gives Meta-World's own 50 train and 50 test tasks of an environment
(``metaworld.ML1(name, seed)``), decoded to task vectors: train with ``Choice(tasks=ml1_tasks(name, "train"))`` and
evaluate with ``evaluate_adaptation(model, env, ml1_tasks(name, "test"))``. Meta-World's papers report the
post-adaptation success rate: the share of episodes with ``info["success"]`` at some step, over the test tasks.

**ML10** (:func:`ml10_tasks`): its 10 train and 5 test environment classes share the 39-value observation and the
4-value action, but not a task box: reach-v3's vector is 6 values, door-open-v3's 3, and each class has its own box.
That does not fit the one-task-space design, where a model's sampler draws from one ``Box`` and every sub-env plays
a task of it. Training on ML10 would take a family whose task is a class index plus a task vector in that class's unit
box (7 values, the index rounded at reset), whose sub-envs rebuild their Meta-World env when the index changes (about
20 ms); the curriculum samplers would then treat the index as a distance, which it is not. Evaluating an ML1-trained
model on one of ML10's test classes works where the task shapes agree (``evaluate_adaptation`` checks them).
"""

from __future__ import annotations

import difflib
import functools
import importlib.metadata
import pickle
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled

from sb3_meta.envs.registration import METAWORLD_ENV_NAMES, METAWORLD_HORIZON, METAWORLD_INSTALL, METAWORLD_VERSION

#: what to do where metaworld is missing
MISSING_METAWORLD = (
    f"The Meta-World task envs need metaworld {METAWORLD_VERSION} without its mujoco pin: "
    f'pip install "sb3-meta[mujoco]" && {METAWORLD_INSTALL}'
)

try:
    import metaworld
    import mujoco
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS
    from metaworld.sawyer_xyz_env import SawyerMocapBase, SawyerXYZEnv
except ImportError as error:
    raise DependencyNotInstalled(f"{MISSING_METAWORLD} ({error}).") from error


from sb3_meta.envs.mujoco.base import ActionScaling  # noqa: E402
from sb3_meta.envs.task_space import TaskEnv, make_task_space  # noqa: E402
from sb3_meta.utils.checks import check_bool, check_choice, check_count  # noqa: E402

#: the values Meta-World writes into each mocap weld (anchor 3, relative pose 7, torque scale 1: mujoco 3.3's row)
_WELD_DATA = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])
#: how far each step of :meth:`MetaWorldTaskEnv._pushed` moves a rejected task's object and goal apart (m)
PUSH_STEP = 1e-3
#: the most steps before a task is refused: 1 m, beyond every threshold (0.25 m at most) from anywhere in the box
MAX_PUSHES = 1000
#: the task vector's object and goal x-y, which the rejecting resets compare
_OBJECT_XY, _GOAL_XY = slice(0, 2), slice(3, 5)
ML1_SPLITS = ("train", "test")


def _reset_mocap_welds(self: SawyerMocapBase) -> None:
    """Meta-World 3.1.1's ``SawyerMocapBase.reset_mocap_welds``, writing its 11 values into the first 11 columns of
    each weld row: mujoco 4's rows are 12 wide (the 12th is new and compiles to 0), and Meta-World assigns 11 values to
    the whole row, which numpy refuses."""
    if self.model.nmocap > 0 and self.model.eq_data is not None:
        for i in range(self.model.eq_data.shape[0]):
            if self.model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
                self.model.eq_data[i, : len(_WELD_DATA)] = _WELD_DATA


def installed_version() -> str | None:
    """:return: the installed metaworld's version, ``None`` where its package metadata is missing"""
    try:
        return importlib.metadata.version("metaworld")
    except importlib.metadata.PackageNotFoundError:
        return None


def apply_mujoco4_fix() -> None:
    """Replace ``SawyerMocapBase.reset_mocap_welds`` by :func:`_reset_mocap_welds` (idempotent), warning in one line
    where metaworld is not the version the fix was checked on."""
    version = installed_version()
    if version != METAWORLD_VERSION:
        warnings.warn(
            f"metaworld {version or '(version unknown)'} is installed; sb3-meta's mujoco-4 fix was checked on "
            f"{METAWORLD_VERSION}: {METAWORLD_INSTALL}, or check the fix with "
            "`pytest tests/test_metaworld.py`.",
            UserWarning,
            stacklevel=2,
        )
    SawyerMocapBase.reset_mocap_welds = _reset_mocap_welds


apply_mujoco4_fix()


def check_env_name(env_name: Any) -> str:
    """:return: ``env_name``; :raises ValueError: unless it is one of Meta-World's ML1 environments"""
    if isinstance(env_name, str) and env_name in METAWORLD_ENV_NAMES and env_name in ALL_V3_ENVIRONMENTS:
        return env_name
    close = difflib.get_close_matches(str(env_name), METAWORLD_ENV_NAMES, n=1)
    hint = f"did you mean {close[0]!r}?" if close else "sb3_meta.envs.registration.METAWORLD_ENV_NAMES lists the 50."
    raise ValueError(f"env_name={env_name!r} is not one of Meta-World's ML1 environments; {hint}")


class MetaWorldTaskEnv(TaskEnv):
    """
    One Meta-World environment whose task is its continuous task vector (see the module docstring).

    :param env_name: Meta-World's name of the environment, e.g. ``"reach-v3"``
    :param max_episode_steps: the horizon (Meta-World's 500)
    :param action_scale: the MuJoCo families' action scaling (see :class:`~sb3_meta.envs.mujoco.base.ActionScaling`);
        ``None``: Meta-World's actions in ``[-1, 1]``, clipped there
    :param goal_observable: put the goal into the observation's last 3 values, as Meta-World's multi-task benchmarks
        and its scripted policies need; ``False`` (ML1) leaves them 0
    :param render_mode: Meta-World's renderer: ``"rgb_array"``, ``"depth_array"``, ``"human"`` or ``None``
    :param width: rendered width in pixels
    :param height: rendered height in pixels
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 80}

    def __init__(
        self,
        env_name: str,
        max_episode_steps: int = METAWORLD_HORIZON,
        action_scale: float | None = None,
        goal_observable: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        self.env_name = check_env_name(env_name)
        owner = f"MetaWorld-{self.env_name}"
        self.max_episode_steps = check_count("max_episode_steps", max_episode_steps, owner=owner)
        self.goal_observable = check_bool("goal_observable", goal_observable, owner=owner)
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]), owner=owner)
        width, height = check_count("width", width, owner=owner), check_count("height", height, owner=owner)
        self._init_kwargs = {
            "env_name": self.env_name,
            "max_episode_steps": self.max_episode_steps,
            "action_scale": action_scale,
            "goal_observable": self.goal_observable,
            "render_mode": render_mode,
            "width": width,
            "height": height,
        }
        self.render_mode = render_mode
        env: SawyerXYZEnv = ALL_V3_ENVIRONMENTS[self.env_name](render_mode=render_mode, width=width, height=height)
        # What Meta-World's own set_task does, except the task vector, which the two hooks below hand over at reset.
        env._set_task_called = True
        env._freeze_rand_vec = True
        env._partially_observable = not self.goal_observable
        env.__dict__.pop("sawyer_observation_space", None)  # cached for the old observability
        env.max_path_length = self.max_episode_steps
        env.reset_model = self._reset_model
        env._get_state_rand_vec = self._draw_task_vector
        env.observation_space = env.sawyer_observation_space
        self._env = env
        # Meta-World bounds the goal's 3 values by the goal box, or by [0, 0] when hidden, which gymnasium's checker
        # warns about: unbounded, as the object's values are, one space serves either observability.
        low, high = env.observation_space.low.copy(), env.observation_space.high.copy()
        low[-3:], high[-3:] = -np.inf, np.inf
        self.observation_space = spaces.Box(low, high, dtype=env.observation_space.dtype)
        box = env._random_reset_space
        self.task_space = make_task_space(box.low, box.high, box.shape, owner=owner, zero_width=True)
        self._task: np.ndarray | None = None
        self._scale_action = ActionScaling(env.action_space, action_scale, owner=owner)
        self.action_scale = self._scale_action.scale
        self.action_space = self._scale_action.space
        self._active_task = np.zeros(self.task_space.shape)
        self._played_task = np.zeros(self.task_space.shape)
        self._draws = 0
        self._steps = 0

    @property
    def metaworld_env(self) -> SawyerXYZEnv:
        """The Meta-World env this family steps (for its scripted policies and attributes)."""
        return self._env

    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model (sb3-meta's sampling gives MuJoCo envs worker processes)."""
        return self._env.model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data."""
        return self._env.data

    def _reset_model(self) -> np.ndarray:
        # Meta-World's reset calls reset_model twice (its own and MujocoEnv's): each run starts from the set task.
        self._draws = 0
        return type(self._env).reset_model(self._env)

    def _draw_task_vector(self) -> np.ndarray:
        """Meta-World's ``_get_state_rand_vec``: the set task, then, each time the reset rejects the last one, that
        task pushed one step further (:meth:`_pushed`)."""
        vector = self._active_task if self._draws == 0 else self._pushed(self._draws)
        self._draws += 1
        self._played_task = vector.copy()
        self._env._last_rand_vec = vector.copy()
        return vector.copy()

    def _pushed(self, steps: int) -> np.ndarray:
        """:return: the set task with its object and goal x-y moved apart by ``steps`` steps of ``PUSH_STEP`` in all"""
        task = self._active_task
        direction = np.zeros_like(task)
        if task.shape[0] >= _GOAL_XY.stop:
            apart = task[_OBJECT_XY] - task[_GOAL_XY]
            if not np.any(apart):
                centre = (self.task_space.low + self.task_space.high) / 2
                apart = centre[_OBJECT_XY] - centre[_GOAL_XY]
            direction[_OBJECT_XY], direction[_GOAL_XY] = apart, -apart
            direction[self.task_space.high == self.task_space.low] = 0.0
        norm = np.linalg.norm(direction)
        if steps > MAX_PUSHES or norm == 0:
            raise ValueError(
                f"{self.env_name}'s reset rejects task {task.tolist()} and every task up to {MAX_PUSHES * PUSH_STEP:g} m "
                "from it with its object and goal further apart in x-y; give a task whose object and goal are further apart."
            )
        return task + steps * PUSH_STEP * direction / norm

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset Meta-World's env on the current task; ``options={"task": task}`` sets the task first."""
        if options and "task" in options:
            self.set_task(options["task"])
        super().reset(seed=seed)
        # After seeding, so that a task drawn by get_task() comes from the seeded generator.
        self._active_task = self.get_task()
        observation, info = self._env.reset()
        self._steps = 0
        info["task"] = self._played_task.copy()
        return observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise ValueError(f"Action of shape {action.shape}; this env expects {self.action_space.shape}.")
        observation, reward, terminated, truncated, info = self._env.step(self._scale_action(action))
        self._steps += 1
        info["task"] = self._played_task.copy()
        return observation, float(reward), bool(terminated), bool(truncated) or self._steps >= self.max_episode_steps, info

    def render(self) -> Any:
        return self._env.render()

    def close(self) -> None:
        self._env.close()

    # Meta-World's own pickling keeps its whole __dict__ (the hooks to this env included): rebuild from the arguments.
    def __getstate__(self) -> dict[str, Any]:
        return {"init": self._init_kwargs, "task": self._task, "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["init"])  # type: ignore[misc]
        self._task, self.spec = state["task"], state["spec"]


def decode_tasks(tasks: Sequence[Any]) -> np.ndarray:
    """
    :param tasks: Meta-World ``Task`` objects (e.g. ``metaworld.ML1("reach-v3").train_tasks``)
    :return: ``[n, task_dim]`` their task vectors (``rand_vec``), float64
    """
    return np.array([pickle.loads(task.data)["rand_vec"] for task in tasks], dtype=np.float64)


def _check_seed(seed: Any) -> int | None:
    return None if seed is None else check_count("seed", seed, least=0, why="or None for Meta-World's unseeded draw")


@functools.lru_cache(maxsize=16)
def _ml1_task_vectors(env_name: str, seed: int) -> dict[str, np.ndarray]:
    benchmark = metaworld.ML1(env_name, seed=seed)
    return {"train": decode_tasks(benchmark.train_tasks), "test": decode_tasks(benchmark.test_tasks)}


def ml1_tasks(env_name: str, split: str = "test", seed: int | None = 0) -> np.ndarray:
    """
    Meta-World's own ML1 tasks of one environment (50 per split), as task vectors of its family.

    :param env_name: Meta-World's name, e.g. ``"reach-v3"``
    :param split: ``"train"`` or ``"test"``
    :param seed: the seed of ``metaworld.ML1`` (its test tasks use ``seed + 1``); ``None``: Meta-World's unseeded
        draw, different at every call
    :return: ``[50, task_dim]`` float64, for ``evaluate_adaptation(model, env, tasks)`` or ``Choice(tasks=...)``
    """
    env_name = check_env_name(env_name)
    check_choice("split", split, ML1_SPLITS, owner="ml1_tasks")
    seed = _check_seed(seed)
    if seed is None:
        benchmark = metaworld.ML1(env_name)
        return decode_tasks(benchmark.train_tasks if split == "train" else benchmark.test_tasks)
    return _ml1_task_vectors(env_name, seed)[split].copy()


def ml10_tasks(split: str = "test", seed: int | None = 0) -> dict[str, np.ndarray]:
    """
    Meta-World's own ML10 tasks (10 train classes, 5 test classes, 50 tasks each), as task vectors of each class's
    family (see the module docstring for why ML10 does not train as one family).

    :param split: ``"train"`` or ``"test"``
    :param seed: the seed of ``metaworld.ML10`` (``None``: unseeded)
    :return: Meta-World name -> ``[50, task_dim]`` float64, e.g. for ``evaluate_adaptation`` on
        ``sb3_meta/MetaWorld-<name>``
    """
    check_choice("split", split, ML1_SPLITS, owner="ml10_tasks")
    benchmark = metaworld.ML10(seed=_check_seed(seed))
    tasks = benchmark.train_tasks if split == "train" else benchmark.test_tasks
    names = dict.fromkeys(task.env_name for task in tasks)
    return {name: decode_tasks([task for task in tasks if task.env_name == name]) for name in names}


__all__ = [
    "MAX_PUSHES",
    "METAWORLD_VERSION",
    "MISSING_METAWORLD",
    "PUSH_STEP",
    "MetaWorldTaskEnv",
    "apply_mujoco4_fix",
    "check_env_name",
    "decode_tasks",
    "installed_version",
    "ml10_tasks",
    "ml1_tasks",
]
