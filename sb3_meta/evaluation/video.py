"""Videos of adaptation: a task's pre-adaptation episode, then its post-adaptation episode(s), in one MP4.

MuJoCo families are drawn by MuJoCo's offscreen renderer (gymnasium's ``render_mode="rgb_array"``); without a
display the package picks a headless OpenGL (EGL, else OSMesa, each tried in a subprocess) before the first
render, and names what to install when neither works. Without a GPU both are Mesa's llvmpipe, whose shadows
draw stray dark lines across the far floor (HalfCheetah's top right) at MuJoCo's default near clipping plane:
videos move it out to 0.05 x the model's extent. Navigation2D is drawn with matplotlib. Writing needs
``imageio-ffmpeg`` (the ``[video]`` extra), which bundles an ffmpeg binary.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from sb3_meta.envs.task_space import check_task, get_task_env, set_task
from sb3_meta.maml.maml import MAML
from sb3_meta.utils.deprecation import renamed_kwargs

_HEADLESS_BACKENDS = ("egl", "osmesa")
#: the near clipping plane of videos, a fraction of the model's extent (:func:`_sharpen_far_depth`)
_VIDEO_ZNEAR = 0.05
_PROBE = "from mujoco.{0} import GLContext\ncontext = GLContext(16, 16)\ncontext.make_current()\ncontext.free()\n"
NO_HEADLESS_GL = (
    "No headless OpenGL works for MuJoCo's renderer here (tried MUJOCO_GL=egl and MUJOCO_GL=osmesa). Install one: "
    "on Debian/Ubuntu `apt install libegl1 libgl1-mesa-dri` (EGL) or `apt install libosmesa6` (OSMesa), or run with "
    "a display."
)


class HeadlessRenderingError(RuntimeError):
    """No headless OpenGL works for MuJoCo's renderer; the message names what to install."""


def configure_headless_rendering() -> str | None:
    """
    Choose MuJoCo's OpenGL when there is no display and ``MUJOCO_GL`` is unset: EGL if it works, else OSMesa
    (``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` are set for this process). Call it before the first MuJoCo render.

    :return: the backend in use (``None``: a display, left to gymnasium's choice)
    :raises HeadlessRenderingError: naming what to install when neither headless backend works
    """
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    for backend in _HEADLESS_BACKENDS:
        # In a subprocess: PyOpenGL binds one platform per process, so a failed try would spoil the next.
        probe_env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        probe = subprocess.run([sys.executable, "-c", _PROBE.format(backend)], env=probe_env, capture_output=True, timeout=60)
        if probe.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    raise HeadlessRenderingError(NO_HEADLESS_GL)


def _sharpen_far_depth(env: gym.Env) -> None:
    """
    Move the near clipping plane of ``env``'s MuJoCo model out to :data:`_VIDEO_ZNEAR` x its extent (MuJoCo's default
    is 0.01), for the depth precision of the far floor: Mesa's llvmpipe (EGL's and OSMesa's OpenGL without a GPU)
    loses pixels of the far floor from MuJoCo's shadowed-light pass at the default, which draws stray dark
    horizontal lines across HalfCheetah's top right. With it, llvmpipe's frames match those of Mesa's reference
    rasterizer (softpipe, five times slower) there. The envs' cameras stand metres away from anything they show.

    :param env: a MuJoCo env of the package (a maze: the MuJoCo env of its agent)
    """
    unwrapped = env.unwrapped
    agent: Any = getattr(unwrapped, "_agent", unwrapped)
    model = agent.model
    model.vis.map.znear = max(float(model.vis.map.znear), _VIDEO_ZNEAR)


@dataclass
class AdaptationVideo:
    """What :func:`record_adaptation` wrote."""

    path: pathlib.Path  #: the MP4 file
    n_frames: int  #: frames in it
    size: tuple[int, int]  #: (width, height) of a frame
    fps: int  #: frames per second
    returns: dict[str, float]  #: each episode's return: ``"pre"``, ``"post 1"``, ...


