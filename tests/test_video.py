"""Videos of adaptation, headless: MuJoCo through an offscreen OpenGL, Navigation2D through matplotlib; the file is
read back and its frames counted and measured."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_meta import MAML
from sb3_meta.cli import main

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def _read(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return (width, height), [np.frombuffer(frame, np.uint8).reshape(height, width, 3) for frame in reader]


def test_navigation_video_from_the_command_line(tmp_path, capsys):
    assert (
        main(
            [
                "train",
                "--env-kwargs",
                '{"max_episode_steps": 6}',
                "--meta-batch-size",
                "2",
                "--fast-batch-size",
                "2",
                "--iterations",
                "1",
                "--run-dir",
                str(tmp_path / "run"),
                "--verbose",
                "0",
            ]
        )
        == 0
    )
    output = tmp_path / "nav.mp4"
    argv = ["video", str(tmp_path / "run"), "--task", "0.3", "-0.2", "--output", str(output), "--size", "160", "128"]
    assert main([*argv, "--post-episodes", "2"]) == 0
    assert "frames of 160x128" in capsys.readouterr().out
    size, frames = _read(output)
    # Each episode: its first observation and 6 steps (none reaches the goal this soon); pre + 2 post episodes.
    assert size == (160, 128) and len(frames) == 3 * 7
    assert len({frame.tobytes() for frame in frames}) > 10  # the path moves
    assert main(["video", str(tmp_path / "run"), "--task", "0.3", "--output", str(tmp_path / "x.mp4")]) == 2
    assert "shape" in capsys.readouterr().err
    assert main(["video", str(tmp_path / "run"), "--task", "0.3", "0.1", "--output", str(tmp_path / "x.avi")]) == 2


def test_mujoco_video_renders_headless(tmp_path):
    pytest.importorskip("mujoco")
    from sb3_meta.evaluation.video import configure_headless_rendering, record_adaptation

    configure_headless_rendering()  # EGL or OSMesa here (.ci/run installs libosmesa6), or a display
    env = gym.make("sb3_meta/HalfCheetahDirection-v0", max_episode_steps=4)
    model = MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=2, seed=0)
    recorded = record_adaptation(model, [-1.0], tmp_path / "cheetah.mp4", size=(96, 64), fps=10)
    size, frames = _read(recorded.path)
    assert size == (96, 64) and len(frames) == recorded.n_frames == 2 * 5
    assert set(recorded.returns) == {"pre", "post 1"}
    assert np.std(frames[-1]) > 5  # a rendered scene, not a blank frame


def _stray_line_pixels(frame: np.ndarray, threshold: float = 40.0) -> int:
    """
    Pixels of the top right (a third of the height, the right 40% of the width: clear of the phase label) brighter
    or darker by more than ``threshold`` than both the pixel above and the one below: a line one pixel high.
    """
    height, width = frame.shape[:2]
    grey = frame[: height // 3, int(width * 0.6) :].astype(np.float64).mean(axis=2)
    above, below = grey[1:-1] - grey[:-2], grey[1:-1] - grey[2:]
    return int(np.sum((np.sign(above) == np.sign(below)) & (np.abs(above) > threshold) & (np.abs(below) > threshold)))


def test_stray_line_pixels_finds_a_one_pixel_line():
    frame = np.full((90, 100, 3), 200, np.uint8)
    frame[40:, :] = 0  # an edge between two squares is no line
    assert _stray_line_pixels(frame) == 0
    frame[10, 70:90] = 60
    assert _stray_line_pixels(frame) == 20


def test_halfcheetah_frames_have_no_stray_lines(tmp_path):
    # Headless without a GPU (Mesa's llvmpipe, by EGL or OSMesa) MuJoCo's shadowed light drew dark one-pixel lines
    # across the far floor at the top right of this view: about 700 such pixels a frame, where the floor's edges
    # give about 10.
    pytest.importorskip("mujoco")
    from sb3_meta.evaluation.video import configure_headless_rendering, record_adaptation

    configure_headless_rendering()
    env = gym.make("sb3_meta/HalfCheetahVelocity-v0", max_episode_steps=2)
    model = MAML("MlpPolicy", env, meta_batch_size=2, fast_batch_size=2, seed=0)
    recorded = record_adaptation(model, [1.0], tmp_path / "cheetah.mp4", size=(480, 480), fps=10)
    _, frames = _read(recorded.path)
    assert len(frames) == 6
    assert max(_stray_line_pixels(frame) for frame in frames) < 50


def test_no_headless_opengl_names_what_to_install(monkeypatch):
    from sb3_meta.evaluation import video

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    # internals are the point: the probe of every OpenGL backend fails, as on a machine with none installed
    monkeypatch.setattr(video, "_PROBE", "raise SystemExit(1)\n#{0}")
    with pytest.raises(video.HeadlessRenderingError, match="libosmesa6"):
        video.configure_headless_rendering()
