"""Headless videos of omni_gym episodes, with the reference path drawn in the scene.

::

    env = gymnasium.make("omni_gym/YoubotBaseTracking-v0", render_mode="rgb_array")
    record_video(env, policy, "runs/base.mp4", seed=0)   # policy: observation → action

The path is drawn with visual-only geoms (line segments along the task's reference, sampled over
the episode) that the env adds to the MuJoCo scene at every :meth:`render`: the model and the physics are
untouched, so a recorded episode is the same episode as an unrecorded one with the same seed. The
green mocap sphere the env always draws is the reference *now*; the blue polyline is where it goes.
:func:`show_reference_path` turns the path on for any later ``env.render()`` (also under Gymnasium's
``RecordVideo``).

Rendering needs an OpenGL backend: on a headless machine set ``MUJOCO_GL=egl`` (a GPU, or Mesa's
software EGL) or ``MUJOCO_GL=osmesa``. MP4 needs ``imageio-ffmpeg`` (in the ``render`` extra); GIF
needs only Pillow.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from omni_gym.envs.youbot_env import YoubotEnv
from omni_gym.rollout import run_episode
from omni_gym.tasks import BaseTrackingTask, WholeBodyTask

__all__ = [
    "PATH_RGBA",
    "VideoInfo",
    "check_render_backend",
    "hide_reference_path",
    "path_geoms",
    "record_video",
    "reference_path",
    "show_reference_path",
]

PATH_RGBA = (0.0, 0.25, 1.0, 1.0)
"""Colour of the drawn reference path (RGBA)."""
_LEMNISCATE_PERIOD = 4.0 * math.pi
"""Both tasks' lemniscates, (2 sin(t/2), sin t), repeat after 4π s: drawing more repeats the same curve."""
_MAX_PATH_GEOMS = 800
"""Gymnasium's scene holds 1000 geoms; the robot and the floor take about 70."""
_BACKEND_HINT = ("on a headless machine set MUJOCO_GL=egl (a GPU, or Mesa's software EGL) or MUJOCO_GL=osmesa "
                 "(software); with a display MUJOCO_GL=glfw")


# ----------------------------------------------------------------------------- the reference path
def reference_path(env: gym.Env, n_points: int = 400) -> list[np.ndarray]:
    """The task's reference position over one episode, as polylines of world points (m).

    Vehicle task: the lemniscate of stage 1 (on the floor) and, when the episode lasts past
    ``tracking_end``, the circle of stage 3 (drawn from ``tracking_end`` on: the real switch comes once
    the base is back at the origin, so the circle may start later, but it is the same circle). Whole-body
    task: the lemniscate of stage 2 at ``tracking_height`` when the episode lasts past ``regulation_end``
    (the stage-1 setpoint is a single point, shown by the env's reference sphere). An episode that is
    all setpoint has no path: the list is then empty. ``n_points`` (≥ 2 per polyline) are shared out
    in proportion to each polyline's duration.
    """
    if not (isinstance(n_points, (int, np.integer)) and n_points >= 4):
        raise ValueError(f"n_points must be an integer ≥ 4, got {n_points!r}")
    u = _youbot(env)
    duration, task = u.episode_duration, u.task
    spans: list[tuple[float, float, Callable[[np.ndarray], np.ndarray]]] = []
    if isinstance(task, BaseTrackingTask):
        def stage(k: int) -> Callable[[np.ndarray], np.ndarray]:
            def points(t: np.ndarray) -> np.ndarray:  # the stage held (the origin is never reached: far away)
                xy = task.references(t, np.full(t.shape, k), np.full((t.size, 2), np.inf))[:, :2]
                return np.column_stack([xy, np.full(t.size, 0.01)])
            return points

        spans.append((0.0, min(duration, task.tracking_end, _LEMNISCATE_PERIOD), stage(1)))
        if duration > task.tracking_end:
            spans.append((task.tracking_end, min(duration, task.tracking_end + 2 * math.pi), stage(3)))
    elif isinstance(task, WholeBodyTask):
        if duration > task.regulation_end:
            start = math.nextafter(task.regulation_end, math.inf)  # the first instant of stage 2
            spans.append((start, min(duration, start + _LEMNISCATE_PERIOD), lambda t: task.references(t)[0]))
    else:
        raise TypeError(f"no reference path known for the task {type(task).__name__}")
    spans = [s for s in spans if s[1] > s[0]]
    total = sum(t1 - t0 for t0, t1, _ in spans)
    lines = []
    for t0, t1, ref in spans:
        n = max(2, round(n_points * (t1 - t0) / total))
        lines.append(np.asarray(ref(np.linspace(t0, t1, n)), dtype=float))
    return lines