def _label(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    box = draw.textbbox((6, 6), text)
    draw.rectangle((box[0] - 3, box[1] - 3, box[2] + 3, box[3] + 3), fill=(0, 0, 0))
    draw.text((6, 6), text, fill=(255, 255, 255))
    return np.asarray(image)


class _NavigationCanvas:
    """Navigation2D frames: the training box, the goal, the path so far, drawn with matplotlib."""

    def __init__(self, size: tuple[int, int], box: gym.spaces.Box, goal: np.ndarray) -> None:
        dpi = 100  # a Figure with an Agg canvas of its own, whatever pyplot's backend is
        self.figure = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_axes((0.1, 0.1, 0.85, 0.8))
        self.box, self.goal = box, goal

    def frame(self, path: np.ndarray, title: str) -> np.ndarray:
        ax = self.ax
        ax.clear()
        low, high = self.box.low, self.box.high
        reach = max(float(np.max(np.abs(np.concatenate([low, high, self.goal, path.ravel()])))), 0.5) * 1.1
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.add_patch(Rectangle(tuple(low), *(high - low), fill=False, edgecolor="red", linestyle="--", label="training box"))
        ax.plot(*self.goal, marker="*", markersize=14, color="gold", markeredgecolor="black", linestyle="", label="goal")
        ax.plot(path[:, 0], path[:, 1], color="tab:blue")
        ax.plot(*path[-1], marker="o", color="tab:blue")
        ax.set_title(title, fontsize=9)
        ax.legend(loc="lower right", fontsize=7)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _episode(env: gym.Env, policy: Any, seed: int, deterministic: bool) -> Iterator[tuple[np.ndarray, float]]:
    """Yield ``(observation, reward so far)`` from the reset to the end of one episode."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    yield obs, total
    while True:
        action, _ = policy.predict(obs, deterministic=deterministic)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        yield obs, total
        if terminated or truncated:
            return


@renamed_kwargs(num_steps="n_steps")
def record_adaptation(
    model: MAML,
    task: Any,
    path: str | pathlib.Path,
    n_post_episodes: int = 1,
    n_episodes: int | None = None,
    n_steps: int | None = None,
    seed: int = 0,
    size: tuple[int, int] = (480, 480),
    fps: int = 30,
    deterministic: bool = True,
) -> AdaptationVideo:
    """
    Record one task's pre-adaptation episode (the meta-policy) and ``n_post_episodes`` post-adaptation episodes
    (the policy after :meth:`MAML.adapt`) into one MP4, each frame labelled with its phase.

    :param model: a trained model with its env (the env's id and kwargs are used to build a rendering copy)
    :param task: the task (any finite task of the env's task shape)
    :param path: the ``.mp4`` file to write
    :param n_post_episodes: post-adaptation episodes to show
    :param n_episodes: episodes per inner step of the adaptation (default ``fast_batch_size``)
    :param n_steps: inner steps (default ``n_inner_steps``)
    :param seed: seed of the shown episodes' resets (episode ``k`` resets with ``seed + k``)
    :param size: (width, height) of a frame, in pixels
    :param fps: frames per second
    :param deterministic: act with the policies' means (``False``: sample, as in training)
    :return: the file, its frame count and size, and each shown episode's return
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ImportError('Videos need imageio-ffmpeg: pip install "sb3-meta[video]"') from None
    if n_post_episodes < 1 or fps < 1 or min(size) < 16:
        raise ValueError(
            f"Need n_post_episodes >= 1, fps >= 1 and a size of at least 16 x 16, got {n_post_episodes}, {fps}, {size}."
        )
    env_id = getattr(model, "env_id", None)
    if env_id is None:
        raise ValueError("record_adaptation needs a model whose env was made from a registered id (gym.make).")
    kwargs = dict(model.env_kwargs)
    mujoco = env_id != "sb3_meta/Navigation2D-v0"
    if mujoco:
        configure_headless_rendering()
        env = gym.make(env_id, render_mode="rgb_array", width=size[0], height=size[1], **kwargs)
        _sharpen_far_depth(env)
    else:
        env = gym.make(env_id, **kwargs)
    task_env = get_task_env(env)
    task_array = check_task(task, task_env.task_space)
    adapted = model.adapt(task_array, n_episodes=n_episodes, n_steps=n_steps)
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(str(target), size, fps=fps, macro_block_size=1, quality=7)
    writer.send(None)
    returns: dict[str, float] = {}
    n_frames = 0
    phases = [("pre", model.policy), *((f"post {k + 1}", adapted) for k in range(n_post_episodes))]
    try:
        set_task(env, task_array)
        canvas = None if mujoco else _NavigationCanvas(size, task_env.task_space, task_array.ravel())
        for index, (phase, policy) in enumerate(phases):
            title = "pre-adaptation" if phase == "pre" else f"post-adaptation, episode {phase.split()[1]}"
            positions = []
            for obs, total in _episode(env, policy, seed + index, deterministic):
                if canvas is not None:
                    positions.append(np.asarray(obs, dtype=np.float64))
                    frame = canvas.frame(np.array(positions), f"{title}: return {total:.1f}")
                else:
                    frame = _label(np.asarray(env.render()), f"{title}: return {total:.1f}")
                writer.send(np.ascontiguousarray(frame, dtype=np.uint8))
                n_frames += 1
            returns[phase] = total
    finally:
        writer.close()
        env.close()  # before the interpreter exits: the offscreen context's __del__ would print tracebacks then
    return AdaptationVideo(target, n_frames, size, fps, returns)
