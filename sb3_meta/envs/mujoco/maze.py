"""Goal navigation in gymnasium-robotics' mazes: PointMaze and AntMaze with the goal position as the task.

The agent starts at a fixed cell centre (no position noise; the ant's joints keep gymnasium's reset) and is
rewarded densely for closeness to the goal: ``exp(-||xy - goal||_2)`` (gymnasium-robotics' dense reward) or
``-||xy - goal||_2`` with ``reward_type="distance"``. The task continues after the goal is reached (no
termination, no new goal); it is truncated after ``max_episode_steps``. ``info["success"]`` says whether the
agent is within 0.45 of the goal, as in gymnasium-robotics.

The task space is the bounding box of the maze's free cells, so a box sampler also draws goals inside walls
(and evaluation grids may reach outside the maze): such a goal is moved to the nearest point of free space (the
union of the free cells), i.e. the agent should get as close to the wall as it can. ``get_task()`` returns the
task as set, ``goal`` the goal actually rewarded.

The gymnasium-robotics envs observe a dict; here the observation is a flat Box of the agent's state with its
xy position (PointMaze: x, y, vx, vy; AntMaze: x, y and Ant-v5's 105 values), without the goal, which the
meta-learner must infer from rewards.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils import EzPickle

from sb3_meta.envs.mujoco import MISSING_MUJOCO
from sb3_meta.envs.mujoco.base import ActionScaling
from sb3_meta.envs.mujoco.rewards import maze_goal_reward
from sb3_meta.envs.task_space import TaskEnv
from sb3_meta.utils.checks import check_choice, check_count, is_integer


def _silence_adroit_notice() -> None:
    """Drop the one notice gymnasium-robotics prints at import (Adroit's reward versions, envs this package never
    uses) from the notifications it reads, so that logs of maze runs do not carry it; any other notice stays."""
    try:
        from farama_notifications import notifications
    except ImportError:
        return
    robotics = notifications.get("gymnasium_robotics", {})
    for version in [version for version, message in robotics.items() if "AdroitHand" in message]:
        del robotics[version]


_silence_adroit_notice()
try:
    from gymnasium_robotics.envs.maze import maps
    from gymnasium_robotics.envs.maze.ant_maze_v5 import AntMazeEnv
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv
except ImportError as error:
    raise DependencyNotInstalled(f"{MISSING_MUJOCO} (gymnasium-robotics: {error}).") from error

#: the maze layouts by name (gymnasium-robotics' maps); a list of lists of 0 (free) and 1 (wall) also works
MAZE_MAPS: dict[str, list[list[Any]]] = {
    "UMaze": maps.U_MAZE,
    "Open": maps.OPEN,
    "Medium": maps.MEDIUM_MAZE,
    "Large": maps.LARGE_MAZE,
}
SUCCESS_DISTANCE = 0.45


def _resolve_map(maze_map: str | list[list[Any]], owner: str) -> list[list[Any]]:
    if isinstance(maze_map, str):
        return MAZE_MAPS[check_choice("maze_map", maze_map, tuple(MAZE_MAPS), owner)]
    rows = [list(row) for row in maze_map] if isinstance(maze_map, (list, tuple)) else []
    if (
        not rows
        or any(not isinstance(row, (list, tuple)) for row in maze_map)
        or len({len(row) for row in rows}) != 1
        or not any(cell != 1 for row in rows for cell in row)
    ):
        raise ValueError(
            f"{owner}: maze_map must be one of {', '.join(map(repr, MAZE_MAPS))} or a non-empty rectangular list of "
            f"rows of cells (1 a wall) with at least one free cell, got {maze_map!r}."
        )
    return rows


class _MazeTaskEnv(TaskEnv, EzPickle):
    """A gymnasium-robotics maze env with the goal as the task; subclasses build the maze (:meth:`_make_maze`)."""

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(
        self,
        maze_map: str | list[list[Any]] = "UMaze",
        task_low: float | np.ndarray | None = None,
        task_high: float | np.ndarray | None = None,
        start_cell: tuple[int, int] | None = None,
        reward_type: str = "dense",
        max_episode_steps: int = 100,
        action_scale: float | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        EzPickle.__init__(
            self,
            maze_map=maze_map,
            task_low=task_low,
            task_high=task_high,
            start_cell=start_cell,
            reward_type=reward_type,
            max_episode_steps=max_episode_steps,
            action_scale=action_scale,
            render_mode=render_mode,
            **kwargs,
        )
        owner = type(self).__name__
        check_choice("reward_type", reward_type, ("dense", "distance"), owner)
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]), owner)
        max_episode_steps = check_count("max_episode_steps", max_episode_steps, owner=owner)
        layout = _resolve_map(maze_map, owner)
        self._maze = self._make_maze(layout, render_mode, **kwargs)
        # gymnasium-robotics writes the maze's model to <tempdir>/ant_maze<time>.xml for every env and never deletes it;
        # MuJoCo has read it by now.
        pathlib.Path(self._maze.tmp_xml_file_path).unlink(missing_ok=True)
        # A fixed start: the maze otherwise adds uniform noise to the start and goal cells' centres.
        self._maze.position_noise_range = 0.0
        maze = self._maze.maze
        free = [(i, j) for i, row in enumerate(layout) for j, cell in enumerate(row) if cell != 1]
        centres = np.array([maze.cell_rowcol_to_xy(np.array(cell)) for cell in free])
        half = maze.maze_size_scaling / 2
        self._free_low, self._free_high = centres - half, centres + half
        if start_cell is None:
            marked = [cell for cell in free if layout[cell[0]][cell[1]] in ("r", "c")]
            start_cell = (marked or free)[0]
        start = tuple(start_cell) if isinstance(start_cell, (list, tuple)) else ()
        if len(start) != 2 or not all(is_integer(v) for v in start) or start not in free:
            raise ValueError(f"{owner}: start_cell must be the (row, col) of a free cell, one of {free}; got {start_cell!r}.")
        self.start_cell = (int(start[0]), int(start[1]))
        self.start_position = maze.cell_rowcol_to_xy(np.array(start))
        low = self._free_low.min(axis=0) if task_low is None else task_low
        high = self._free_high.max(axis=0) if task_high is None else task_high
        super().__init__(low, high, (2,))
        self.reward_type = reward_type
        self.max_episode_steps = max_episode_steps
        self._scale_action = ActionScaling(self._maze.action_space, action_scale, owner)
        self.action_scale = self._scale_action.scale
        self.action_space = self._scale_action.space
        size = self._flat_observation(self._maze.observation_space.sample()).shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self.render_mode = render_mode
        self.goal = self.start_position.copy()
        self._steps = 0

    def _make_maze(self, layout: list[list[Any]], render_mode: str | None, **kwargs: Any) -> Any:
        raise NotImplementedError

    @property
    def maze_env(self) -> Any:
        """The gymnasium-robotics maze env this env steps (read-only): its MuJoCo ``model`` and ``data`` hold the
        agent's state and the goal marker (``model.site_pos[maze_env.target_site_id]``)."""
        return self._maze

    @property
    def _agent(self) -> Any:
        """The agent's MuJoCo env inside the maze: its observation starts with x, y, as the flat observation."""
        raise NotImplementedError

    def _flat_observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return observation["observation"]

    def project_goal(self, task: Any) -> np.ndarray:
        """:return: the point of free space nearest to ``task`` (``task`` itself unless it lies in a wall or outside)"""
        point = np.asarray(task, dtype=np.float64)
        candidates = np.clip(point, self._free_low, self._free_high)
        distances = np.sum((candidates - point) ** 2, axis=1)
        return candidates[int(np.argmin(distances))].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset to the start cell; ``options={"task": goal}`` sets the goal first."""
        super().reset(seed=seed)
        if options and "task" in options:
            self.set_task(options["task"])
        self._active_task = self.get_task()
        self.goal = self.project_goal(self._active_task)
        cells = {"goal_cell": np.array(self.start_cell), "reset_cell": np.array(self.start_cell)}
        observation, _ = self._maze.reset(seed=seed, options=cells)
        self._maze.goal = self.goal.copy()
        self._maze.update_target_site_pos()
        self._steps = 0
        distance = float(np.linalg.norm(observation["achieved_goal"] - self.goal))
        info = {"task": self._active_task.copy(), "goal": self.goal.copy(), "success": distance <= SUCCESS_DISTANCE}
        return self._flat_observation(observation), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        # The agent's own step: the maze's adds a dict observation and its reward, which are replaced here.
        observation, _, _, _, _ = self._agent.step(self._scale_action(action))
        position = observation[:2]
        reward = maze_goal_reward(position, self.goal, self.reward_type)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps
        distance = float(np.sqrt(np.sum((position - self.goal) ** 2)))
        info = {
            "reward_goal": reward,
            "distance": distance,
            "success": distance <= SUCCESS_DISTANCE,
            "task": self._active_task.copy(),
            "goal": self.goal.copy(),
        }
        return observation, reward, False, truncated, info

    def render(self) -> Any:
        return self._maze.render()

    def close(self) -> None:
        self._maze.close()

    def __getstate__(self) -> dict[str, Any]:
        state = EzPickle.__getstate__(self)
        state["_sb3_meta_task"] = self._task
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_sb3_meta_task", None)
        EzPickle.__setstate__(self, state)
        self._task = task


class PointMazeTaskEnv(_MazeTaskEnv):
    """
    PointMaze with the goal position as the task (shape (2,)); see :mod:`sb3_meta.envs.mujoco.maze`. The
    default UMaze starts in its top-left cell; its goals span ``[-1.5, 1.5]^2`` with the wall ``[-1.5, 0.5] x
    [-0.5, 0.5]`` in the middle.

    :param maze_map: "UMaze", "Open", "Medium", "Large" or a list of rows (1 wall, 0 free)
    :param task_low: lower bound of the training goals (default: the free cells' bounding box)
    :param task_high: upper bound of the training goals, likewise
    :param start_cell: ``(row, col)`` of the start (default: the map's first "r"/"c" cell, else its first free cell)
    :param reward_type: "dense" (``exp(-distance)``) or "distance" (``-distance``)
    :param max_episode_steps: horizon
    :param action_scale: policy actions are clipped to ``[-s, s]`` and mapped onto the env's range (``None``: only
        clipped), see :class:`~sb3_meta.envs.mujoco.base.ActionScaling`
    :param render_mode: gymnasium render mode
    :param kwargs: further arguments of gymnasium-robotics' ``PointMazeEnv``
    """

    def _make_maze(self, layout: list[list[Any]], render_mode: str | None, **kwargs: Any) -> Any:
        return PointMazeEnv(maze_map=layout, render_mode=render_mode, continuing_task=True, reset_target=False, **kwargs)

    @property
    def _agent(self) -> Any:
        return self._maze.point_env


class AntMazeTaskEnv(_MazeTaskEnv):
    """
    AntMaze (cells 4 units wide) with the goal position as the task (shape (2,)); see
    :mod:`sb3_meta.envs.mujoco.maze`. The observation is the ant's xy position followed by Ant-v5's 105 values.
    The arguments are those of :class:`PointMazeTaskEnv`; ``kwargs`` go to gymnasium-robotics' ``AntMazeEnv``.
    """

    def _make_maze(self, layout: list[list[Any]], render_mode: str | None, **kwargs: Any) -> Any:
        return AntMazeEnv(maze_map=layout, render_mode=render_mode, continuing_task=True, reset_target=False, **kwargs)

    @property
    def _agent(self) -> Any:
        return self._maze.ant_env

    def _flat_observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate((observation["achieved_goal"], observation["observation"]))
