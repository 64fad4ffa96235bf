"""Headless videos (omni_gym.video) and ``baselines.evaluate --video``: files, frame sizes, the drawn
reference path, physics untouched, and clear errors. Needs an offscreen backend (MUJOCO_GL=egl)."""

from __future__ import annotations

import importlib.util
import math
import os

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

import omni_gym
from baselines import evaluate
from omni_gym.video import (
    VideoInfo,
    check_render_backend,
    hide_reference_path,
    path_geoms,
    record_video,
    reference_path,
    show_reference_path,
)
from omni_gym.wrappers import ResidualWrapper

BASE, WHOLE_BODY = omni_gym.ENV_IDS
W, H = 192, 144  # multiples of 16: H.264 takes them without padding


def _baseline_env(env_id: str, **kwargs) -> gym.Env:
    """The paper's controller as the env's action (residual wrapper, α = 0): a zero policy tracks."""
    env = gym.make(env_id, render_mode="rgb_array", width=W, height=H, **kwargs)
    return ResidualWrapper(env, alpha=0.0, append_baseline_action=False)


def _zero(env: gym.Env):
    return lambda obs: np.zeros(env.action_space.shape, np.float32)


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_record_mp4_of_each_env(env_id, tmp_path):
    env = _baseline_env(env_id)
    path = tmp_path / "sub" / "clip.mp4"
    info = record_video(env, _zero(env), path, seed=3, fps=20.0, max_steps=20)
    env.close()
    # 100 Hz control, 20 fps: a frame every 5 steps, plus the one at the reset
    assert info == VideoInfo(path, frames=5, width=W, height=H, fps=20.0, episodes=1, steps=20)
    assert path.is_file() and path.stat().st_size > 1000
    frames = iio.imread(path)
    assert frames.shape == (5, H, W, 3)
    assert frames.std() > 10  # a picture, not a blank frame


def test_record_gif_two_episodes(tmp_path):
    env = _baseline_env(BASE, episode_duration=0.1)  # 10 steps per episode
    path = tmp_path / "clip.gif"
    info = record_video(env, _zero(env), path, episodes=2, seed=0, fps=50.0)
    env.close()
    assert (info.frames, info.steps, info.fps) == (12, 20, 50.0)  # per episode: reset + every 2nd of 10 steps
    frames = iio.imread(path)
    assert frames.shape == (12, H, W, 3)
    assert iio.immeta(path)["duration"] == pytest.approx(20, abs=1)  # ms per frame


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_reference_path_changes_pixels_not_physics(env_id):
    drawn, plain = _baseline_env(env_id), _baseline_env(env_id)
    n_geom = drawn.unwrapped.model.ngeom
    assert show_reference_path(drawn) > 100
    assert drawn.unwrapped.model.ngeom == n_geom  # visual only: nothing added to the model
    obs_a, _ = drawn.reset(seed=5)
    obs_b, _ = plain.reset(seed=5)
    with_path = drawn.render()
    hide_reference_path(drawn)
    without = drawn.render()
    show_reference_path(drawn)
    changed = np.abs(with_path.astype(int) - without.astype(int)).sum(axis=2) > 60
    assert changed.mean() > 0.002, "the path changes no pixels"
    # the changed pixels are the path's blue
    assert (with_path[changed][:, 2].astype(int) - with_path[changed][:, 0]).mean() > 60
    # rendering the path every step leaves the episode exactly as without rendering
    act = _zero(drawn)
    for _ in range(10):
        obs_a, *_ = drawn.step(act(obs_a))
        drawn.render()
        obs_b, *_ = plain.step(act(obs_b))
    np.testing.assert_array_equal(obs_a, obs_b)
    drawn.close()
    plain.close()


