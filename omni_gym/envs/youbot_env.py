"""The single environment: a thin N = 1 adapter over the env core (:mod:`omni_gym.envs.core`).

Each environment (one per file, as in Gymnasium's MuJoCo envs) is a :class:`YoubotEnv` whose
``core_class`` is its task over N robots. The single env runs that core with N = 1 on one ``MjData``
(``env.unwrapped.data``, live, as in Gymnasium's MuJoCo envs), turns the row of arrays it returns into
an observation, a float reward and an info dict of scalars and arrays, and renders. The action path,
the sensing model, the mismatch and the task live in the core, written once for the single and the
vector envs.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from omni_gym._checks import checked_actions
from omni_gym.envs.core import (  # noqa: F401  (re-exported: where users found them)
    ACTION_MODES,
    MAX_RESET_NOISE_SCALE,
    OBS_BOUND,
    PHYSICS_DT_RANGE,
    YoubotCore,
    core_attribute,
    reward_weights,
)

__all__ = ["ACTION_MODES", "MAX_RESET_NOISE_SCALE", "OBS_BOUND", "PHYSICS_DT_RANGE", "YoubotEnv", "reward_weights"]

DEFAULT_CAMERA_CONFIG = {"distance": 4.0, "elevation": -30.0, "azimuth": 135.0, "lookat": np.zeros(3)}
_ROW = np.arange(1)


def add_render_geoms(renderer: Any, render_mode: str, geoms: Sequence[dict[str, Any]]) -> None:
    """Add visual-only geoms to the next frame of a Gymnasium ``MujocoRenderer`` (its viewer drops its
    markers after each frame, so this goes before every render)."""
    if geoms:
        viewer = renderer._get_viewer(render_mode)
        for geom in geoms:
            viewer.add_marker(**geom)


MAX_FRAME_SIZE = 8192
"""Largest ``width`` and ``height`` of a rendered frame (pixels)."""


def check_render_mode(render_mode: Any, modes: Sequence[str]) -> None:
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"unknown render_mode {render_mode!r}; valid: {list(modes)}")


def check_render_args(width: Any, height: Any, camera_name: Any, model: mujoco.MjModel) -> None:
    """Frame size and camera checked at construction, not at the first render."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= MAX_FRAME_SIZE:
            raise ValueError(f"{name} must be an integer from 1 to {MAX_FRAME_SIZE} pixels, got {v!r}")
    if camera_name is not None:
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if camera_name not in cameras:
            raise ValueError(f"unknown camera_name {camera_name!r}; the model's cameras: {cameras} (or None: "
                             "the free camera)")


class YoubotEnv(gym.Env):
    """A youBot env: its ``core_class`` at N = 1 (see the module docstring).

    Attributes of the core that are not the env's own (``plant``, ``params``, ``mismatch``, ``task``,
    ``action_scale``, the reward weights...) read through: ``env.unwrapped.position_weight`` is the
    core's.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 100}
    core_class: type[YoubotCore]

    def __init__(self, *, render_mode: str | None = None, width: int = 640, height: int = 480,
                 camera_name: str | None = "track", **kwargs: Any) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.core = core = self.core_class(1, backend="data", **kwargs)
        check_render_args(width, height, camera_name, core.model)
        self.plant, self.model, self.data = core.plant, core.model, core.physics.data
        self.dt, self.frame_skip = core.dt, core.frame_skip
        self.action_space, self.observation_space = core.action_space, core.observation_space
        self.observation_structure = core.observation_structure
        # at least 1: Gymnasium's render checker and video writers need a positive rate (dt > 0.67 s gives 1)
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.dt)))}
        self.scenario: dict[str, Any] = {}
        """The mismatch drawn for the current episode."""
        self.render_mode = render_mode
        self.width, self.height, self.camera_name = width, height, camera_name
        self._renderer = None
        self._mocap = self.model.body("ref_0").mocapid[0]
        self._started = False
        self._terminated = False

    def __getattr__(self, name: str) -> Any:
        return core_attribute(self, name)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode: robot near the start pose, a new scenario draw, the task's first reference."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; this environment takes none")
        self.core.rngs[0] = self.np_random
        obs, _ = self.core.reset(_ROW)
        self.scenario = self.core.scenarios[0]
        self._started, self._terminated = True, False
        return obs[0], {**self.core.info.row(0), "scenario": dict(self.scenario)}

    def step(self, action: Any):
        """Apply one normalised action for ``frame_skip`` physics steps (the core's action path)."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._terminated:  # the simulation diverged: MuJoCo has reset it, the episode is over
            raise gym.error.ResetNeeded("the episode terminated (the simulation diverged): call reset() before "
                                        "stepping again")
        core = self.core
        a = checked_actions(action, "action", self.action_space.shape)[None]
        obs, reward, terminated, truncated, _ = core.step(a, copy=False)  # the core's buffers: row 0 copied out
        self._terminated = bool(terminated[0])
        if self.render_mode == "human":
            self.render()
        return obs[0].copy(), float(reward[0]), self._terminated, bool(truncated[0]), core.info.row(0)

    # ------------------------------------------------------------------ rendering
    render_geoms: Sequence[dict[str, Any]] = ()
    """Visual-only geoms added to the scene at every :meth:`render` (not to the model: physics is
    untouched), as keyword dicts of Gymnasium's ``add_marker`` (``type``, ``size``, ``pos``, ``mat``,
    ``rgba``). :func:`omni_gym.video.show_reference_path` sets them to draw the reference path."""

    def render(self):
        """A frame of ``render_mode`` (rgb_array, depth_array or a window for human)."""
        if self.render_mode == "human" and sys.platform.startswith("linux") and not os.environ.get("DISPLAY") \
                and not os.environ.get("WAYLAND_DISPLAY"):
            raise RuntimeError("render_mode='human' needs a display (DISPLAY is not set); on a headless "
                               "machine use render_mode='rgb_array' with MUJOCO_GL=egl or osmesa")
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to gymnasium.make")
            return None
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._renderer = MujocoRenderer(self.model, self.data, DEFAULT_CAMERA_CONFIG, self.width,
                                            self.height, camera_name=self.camera_name)
        if self._started:
            self.data.mocap_pos[self._mocap] = self.core.marker_position(0)
        mujoco.mj_kinematics(self.model, self.data)  # place the reference marker just moved
        add_render_geoms(self._renderer, self.render_mode, self.render_geoms)
        return self._renderer.render(self.render_mode)

    def close(self) -> None:
        """Close the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