def path_geoms(polylines: list[np.ndarray], line_width: float = 3.0,
               rgba: tuple[float, float, float, float] = PATH_RGBA) -> list[dict[str, Any]]:
    """Line segments along each polyline, ``line_width`` pixels wide, as Gymnasium ``add_marker`` dicts.

    Lines, not capsules: with software OpenGL (Mesa's EGL) 400 capsules make a frame 5× slower, lines
    cost nothing measurable.
    """
    if not (math.isfinite(line_width) and line_width > 0):
        raise ValueError(f"line_width must be a positive number of pixels, got {line_width!r}")
    rgba = np.asarray(rgba, dtype=float)
    if rgba.shape != (4,) or not ((rgba >= 0) & (rgba <= 1)).all():
        raise ValueError(f"rgba must be 4 numbers in [0, 1], got {rgba.tolist()}")
    geoms = []
    for line in polylines:
        line = np.asarray(line, dtype=float)
        if line.ndim != 2 or line.shape[1] != 3 or not np.isfinite(line).all():
            raise ValueError(f"a polyline must be a finite (N, 3) array of points, got shape {line.shape}")
        for p0, p1 in zip(line[:-1], line[1:], strict=True):
            d = p1 - p0
            length = float(np.linalg.norm(d))
            if length < 1e-9:
                continue
            # a MuJoCo line runs from pos along the frame's z axis for size[2]; size[0] is its width
            geoms.append({"type": mujoco.mjtGeom.mjGEOM_LINE, "size": np.array([line_width, line_width, length]),
                          "pos": p0.copy(), "mat": _z_along(d / length).ravel(), "rgba": rgba})
    if len(geoms) > _MAX_PATH_GEOMS:
        raise ValueError(f"{len(geoms)} path segments do not fit in the scene (at most {_MAX_PATH_GEOMS}); "
                         "sample the path with fewer points")
    return geoms


def show_reference_path(env: gym.Env, n_points: int = 400, line_width: float = 3.0,
                        rgba: tuple[float, float, float, float] = PATH_RGBA) -> int:
    """Draw the task's reference path (see :func:`reference_path`) in every later render of ``env``.

    Visual only: nothing is added to the model. Returns the number of geoms drawn.
    """
    u = _youbot(env)
    u.render_geoms = path_geoms(reference_path(u, n_points), line_width, rgba)
    return len(u.render_geoms)


def hide_reference_path(env: gym.Env) -> None:
    """Stop drawing the reference path (undoes :func:`show_reference_path`)."""
    _youbot(env).render_geoms = ()


# ----------------------------------------------------------------------------- recording
@dataclass
class VideoInfo:
    """What :func:`record_video` wrote."""

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    """Frames per second of the file: the env's control rate over a whole number of steps per frame,
    so the video plays in real time."""
    episodes: int
    steps: int
    """Env steps taken, over all episodes."""