def test_reference_path_follows_the_tasks():
    env = gym.make(BASE, episode_duration=45.0)
    lemniscate, circle = reference_path(env, n_points=400)
    t = np.linspace(0.0, 4 * math.pi, len(lemniscate))  # one period of the lemniscate is all there is
    np.testing.assert_allclose(lemniscate[:, 0], 2 * np.sin(t / 2), atol=1e-12)
    np.testing.assert_allclose(lemniscate[:, 1], np.sin(t), atol=1e-12)
    np.testing.assert_allclose(np.hypot(circle[:, 0], circle[:, 1]), 1.0, atol=1e-12)
    assert (lemniscate[:, 2] > 0).all() and len(lemniscate) + len(circle) == pytest.approx(400, abs=2)
    # a short episode: only the part of the lemniscate it reaches
    (short,) = reference_path(gym.make(BASE, episode_duration=1.0))
    assert short[-1, :2] == pytest.approx([2 * math.sin(0.5), math.sin(1.0)])

    wb = gym.make(WHOLE_BODY)  # 30 s: the stage-2 lemniscate at the tracking height
    (line,) = reference_path(wb)
    np.testing.assert_allclose(line[:, 2], wb.unwrapped.task.tracking_height)
    assert reference_path(gym.make(WHOLE_BODY, episode_duration=10.0)) == []  # all setpoint: no path
    assert show_reference_path(gym.make(WHOLE_BODY, episode_duration=10.0)) == 0


def test_bad_input_gives_clear_errors(tmp_path, monkeypatch):
    env = _baseline_env(BASE, episode_duration=0.05)
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        record_video(env, _zero(env), tmp_path / "clip.avi")
    with pytest.raises(ValueError, match="fps"):
        record_video(env, _zero(env), tmp_path / "clip.mp4", fps=0.0)
    with pytest.raises(ValueError, match="episodes"):
        record_video(env, _zero(env), tmp_path / "clip.mp4", episodes=0)
    with pytest.raises(ValueError, match="max_steps"):
        record_video(env, _zero(env), tmp_path / "clip.mp4", max_steps=-1)
    with pytest.raises(ValueError, match="quality"):
        record_video(env, _zero(env), tmp_path / "clip.mp4", quality=11)
    with pytest.raises(ValueError, match="n_points"):
        reference_path(env, n_points=1)
    with pytest.raises(ValueError, match="line_width"):
        path_geoms([np.zeros((2, 3))], line_width=0.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        path_geoms([np.zeros((4, 2))])
    no_mode = gym.make(BASE)
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        record_video(no_mode, _zero(no_mode), tmp_path / "clip.mp4")
    with pytest.raises(TypeError, match="omni_gym envs only"):
        show_reference_path(gym.make("Pendulum-v1"))

    find_spec = importlib.util.find_spec
    with monkeypatch.context() as m:  # a machine without the MP4 encoder
        m.setattr(importlib.util, "find_spec",
                  lambda name, *a: None if name == "imageio_ffmpeg" else find_spec(name, *a))
        with pytest.raises(RuntimeError, match="needs imageio-ffmpeg"):
            record_video(env, _zero(env), tmp_path / "clip.mp4")
        with pytest.raises(RuntimeError, match="needs imageio-ffmpeg"):
            check_render_backend(mp4=True)
    assert check_render_backend(mp4=True) == os.environ.get("MUJOCO_GL", "auto")

    def no_backend():
        raise ImportError("libEGL.so.1: cannot open shared object file")

    env.unwrapped.render = no_backend  # what a machine without EGL does at the first frame
    with pytest.raises(RuntimeError, match="MUJOCO_GL=egl .* or MUJOCO_GL=osmesa"):
        record_video(env, _zero(env), tmp_path / "clip.mp4")
    assert not (tmp_path / "clip.mp4").exists()
    env.close()


def test_evaluate_video_option(tmp_path, capsys):
    out = tmp_path / "eval"
    args = ["--env", BASE, "--policies", "baseline", "--scenarios", "nominal", "--episodes", "2", "--workers", "1",
            "--no-plots", "--out", str(out), "--env-kwargs", '{"episode_duration": 0.5, "width": 160, "height": 128}']
    assert evaluate.main([*args, "--video", "-1"]) == 2
    assert "--video must be" in capsys.readouterr().err
    assert evaluate.main([*args, "--video", "1"]) == 0
    videos = sorted((out / "videos").iterdir())
    assert [v.name for v in videos] == ["baseline_nominal_seed1000000.mp4"]  # the first episode only
    assert iio.imread(videos[0]).shape == (11, 128, 160, 3)  # 0.5 s at 20 fps, plus the reset frame
