"""Shared machinery of the youBot environments: action mapping, stepping, rendering, bad input.

Each environment (one per file, as in Gymnasium's MuJoCo envs) subclasses :class:`YoubotEnv` and adds
its task, observation and reward. The action goes through one path:

``"wrench"`` mode (default)
    normalised action → generalized base force F = a ⊙ F_max (Fx, Fy in N, Mz in N·m) and arm
    torques τ_q = a ⊙ τ_q,max → wheel torques τ_m = J_b⁺ F (eq. 34) → if any |τ_m,i| exceeds the wheel
    limit, τ_m is scaled down as a whole (keeping the wrench's direction; ``info["action_clipped"]``,
    ``info["torque_scale"]``) → plant.
``"wheel_torque"`` mode
    normalised action → wheel torques τ_m = a ⊙ τ_max (and arm torques) → plant.

F_max is what the wheels can deliver along each axis alone: 4·τ_max/r for Fx and Fy, and
4·τ_max·(a+b)/r for Mz. ``info["generalized_force"]`` is what was actually applied: J_b τ_m and τ_q.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from omni_gym._checks import as_real_array, check_number
from omni_gym.envs.mismatch import Mismatch
from omni_gym.plant import YoubotPlant
from omni_gym.robot.mjcf import WHEEL_MODELS
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["ACTION_MODES", "MAX_RESET_NOISE_SCALE", "OBS_BOUND", "PHYSICS_DT_RANGE", "YoubotEnv", "reward_weights"]

ACTION_MODES = ("wrench", "wheel_torque")

OBS_BOUND = 1.0e4
"""Every observation entry lies in [−OBS_BOUND, OBS_BOUND] (SI units); beyond it the state counts as
diverged. Finite bounds keep Gymnasium's and SB3's checkers quiet; real values are far inside."""

PHYSICS_DT_RANGE = (1.0e-5, 0.01)
"""Accepted ``physics_dt`` (s); the default is 0.002 s. Up to 0.01 s the baseline tracks the vehicle's path
on the rollers plant as at the default (mean position error over 5 s: 0.046 m at 0.002 s, 0.051 m at
0.01 s), beyond it the roller contacts are resolved too coarsely (0.078 m at 0.02 s, 0.44 m at 0.04 s).
Below 1e-5 s the rollers plant's settling at construction (0.2 s of simulated time) takes over 20 000
steps (1e-300 never ended)."""

MAX_RESET_NOISE_SCALE = 1.0
"""Largest ``reset_noise_scale``: ±1 m on x, y and ±1 rad on ψ and the joints, far beyond any sensible
start, and keeps the reset observation well inside ±OBS_BOUND."""

DEFAULT_CAMERA_CONFIG = {"distance": 4.0, "elevation": -30.0, "azimuth": 135.0, "lookat": np.zeros(3)}


def reward_weights(position_weight: Any, orientation_weight: Any, effort_weight: Any,
                   tracking_reward_start: Any) -> tuple[float, float, float, float]:
    """The reward arguments checked: finite weights (any sign), tracking_reward_start ≥ 0 (inf: never)."""
    return (check_number("position_weight", position_weight), check_number("orientation_weight", orientation_weight),
            check_number("effort_weight", effort_weight),
            check_number("tracking_reward_start", tracking_reward_start, low=0.0, allow_inf=True, unit="s"))


def add_render_geoms(renderer: Any, render_mode: str, geoms: Sequence[dict[str, Any]]) -> None:
    """Add visual-only geoms to the next frame of a Gymnasium ``MujocoRenderer`` (its viewer drops its
    markers after each frame, so this goes before every render)."""
    if geoms:
        viewer = renderer._get_viewer(render_mode)
        for geom in geoms:
            viewer.add_marker(**geom)


class YoubotEnv(gym.Env, abc.ABC):
    """Base class: a :class:`YoubotPlant`, the action path above, rendering and input checks.

    Subclasses set ``self.observation_space`` and implement ``_reset_task``, ``_observe`` and
    ``_task_step`` (reward terms and info of the new state).
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 100}

    def __init__(
        self,
        *,
        arm: str,
        wheel_model: str = "rollers",
        action_mode: str = "wrench",
        frame_skip: int = 5,
        physics_dt: float = 0.002,
        episode_duration: float = 30.0,
        reset_noise_scale: float = 0.01,
        divergence_penalty: float = 100.0,
        params: YoubotParams = DEFAULT_PARAMS,
        reference_markers: int = 1,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str | None = "track",
        **mismatch: Any,
    ) -> None:
        if wheel_model not in WHEEL_MODELS:
            raise ValueError(f"unknown wheel_model {wheel_model!r}; valid: {', '.join(WHEEL_MODELS)}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; valid: {', '.join(ACTION_MODES)}")
        if isinstance(frame_skip, bool) or not (isinstance(frame_skip, (int, np.integer)) and frame_skip >= 1):
            raise ValueError(f"frame_skip must be an integer ≥ 1, got {frame_skip!r}")
        physics_dt = check_number("physics_dt", physics_dt, low=PHYSICS_DT_RANGE[0], high=PHYSICS_DT_RANGE[1],
                                  unit="s")
        episode_duration = check_number("episode_duration", episode_duration, low=0.0, low_open=True,
                                        allow_inf=True, unit="s")
        reset_noise_scale = check_number("reset_noise_scale", reset_noise_scale, low=0.0,
                                         high=MAX_RESET_NOISE_SCALE)
        divergence_penalty = check_number("divergence_penalty", divergence_penalty)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.wheel_model = wheel_model
        self.action_mode = action_mode
        self.frame_skip = int(frame_skip)
        self.episode_duration = float(episode_duration)
        self.reset_noise_scale = float(reset_noise_scale)
        self.divergence_penalty = float(divergence_penalty)
        self.params = dataclasses.replace(params, timestep=float(physics_dt))
        self.plant = YoubotPlant(self.params, wheel_model, arm, reference_markers=reference_markers)
        self.model, self.data = self.plant.model, self.plant.data
        self.dt = self.frame_skip * self.plant.dt
        # at least 1: Gymnasium's render checker and video writers need a positive rate (dt > 0.67 s gives 1)
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.dt)))}

        b = self.params.base
        tau_max = b.wheel_torque_limit
        self.n_arm = self.plant.n_arm
        lever = abs(b.wheel_positions[0][0]) + abs(b.wheel_positions[0][1])
        self.wrench_scale = np.array([4 * tau_max / b.wheel_radius, 4 * tau_max / b.wheel_radius,
                                      4 * tau_max * lever / b.wheel_radius])
        """F_max: (Fx, Fy, Mz) of action ±1 in wrench mode (N, N, N·m)."""
        arm_scale = self.plant.arm_torque_limits
        if action_mode == "wrench":
            self.action_scale = np.concatenate([self.wrench_scale, arm_scale])
        else:
            self.action_scale = np.concatenate([np.full(4, tau_max), arm_scale])
        self.mismatch = Mismatch.from_kwargs(mismatch, has_arm=self.n_arm > 0)
        self.scenario: dict[str, Any] = {}
        self._delay_buffer: list[np.ndarray] = []
        self._encoder_prev: np.ndarray | None = None
        self._encoder_res = None
        if self.mismatch.encoder_counts:
            gears = [b.wheel_gear_ratio] * 4 + [j.gear for j in self.params.arm.joints[: self.n_arm]]
            self._encoder_res = 2 * np.pi / (self.mismatch.encoder_counts * np.asarray(gears))
        self._jb_pinv = self.plant.mapping.J_b_pinv
        self._jb = self.plant.mapping.J_b
        n_act = self.action_scale.size
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)

        self.render_mode = render_mode
        self.width, self.height, self.camera_name = width, height, camera_name
        self._renderer = None
        self._mocap = [self.model.body(f"ref_{k}").mocapid[0] for k in range(reference_markers)]
        self._last_obs: np.ndarray | None = None
        self._elapsed = 0.0

    # ------------------------------------------------------------------ action path
    def _check_action(self, action: Any) -> np.ndarray:
        a = as_real_array(action, "action", self.action_space.shape)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"action has non-finite entries at indices {bad}: {a[bad].tolist()}")
        return a

    def _apply_action(self, action: np.ndarray) -> dict[str, Any]:
        """Map a normalised action to wheel and arm torques and command the plant."""
        a = np.minimum(np.maximum(action, -1.0), 1.0)
        clipped = bool((a != action).any())
        cmd = a * self.action_scale
        scale = 1.0
        bounds = self.plant.wheel_torque_bounds()
        if self.action_mode == "wrench":
            tau = self._jb_pinv @ cmd[:3]
            # scale the four torques together into what the motors can give now (±τ_max and the
            # back-EMF envelope), which keeps the direction of the wrench
            for t, low, high in zip(tau.tolist(), bounds[0].tolist(), bounds[1].tolist(), strict=True):
                if t > high:  # high ≥ 0, so t > 0
                    scale = min(scale, high / t)
                elif t < low:  # low ≤ 0, so t < 0
                    scale = min(scale, low / t)
            if scale < 1.0:
                tau = tau * scale
                clipped = True
            arm = cmd[3:]
        else:
            tau = cmd[:4]
            arm = cmd[4:]
        self.plant.set_torques(tau, arm if self.n_arm else None, bounds)
        clipped = clipped or self.plant.wheel_clipped  # per-wheel clipping by the motor envelope
        tau = self.plant.applied_wheel_torques()  # what the motors deliver (motor_strength included)
        return {"wheel_torques": tau, "arm_torques": arm, "action_clipped": clipped, "torque_scale": scale,
                "clipped_action": a}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode: robot near the start pose, a new scenario draw, the task's first reference."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; this environment takes none")
        noise = self.reset_noise_scale
        rng = self.np_random
        pose = rng.uniform(-noise, noise, size=3)
        arm_q = None
        if self.n_arm:
            arm_q = np.asarray(self.params.arm.home_q) + rng.uniform(-noise, noise, size=self.n_arm)
        self.scenario = self.mismatch.draw(rng, self.n_arm)
        # before the reset: changing a mass recomputes the model's constants (mj_setConst), which
        # overwrites the state
        self.mismatch.apply(self.plant, self.scenario, self.params.contact.friction)
        self.plant.reset(pose, arm_q)
        self._delay_buffer = [np.zeros(self.action_space.shape) for _ in range(self.scenario["action_delay"])]
        self._elapsed = 0.0
        self._encoder_prev = None
        self._reset_task()
        obs = self._observe()
        self._last_obs = obs
        idle = {"wheel_torques": np.zeros(4), "arm_torques": np.zeros(self.n_arm), "action_clipped": False,
                "torque_scale": 1.0, "clipped_action": np.zeros(self.action_space.shape)}
        self._last_info = self._step_info(obs, idle)[1]
        info = {**self._last_info, "scenario": dict(self.scenario)}
        return obs, info

    def _step_info(self, obs: np.ndarray, applied: dict[str, Any]) -> tuple[float, dict[str, Any]]:
        rewards, info = self._task_step(obs, applied)
        info.update(rewards)
        info["reward_divergence"] = 0.0
        info["diverged"] = False
        info.update(applied)
        info["generalized_force"] = np.concatenate([self._jb @ applied["wheel_torques"], applied["arm_torques"]])
        return float(sum(rewards.values())), info

    def step(self, action: Any):
        """Apply one normalised action for ``frame_skip`` physics steps; see the class docstring."""
        a = self._check_action(action)
        if self._delay_buffer:
            self._delay_buffer.append(a.copy())  # the caller may reuse its array
            a = self._delay_buffer.pop(0)
        applied = self._apply_action(a)
        healthy = self.plant.step(self.frame_skip)
        self._elapsed += self.dt
        truncated = self._elapsed >= self.episode_duration - 1e-9
        if healthy:
            obs = self._observe()
            healthy = bool(np.abs(obs).max() <= OBS_BOUND)
        if not healthy:
            # keep the last finite observation and info; the episode ends here
            info = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self._last_info.items()}
            info.update(applied)
            info["generalized_force"] = np.concatenate([self._jb @ applied["wheel_torques"], applied["arm_torques"]])
            info.update({k: 0.0 for k in self._reward_keys})
            info.update(diverged=True, reward_divergence=-self.divergence_penalty, time=self._elapsed)
            return self._last_obs.copy(), -self.divergence_penalty, True, False, info
        reward, info = self._step_info(obs, applied)
        self._last_obs = obs
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, truncated, info

    # ------------------------------------------------------------------ sensing
    def _measure(self, planar: tuple[float, ...], joints: np.ndarray, joint_rates: np.ndarray,
                 wheel_rates: np.ndarray) -> tuple[tuple[float, ...], np.ndarray, np.ndarray, np.ndarray]:
        """What the robot's sensors report: the true state, or with ``encoder_counts`` the wheel and
        joint angles quantised at the motor (rates by differencing over the control period), and
        with ``obs_noise_std`` Gaussian noise on every entry."""
        mm = self.mismatch
        if self._encoder_res is not None:
            res = self._encoder_res
            angles = np.concatenate([self._wheel_angle_estimate(wheel_rates), joints])
            counts = np.floor(angles / res) * res
            prev = self._encoder_prev if self._encoder_prev is not None else counts
            rates = (counts - prev) / self.dt
            self._encoder_prev = counts
            wheel_rates, joints = rates[:4], counts[4:]
            joint_rates = rates[4:] if self._elapsed > 0 else joint_rates * 0.0
            if self._elapsed == 0:
                wheel_rates = wheel_rates * 0.0
        if mm.obs_noise_std > 0:
            rng, std = self.np_random, mm.obs_noise_std
            planar = tuple((np.asarray(planar) + rng.normal(0.0, std, 6)).tolist())
            joints = joints + rng.normal(0.0, std, joints.shape)
            joint_rates = joint_rates + rng.normal(0.0, std, joint_rates.shape)
            wheel_rates = wheel_rates + rng.normal(0.0, std, 4)
        return planar, joints, joint_rates, wheel_rates

    def _wheel_angle_estimate(self, wheel_rates: np.ndarray) -> np.ndarray:
        if not self.plant.ideal:
            return self.plant.wheel_positions()
        # the ideal model has no wheel joints: integrate J_bᵀ ν
        if self._elapsed == 0 or not hasattr(self, "_ideal_wheel_angles"):
            self._ideal_wheel_angles = np.zeros(4)
        else:
            self._ideal_wheel_angles = self._ideal_wheel_angles + wheel_rates * self.dt
        return self._ideal_wheel_angles

    # ------------------------------------------------------------------ subclass hooks
    _reward_keys: tuple[str, ...] = ()
    """Names of the ``reward_*`` terms the task reports (zeroed when the simulation diverges)."""

    @abc.abstractmethod
    def _reset_task(self) -> None:
        """Reset the task's own state (reference stage) after the plant was reset."""

    @abc.abstractmethod
    def _observe(self) -> np.ndarray:
        """The observation of the current state (also caches the reference of this instant)."""

    @abc.abstractmethod
    def _task_step(self, obs: np.ndarray, applied: dict[str, Any]) -> tuple[dict[str, float], dict[str, Any]]:
        """Reward terms ``{"reward_*": value}`` and task info for the state just observed (``obs``);
        ``applied`` is the action path's output (``clipped_action``, ``wheel_torques``...)."""

    def _marker_positions(self) -> list[np.ndarray]:
        return []

    # ------------------------------------------------------------------ rendering
    render_geoms: Sequence[dict[str, Any]] = ()
    """Visual-only geoms added to the scene at every :meth:`render` (not to the model: physics is
    untouched), as keyword dicts of Gymnasium's ``add_marker`` (``type``, ``size``, ``pos``, ``mat``,
    ``rgba``). :func:`omni_gym.video.show_reference_path` sets them to draw the reference path."""

    def _update_markers(self) -> None:
        for mocap, pos in zip(self._mocap, self._marker_positions(), strict=False):
            self.data.mocap_pos[mocap] = pos

    def _observation_space(self, n: int) -> spaces.Box:
        return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n,), dtype=np.float64)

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
        self._update_markers()
        mujoco.mj_kinematics(self.model, self.data)  # place the reference markers just moved
        add_render_geoms(self._renderer, self.render_mode, self.render_geoms)
        return self._renderer.render(self.render_mode)

    def close(self) -> None:
        """Close the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