def record_video(env: gym.Env, policy: Callable[[np.ndarray], Any], path: str | Path, *, episodes: int = 1,
                 seed: int | None = None, fps: float = 20.0, max_steps: int | None = None,
                 show_path: bool = True, quality: float = 7.0) -> VideoInfo:
    """Roll ``policy`` (observation → action) out in ``env`` and write the frames to ``path``.

    Args:
        env: made with ``render_mode="rgb_array"``; any wrappers (the policy sees the outer observation).
        policy: called on each observation; its action goes to ``env.step``.
        path: ``.mp4`` (H.264, needs imageio-ffmpeg) or ``.gif``; parent folders are created.
        episodes: episodes recorded one after the other into the file.
        seed: reset seed of the first episode (episode i gets seed + i); None leaves the env's RNG alone.
        fps: wanted frame rate (Hz), at most the env's control rate; a frame is kept every
            round(control rate / fps) steps, plus the first frame of each episode.
        max_steps: end each episode after this many steps (None: when the env ends it).
        show_path: draw the reference path (:func:`show_reference_path`, left on afterwards); needs an
            omni_gym env.
        quality: MP4 quality, 0 (smallest file) to 10 (best), imageio-ffmpeg's scale.

    Raises:
        ValueError: bad arguments (render mode, episodes, fps, max_steps, file suffix).
        RuntimeError: no OpenGL backend to render with, or no MP4 encoder.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video file must end in .mp4 or .gif, got {path.name!r}")
    if env.render_mode != "rgb_array":
        raise ValueError(f"record_video needs an env made with render_mode='rgb_array', not {env.render_mode!r}")
    if not (isinstance(episodes, (int, np.integer)) and episodes >= 1):
        raise ValueError(f"episodes must be an integer ≥ 1, got {episodes!r}")
    if max_steps is not None and not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps must be None or an integer ≥ 1, got {max_steps!r}")
    control_rate = float(env.metadata.get("render_fps") or fps)
    if not (math.isfinite(fps) and 0 < fps):
        raise ValueError(f"fps must be a positive frame rate in Hz, got {fps!r}")
    every = max(1, round(control_rate / fps))
    if not (math.isfinite(quality) and 0 <= quality <= 10):
        raise ValueError(f"quality must be in [0, 10], got {quality!r}")
    if suffix == ".mp4":
        _check_mp4_encoder()
    if show_path:
        show_reference_path(env)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = _Writer(path, control_rate / every, quality)
    steps, first = 0, True
    try:
        for ep in range(episodes):
            def first_frame(obs, info, first=first) -> None:
                writer.add(_render(env) if first else env.render())

            def frame(k, obs, reward, info) -> None:
                if k % every == 0:
                    writer.add(env.render())

            steps += run_episode(env, policy, seed=None if seed is None else seed + ep, on_reset=first_frame,
                                 on_step=frame, max_steps=max_steps).steps
            first = False
    finally:
        writer.close()
    return VideoInfo(path, writer.frames, writer.width, writer.height, control_rate / every, episodes, steps)


def check_render_backend(mp4: bool = False) -> str:
    """Render one tiny offscreen frame the way the envs do; return the backend's name (``MUJOCO_GL``).

    Raises RuntimeError with what to set when no OpenGL backend works (or, with ``mp4``, when no MP4
    encoder is installed), so a long evaluation fails at its start rather than at its first video.
    """
    from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

    if mp4:
        _check_mp4_encoder()

    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    renderer = None
    try:
        renderer = MujocoRenderer(model, data, width=16, height=16, camera_id=-1)
        frame = renderer.render("rgb_array")
    except Exception as err:  # PyOpenGL, EGL and Gymnasium raise many types for a missing backend
        raise RuntimeError(_backend_message(err)) from err
    finally:
        if renderer is not None:
            renderer.close()
    if frame is None or frame.shape != (16, 16, 3):
        raise RuntimeError(f"offscreen rendering returned {None if frame is None else frame.shape}; {_BACKEND_HINT}")
    return os.environ.get("MUJOCO_GL", "auto")


# ----------------------------------------------------------------------------- helpers
def _youbot(env: gym.Env) -> YoubotEnv:
    u = env.unwrapped
    if not isinstance(u, YoubotEnv):
        raise TypeError(f"the reference path is drawn in omni_gym envs only, not in {type(u).__name__}")
    return u


def _check_mp4_encoder() -> None:
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RuntimeError("writing MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg, part of omni_gym's "
                           "'render' extra); or write a .gif")


def _z_along(z: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third column (the line's direction) is the unit vector z."""
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _backend_message(err: BaseException) -> str:
    backend = os.environ.get("MUJOCO_GL")
    return (f"cannot render offscreen with MUJOCO_GL={backend!r} ({type(err).__name__}: {err}); {_BACKEND_HINT}")


def _render(env: gym.Env) -> np.ndarray:
    """The first frame, with a clear error when rendering itself is impossible."""
    try:
        frame = env.render()
    except Exception as err:  # PyOpenGL, EGL and Gymnasium raise many types for a missing backend
        raise RuntimeError(_backend_message(err)) from err
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3:
        raise RuntimeError(f"env.render() gave {type(frame).__name__}, not an RGB frame (H, W, 3)")
    return frame


class _Writer:
    """MP4 frames go to ffmpeg as they come; a GIF's frames are kept and written at the end."""

    def __init__(self, path: Path, fps: float, quality: float) -> None:
        self.path, self.fps, self.quality = path, fps, quality
        self.frames, self.width, self.height = 0, 0, 0
        self._gif: list[np.ndarray] = []
        self._mp4 = None

    def add(self, frame: np.ndarray) -> None:
        if self.frames == 0:
            self.height, self.width = frame.shape[:2]
            if self.path.suffix.lower() == ".mp4":
                import imageio.v2 as iio2

                # 16-pixel macro blocks suit H.264; other sizes are padded by ffmpeg (with a warning)
                self._mp4 = iio2.get_writer(self.path, format="FFMPEG", mode="I", fps=self.fps, codec="libx264",
                                            quality=self.quality, macro_block_size=16, ffmpeg_log_level="error")
        if self._mp4 is not None:
            self._mp4.append_data(frame)
        else:
            self._gif.append(frame)
        self.frames += 1

    def close(self) -> None:
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        elif self._gif:
            import imageio.v3 as iio

            # GIF frame times are in ms (rounded to 10 ms by most viewers); loop=0: forever
            iio.imwrite(self.path, np.stack(self._gif), extension=".gif", plugin="pillow",
                        duration=1000.0 / self.fps, loop=0)
            self._gif = []
