"""The env core: N ≥ 1 youBots, every layer of the step written once over (N, ·) arrays.

Data flows through one path, for all N robots at once (a single env is a core with N = 1):

``"wrench"`` mode (default)
    normalised action → generalized base force F = a ⊙ F_max (Fx, Fy in N, Mz in N·m) and arm
    torques τ_q = a ⊙ τ_q,max → wheel torques τ_m = J_b⁺ F (eq. 34) → if any τ_m,i leaves what the
    motor gives at its speed (±τ_max and the back-EMF envelope), τ_m is scaled down as a whole
    (keeping the wrench's direction; ``info["action_clipped"]``, ``info["torque_scale"]``) → motor
    strength, envelope → plant.
``"wheel_torque"`` mode
    normalised action → wheel torques τ_m = a ⊙ τ_max (and arm torques) → plant.

F_max is what the wheels can deliver along each axis alone: 4·τ_max/r for Fx and Fy, and
4·τ_max·(a+b)/r for Mz. ``info["generalized_force"]`` is what was actually applied: J_b τ_m and τ_q.

Then the physics (:mod:`omni_gym.physics`: ``mujoco.batch`` for the vector envs, one ``MjData`` for the
single env) advances ``frame_skip`` steps; the sensing model (encoders, observation noise, action
delay) and the task (:class:`BaseTrackingCore`, :class:`WholeBodyCore` in the env files: reference,
errors, observation layout, reward terms) make the observation, reward and info. Per-episode model
mismatch (payload, floor and gearbox friction) lives in per-simulation model fields, motor strengths
in arrays. A simulation whose step raised a bad-state warning, or whose observation left ±OBS_BOUND,
diverged: its episode terminates with the last finite observation and info. A healthy simulation whose
base leaves the square of ±WORLD_HALF_WIDTH is truncated (the edge of the world, not a divergence).

Each row draws its start pose, scenario and observation noise from its own generator (``rngs[i]``),
so that row i of a batch seeded s + i sees what a single env seeded s + i sees.

A step is two kernel calls (:mod:`omni_gym.kernels`) around the physics: :func:`~omni_gym.kernels.act`
(the delayed action and the controls) and the task's fused kernel (the step's outcome, the state, the
observation, the reward terms and info), which read and write (N, ·) buffers that the core allocates
once and binds into two records (:attr:`YoubotCore.buffers` and the task's): a kernel call passes those
two objects, not the arrays. Where Python has a part before the observation (the sensor model's noise,
drawn from each row's generator; a user's reference), the fused kernel runs as its two halves around it
(:func:`~omni_gym.kernels.stepped`, then the sensor model :func:`~omni_gym.kernels.measure` and the
task's ``*_observed``); where only some rows step, the kernels run one by one. The info is :class:`InfoBuffers`: every
info key a view of one float, one bool and one int array. The envs copy out what they hand on: the
single env one row as Python scalars and small arrays, the vector env the arrays.
"""

from __future__ import annotations

import abc
import dataclasses
import os
from typing import Any

import numpy as np
from gymnasium import spaces

from omni_gym import kernels
from omni_gym._checks import check_number, checked_actions
from omni_gym.envs.mismatch import Mismatch
from omni_gym.physics import make_physics
from omni_gym.plant import YoubotPlant, payload_inertia
from omni_gym.robot.mjcf import WHEEL_MODELS
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["ACTION_MODES", "MAX_FRAME_SKIP", "MAX_RESET_NOISE_SCALE", "OBS_BOUND", "PHYSICS_DT_RANGE",
           "WORLD_HALF_WIDTH", "YoubotCore", "reward_weights"]

ACTION_MODES = ("wrench", "wheel_torque")

OBS_BOUND = 1.0e4
"""Every observation entry lies in [−OBS_BOUND, OBS_BOUND] (SI units); beyond it the state counts as
diverged. Finite bounds keep Gymnasium's and SB3's checkers quiet; real values are far inside."""

WORLD_HALF_WIDTH = 5.0e3
"""The base stays within ±WORLD_HALF_WIDTH (m) of the origin in x and y: an episode whose base leaves that
square is truncated there (a healthy robot that drives far is not a divergence), so that the world-frame
entries of the observation and the errors built on them stay well inside ±OBS_BOUND. At the youBot's
top speed (about 0.8 m/s) that is over 1.7 hours of driving in a straight line."""

PHYSICS_DT_RANGE = (1.0e-5, 0.01)
"""Accepted ``physics_dt`` (s); the default is 0.002 s. Up to 0.01 s the baseline tracks the vehicle's path
on the rollers plant as at the default (mean position error over 5 s: 0.046 m at 0.002 s, 0.051 m at
0.01 s), beyond it the roller contacts are resolved too coarsely (0.078 m at 0.02 s, 0.44 m at 0.04 s).
Below 1e-5 s the rollers plant's settling at construction (0.2 s of simulated time) takes over 20 000
steps (1e-300 never ended)."""

MAX_FRAME_SKIP = 1_000_000
"""Largest ``frame_skip``: physics steps per control step (a million steps of 2 ms are 2,000 s of control period)."""

MAX_RESET_NOISE_SCALE = 1.0
"""Largest ``reset_noise_scale``: ±1 m on x, y and ±1 rad on ψ and the joints, far beyond any sensible
start, and keeps the reset observation well inside ±OBS_BOUND."""

COULOMB_SMOOTHING = 0.01
"""Wheel speed (rad/s) over which the ideal plant's gearbox Coulomb friction rises (tanh(ω/0.01)), so that
it does not chatter at rest (the rollers plant has MuJoCo's frictionloss on the hinges)."""


def core_attribute(env: Any, name: str) -> Any:
    """An env's (single or vector) read-through to its core's public attributes (``__getattr__``)."""
    if name.startswith("_") or name == "core":
        raise AttributeError(f"{type(env).__name__!r} object has no attribute {name!r}")
    return getattr(env.core, name)


def reward_weights(position_weight: Any, orientation_weight: Any, effort_weight: Any,
                   tracking_reward_start: Any) -> tuple[float, float, float, float]:
    """The reward arguments checked: finite weights (any sign), tracking_reward_start ≥ 0 (inf: never)."""
    return (check_number("position_weight", position_weight), check_number("orientation_weight", orientation_weight),
            check_number("effort_weight", effort_weight),
            check_number("tracking_reward_start", tracking_reward_start, low=0.0, allow_inf=True, unit="s"))


class InfoBuffers:
    """The info of N rows in three preallocated arrays (float, bool, int) and one view of them per key.

    The step's kernels write into the views; :meth:`copy` hands a caller fresh arrays, :meth:`row` one
    row as Python scalars and arrays. ``spec`` lists (name, width, dtype) in the info's order; width
    None is a (N,) entry, an int w an (N, w) one.
    """

    def __init__(self, n: int, spec: list[tuple[str, int | None, type]]) -> None:
        widths = {float: 0, bool: 0, int: 0}
        self._layout = []
        for name, width, dtype in spec:
            start = widths[dtype]
            widths[dtype] += 1 if width is None else width
            self._layout.append((name, dtype, start, width))
        if any(width is not None and dtype is not float for _, dtype, _, width in self._layout):
            raise ValueError("only float info entries may be arrays")  # (what row() relies on)
        self.arrays = {float: np.zeros((n, widths[float])), bool: np.zeros((n, widths[bool]), dtype=bool),
                       int: np.zeros((n, widths[int]), dtype=np.int64)}
        self.views = {name: self.arrays[dtype][:, start] if width is None else
                      self.arrays[dtype][:, start: start + width] for name, dtype, start, width in self._layout}
        source = {float: 0, bool: 1, int: 2}
        self._row_layout = [(name, source[dtype], start, None if width is None else start + width)
                            for name, dtype, start, width in self._layout]

    def copy(self) -> dict[str, np.ndarray]:
        """Every key as its own contiguous (N, ...) array, which the next step does not touch."""
        return {k: v.copy() for k, v in self.views.items()}

    def take(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """Rows ``ids`` of every key, copied."""
        return {k: v[ids] for k, v in self.views.items()}

    def row(self, i: int) -> dict[str, Any]:
        """Row i: Python scalars for (N,) entries, and for the rest arrays of a copy of the row that
        nothing else holds (one copy, and one ``tolist`` per dtype: a single env's info in a few µs)."""
        f = self.arrays[float][i].copy()
        numbers = (f.tolist(), self.arrays[bool][i].tolist(), self.arrays[int][i].tolist())
        return {name: numbers[k][start] if stop is None else f[start: stop]
                for name, k, start, stop in self._row_layout}

    def save(self, into: InfoBuffers, ids: np.ndarray | None = None) -> None:
        """Copy rows ``ids`` (default every row) into the same rows of ``into``."""
        for k, v in self.arrays.items():
            if ids is None:
                np.copyto(into.arrays[k], v)
            else:
                into.arrays[k][ids] = v[ids]


class YoubotCore(abc.ABC):
    """N youBots of one env kind (see the module docstring); the task subclasses add the observation.

    Args:
        n: number of robots N.
        backend: ``"batch"`` (``mujoco.batch``) or ``"data"`` (one MjData, N = 1).
        nthread: physics threads of the batch backend.
        max_episode_steps: truncate after this many steps too (the vector envs' TimeLimit); None: off.
        arm: ``"joints"`` or ``"fixed"``; the rest as the envs' arguments.
    """

    reward_keys = ("reward_position", "reward_orientation", "reward_effort")
    """Names of the task's ``reward_*`` terms (zeroed when the simulation diverges)."""
    kinematics = False
    """Whether the task reads site poses and body velocities of the new state after each step."""
    env_id: str
    """The registered id of the task's envs (a scenario's per-env overrides are looked up by it)."""
    reference_rows: Any = None
    """The task's per-row references other than the paper's (:class:`omni_gym.references.ReferenceRows`),
    called from Python at each observation; None: the paper's, compiled into the task's kernel."""

    def __init__(self, n: int = 1, *, backend: str = "batch", nthread: int = 1, max_episode_steps: int | None = None,
                 arm: str, wheel_model: str = "rollers", action_mode: str = "wrench", frame_skip: int = 5,
                 physics_dt: float = 0.002, episode_duration: float = 30.0, reset_noise_scale: float = 0.01,
                 divergence_penalty: float = 100.0, params: YoubotParams = DEFAULT_PARAMS,
                 position_weight: float = 1.0, orientation_weight: float = 0.5, effort_weight: float = 0.01,
                 tracking_reward_start: float = 0.0, scenario: str | os.PathLike | None = None,
                 **mismatch: Any) -> None:
        if scenario is not None:  # a shipped scenario by name, or a YAML file: its mismatch arguments
            from omni_gym.config import load_scenario

            if not isinstance(scenario, (str, os.PathLike)):
                raise TypeError(f"scenario must be a scenario name or a path to a YAML file, got {scenario!r}")
            named = load_scenario(scenario, self.env_id)
            clash = sorted(set(named) & set(mismatch))
            if clash:
                raise ValueError(f"{clash} are set by scenario {str(scenario)!r} too; give each in one place")
            mismatch = {**named, **mismatch}
        if wheel_model not in WHEEL_MODELS:
            raise ValueError(f"unknown wheel_model {wheel_model!r}; valid: {', '.join(WHEEL_MODELS)}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; valid: {', '.join(ACTION_MODES)}")
        if isinstance(frame_skip, bool) or not (isinstance(frame_skip, (int, np.integer))
                                                and 1 <= frame_skip <= MAX_FRAME_SKIP):
            raise ValueError(f"frame_skip must be an integer from 1 to {MAX_FRAME_SKIP}, got {frame_skip!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        physics_dt = check_number("physics_dt", physics_dt, low=PHYSICS_DT_RANGE[0], high=PHYSICS_DT_RANGE[1],
                                  unit="s")
        self.episode_duration = check_number("episode_duration", episode_duration, low=0.0, low_open=True,
                                             allow_inf=True, unit="s")
        self.reset_noise_scale = check_number("reset_noise_scale", reset_noise_scale, low=0.0,
                                              high=MAX_RESET_NOISE_SCALE)
        self.divergence_penalty = check_number("divergence_penalty", divergence_penalty)
        self.position_weight, self.orientation_weight, self.effort_weight, self.tracking_reward_start = \
            reward_weights(position_weight, orientation_weight, effort_weight, tracking_reward_start)
        self.n = n = int(n)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.wheel_model, self.action_mode, self.frame_skip = wheel_model, action_mode, int(frame_skip)
        self.params = dataclasses.replace(params, timestep=float(physics_dt))
        self.plant = p = YoubotPlant(self.params, wheel_model, arm, reference_markers=1)
        self.model = p.model
        self.physics = make_physics(p.model, n, backend, nthread, data=p.data if backend == "data" else None)
        """The simulations (:mod:`omni_gym.physics`): the one seam to another physics backend."""
        self.dt = self.frame_skip * p.dt
        self.n_arm = p.n_arm

        b = self.params.base
        tau_max = b.wheel_torque_limit
        lever = abs(b.wheel_positions[0][0]) + abs(b.wheel_positions[0][1])
        self.wrench_scale = np.array([4 * tau_max / b.wheel_radius, 4 * tau_max / b.wheel_radius,
                                      4 * tau_max * lever / b.wheel_radius])
        """F_max: (Fx, Fy, Mz) of action ±1 in wrench mode (N, N, N·m)."""
        arm_scale = p.arm_torque_limits
        if action_mode == "wrench":
            self.action_scale = np.concatenate([self.wrench_scale, arm_scale])
        else:
            self.action_scale = np.concatenate([np.full(4, tau_max), arm_scale])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action_scale.size,), dtype=np.float32)
        self.mismatch = mm = Mismatch.from_kwargs(mismatch, has_arm=self.n_arm > 0, n_arm=self.n_arm)
        self.sensing = mm.obs_noise_std > 0 or mm.encoder_counts is not None
        """Whether the observation is what the sensors report (noise, encoders) rather than the true state."""
        self.encoder_resolution = None
        """The angle (rad) of one encoder count of each wheel and arm joint, at the output; None: no encoders."""
        if mm.encoder_counts:
            gears = [b.wheel_gear_ratio] * 4 + [j.gear for j in self.params.arm.joints[: self.n_arm]]
            self.encoder_resolution = 2 * np.pi / (mm.encoder_counts * np.asarray(gears))
        self._jb, self._jb_t = p.mapping.J_b, np.ascontiguousarray(p.mapping.J_b.T)
        self._jb_pinv = p.mapping.J_b_pinv
        self._inv_no_load = 1.0 / self.params.base.wheel_no_load_speed
        none = np.zeros(0, dtype=np.int64)
        self._wheel_act = none if p.wheel_act is None else p.wheel_act.astype(np.int64)
        self._wrench_act = none if p.wrench_act is None else p.wrench_act.astype(np.int64)
        self._wheel_dof = none if p.wheel_dof is None else p.wheel_dof.astype(np.int64)
        self._arm_qpos, self._arm_dof = p.arm_qpos.astype(np.int64), p.arm_dof.astype(np.int64)
        self._arm_act = p.arm_act.astype(np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * n
        """Each row's generator: its start pose, scenario and observation noise."""
        self.scenarios: list[dict[str, Any]] = [{} for _ in range(n)]
        """Each row's mismatch of the current episode."""

        # per-simulation model fields, only where the scenario can change them
        ph = self.physics
        self._payload_body = p.model.body(f"payload_{mm.payload_location}").id
        self._payload_fields = None
        if mm.payload_mass.high > 0 or any(mm.payload_offset):
            self._payload_fields = (ph.expand("body_mass"), ph.expand("body_ipos"), ph.expand("body_inertia"))
        self._friction = ph.expand("geom_friction") if (mm.floor_friction is not None and not p.ideal) else None
        self._floor_geom = p.model.geom("floor").id
        self._dof_friction = None
        if not p.ideal and (mm.wheel_friction.high > 0 or mm.wheel_viscous_friction.high > 0):
            self._dof_friction = (ph.expand("dof_frictionloss"), ph.expand("dof_damping"))
        self._wheel_strength = np.ones((n, 4))
        self._arm_strength = np.ones((n, self.n_arm))
        self._wheel_coulomb = np.zeros(n)
        self._any_coulomb = False
        self._wheel_damping = np.full(n, b.wheel_damping)
        # the true state at the last observation of each row (:func:`omni_gym.kernels.sense`): the
        # planar state, body twist (the ideal plant's wheel speeds in the next action path), wheel speeds,
        # arm joints and rates; and with sensing what the sensors reported
        self._planar, self._twist_now, self._wheels = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 4))
        self._joints, self._joint_rates = np.zeros((n, self.n_arm)), np.zeros((n, self.n_arm))
        self._measured = tuple(np.zeros_like(a) for a in (self._planar, self._joints, self._joint_rates,
                                                           self._wheels)) if self.sensing else None

        # per-episode state, one row per robot
        self.all_rows = np.arange(n)
        self.elapsed = np.zeros(n)
        """Episode time of each row (s)."""
        self.steps = np.zeros(n, dtype=int)
        self._delay = np.zeros(n, dtype=int)
        self._delay_len = mm.action_delay[1] + 1
        self._delay_buf = np.zeros((n, self._delay_len, self.action_space.shape[0]))
        self._encoder_prev = np.zeros((n, 4 + self.n_arm))
        self._ideal_wheel_angles = np.zeros((n, 4))
        # MuJoCo puts a diverged simulation's time back to 0: any tolerance far below a control period finds
        # that, and one that scales with it stays above the rounding of frame_skip additions of dt
        self._time_tol = 1e-6 * self.dt + 1e-12
        self._healthy, self._truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        self._in_bound, self._reward = np.zeros(n, dtype=bool), np.zeros(n)
        self._none_terminated = np.zeros(n, dtype=bool)
        self._none_terminated.flags.writeable = False
        self._bound: tuple[Any, Any] | None = None  # the step's compiled kernels (_bind_step)
        self.last_obs: np.ndarray | None = None
        self.info: InfoBuffers | None = None
        """The info of the last step or reset (the kernels' output buffers; zero in rows the last step did
        not step, as the step returns it)."""
        self._last_info: InfoBuffers | None = None

    # ------------------------------------------------------------------ task hooks
    observation_structure: dict[str, int]
    observation_space: spaces.Box
    task_info: tuple[tuple[str, int | None, type], ...]
    """The task's own info keys: (name, width (None: one number), dtype), after base_pose and base_twist."""

    step_kernel: Any
    """The task's fused kernel after the physics (:func:`omni_gym.kernels.base_step`, ...), taking
    :attr:`buffers` and :attr:`task_buffers`."""
    observe_kernel: Any
    """The task's observation of some rows (:func:`omni_gym.kernels.base_observe`, ...), taking
    :attr:`buffers`, :attr:`task_buffers` and the rows."""
    observed_kernel: Any
    """The second half of :attr:`step_kernel` where Python has a part before the observation
    (:func:`omni_gym.kernels.base_observed`, ...): every row's observation, the reward terms, the result."""
    task_buffers: Any
    """The task's record of buffers (:class:`omni_gym.kernels.BaseTaskBuffers`, ...), bound once."""

    def _set_observation(self, structure: dict[str, int]) -> None:
        """The observation layout, and the buffers of the observation and the info."""
        self.observation_structure = structure
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(sum(structure.values()),), dtype=np.float64)
        self.last_obs = np.zeros((self.n, self.observation_space.shape[0]))
        self._obs = np.zeros_like(self.last_obs)
        n_act, n_arm = self.action_space.shape[0], self.n_arm
        spec = [("base_pose", 3, float), ("base_twist", 3, float), *self.task_info,
                ("position_error", None, float), ("orientation_error", None, float), ("time", None, float),
                ("reward_position", None, float), ("reward_orientation", None, float),
                ("reward_effort", None, float), ("reward_divergence", None, float), ("diverged", None, bool),
                ("wheel_torques", 4, float), ("arm_torques", n_arm, float), ("action_clipped", None, bool),
                ("torque_scale", None, float), ("clipped_action", n_act, float),
                ("generalized_force", 3 + n_arm, float)]
        self.info, self._last_info = InfoBuffers(self.n, spec), InfoBuffers(self.n, spec)
        self._split = self.sensing or self.reference_rows is not None
        """Whether Python has a part between the physics and the observation (the sensor model's noise draws,
        a user's reference): the step then runs its kernels in two halves around it."""
        p, ph, v, n = self.plant, self.physics, self.info.views, self.n
        self.buffers = kernels.CoreBuffers(
            scale=self.action_scale, wrench=self.action_mode == "wrench", jb_pinv=self._jb_pinv, jb=self._jb,
            ideal=bool(p.ideal), qpos=ph.qpos, qvel=ph.qvel, wheel_dof=self._wheel_dof, twist=self._twist_now,
            limit=float(p.wheel_torque_limit), inv_no_load=float(self._inv_no_load), strength=self._wheel_strength,
            arm_strength=self._arm_strength, arm_limits=np.asarray(p.arm_torque_limits, dtype=float),
            damping=self._wheel_damping, coulomb=self._wheel_coulomb, smoothing=COULOMB_SMOOTHING, ctrl=ph.ctrl,
            wheel_act=self._wheel_act, wrench_act=self._wrench_act, arm_act=self._arm_act, tau_out=v["wheel_torques"],
            arm_out=v["arm_torques"], clipped=v["action_clipped"], torque_scale=v["torque_scale"],
            a_out=v["clipped_action"], delay=self._delay, delay_buf=self._delay_buf, acting=np.zeros((n, n_act)),
            rows=self.all_rows, dt=float(self.dt), steps=self.steps, elapsed=self.elapsed, warnings=ph.warnings,
            bad_before=np.zeros_like(ph.warnings), time=ph.time, t_before=np.zeros(n), tolerance=float(self._time_tol),
            duration=float(self.episode_duration), max_steps=int(self.max_episode_steps or 0), healthy=self._healthy,
            truncated=self._truncated, base_qpos=int(p.base_qpos), base_dof=int(p.base_dof), arm_qpos=self._arm_qpos,
            arm_dof=self._arm_dof, planar=self._planar, wheels=self._wheels, joints=self._joints,
            joint_rates=self._joint_rates, pos_err=v["position_error"], ori_err=v["orientation_error"],
            w_pos=self.position_weight, w_ori=self.orientation_weight, w_eff=self.effort_weight,
            start=self.tracking_reward_start, obs=self._obs, bound=OBS_BOUND, half_width=WORLD_HALF_WIDTH,
            r_pos=v["reward_position"], r_ori=v["reward_orientation"], r_eff=v["reward_effort"],
            r_div=v["reward_divergence"], diverged=v["diverged"], reward=self._reward, force=v["generalized_force"],
            base_pose=v["base_pose"], base_twist=v["base_twist"], time_out=v["time"], in_bound=self._in_bound,
            last_obs=self.last_obs, info_f=self.info.arrays[float], info_b=self.info.arrays[bool],
            info_i=self.info.arrays[int], last_f=self._last_info.arrays[float], last_b=self._last_info.arrays[bool],
            last_i=self._last_info.arrays[int])
        """The buffers and constants of the step's kernels (:class:`omni_gym.kernels.CoreBuffers`), bound once:
        the arrays are the core's own."""
        measured = self._measured or (np.zeros((n, 6)), np.zeros((n, self.n_arm)), np.zeros((n, self.n_arm)),
                                       np.zeros((n, 4)))
        self._noise = np.zeros((n, 6 + 2 * self.n_arm + 4 if self.mismatch.obs_noise_std > 0 else 0))
        self.sensor_buffers = kernels.SensorBuffers(
            encoders=self.encoder_resolution is not None, ideal=bool(p.ideal),
            resolution=np.ones(4 + self.n_arm) if self.encoder_resolution is None else self.encoder_resolution,
            wheel_qpos=np.zeros(4, dtype=np.int64) if p.ideal else p.wheel_qpos.astype(np.int64), qpos=ph.qpos,
            dt=float(self.dt), elapsed=self.elapsed, ideal_angles=self._ideal_wheel_angles, prev=self._encoder_prev,
            noise_std=float(self.mismatch.obs_noise_std), noise=self._noise, planar=self._planar, joints=self._joints,
            joint_rates=self._joint_rates, wheels=self._wheels, m_planar=measured[0], m_joints=measured[1],
            m_joint_rates=measured[2], m_wheels=measured[3])
        """The sensor model's buffers (:class:`omni_gym.kernels.SensorBuffers`), its arrays the core's own."""

    @abc.abstractmethod
    def _reset_task(self, ids: np.ndarray) -> None:
        """Reset the task state of rows ``ids``."""

    @abc.abstractmethod
    def _prepare(self, ids: np.ndarray) -> None:
        """The task's Python part of the observation of rows ``ids``, after :meth:`_sense`: a user's
        reference at the rows' times (:attr:`reference_rows`), whatever the task derives from the
        measured state outside its kernel."""

    def _observe(self, ids: np.ndarray) -> None:
        """The observations of rows ``ids`` at their current state into their rows of ``_obs``, and the
        task's info (its own keys, ``position_error`` and ``orientation_error``: the true errors) into
        :attr:`info`: :meth:`_sense`, :meth:`_prepare`, then the task's :attr:`observe_kernel`."""
        self._sense(ids)
        self._prepare(ids)
        self.observe_kernel(self.buffers, self.task_buffers, ids)

    @abc.abstractmethod
    def marker_position(self, i: int) -> np.ndarray:
        """Where row i's reference marker goes (world frame, m)."""

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """New episodes in rows ``ids`` (their ``rngs`` set): the start pose and scenario drawn, the task
        reset. Returns the observations of every row (the others as last observed) and the info of rows
        ``ids`` ((len(ids), ...) arrays)."""
        p, mm, noise = self.plant, self.mismatch, self.reset_noise_scale
        qpos = np.empty((ids.size, self.model.nq))
        changed_const: list[int] = []
        for row, i in enumerate(ids):
            rng = self.rngs[i]
            pose = rng.uniform(-noise, noise, size=3)
            arm_q = None
            if self.n_arm:
                arm_q = np.asarray(self.params.arm.home_q) + rng.uniform(-noise, noise, size=self.n_arm)
            sc = mm.draw(rng, self.n_arm)
            self.scenarios[i] = sc
            if self._apply_scenario(int(i), sc):
                changed_const.append(int(i))
            qpos[row] = p.initial_qpos(pose, arm_q)
            self._delay[i] = sc["action_delay"]
        if changed_const:  # a new mass: recompute the model's constants (mj_setConst), before the reset
            self.physics.set_const(np.asarray(changed_const))
        if ids.size:
            self.physics.reset(ids, qpos)
        self.elapsed[ids] = 0.0
        self.steps[ids] = 0
        self._delay_buf[ids] = 0.0
        self._reset_task(ids)
        with np.errstate(all="ignore"):  # (a user reference's at() may warn)
            self._observe(ids)
        v = self.info.views  # no torques applied yet
        v["wheel_torques"][ids], v["arm_torques"][ids], v["clipped_action"][ids] = 0.0, 0.0, 0.0
        v["action_clipped"][ids], v["torque_scale"][ids] = False, 1.0
        kernels.terms(self.buffers, ids)  # the reward terms and the common info
        self.last_obs[ids] = self._obs[ids]
        self.info.save(self._last_info, ids)
        return self.last_obs.copy(), self.info.take(ids)

    def set_scenario(self, ids: np.ndarray, scenarios: list[dict[str, Any]]) -> None:
        """Give rows ``ids`` the mismatch values ``scenarios`` (one dict each, as ``info["scenario"]`` reports
        them) instead of a draw, from their next step on; their state is kept. What a fit of the model to
        a log (:mod:`omni_gym.identify`) evaluates its candidates with. A value whose model field the env
        did not set up (its argument was left at the default, e.g. no ``payload_mass`` range) is an error."""
        ids = np.asarray(ids, dtype=int)
        if len(scenarios) != ids.size:
            raise ValueError(f"{ids.size} rows but {len(scenarios)} scenarios")
        changed = []
        for i, given in zip(ids.tolist(), scenarios, strict=True):
            nominal = {"payload_mass": 0.0, "payload_offset": self.mismatch.payload_offset, "floor_friction": None,
                       "wheel_friction": 0.0, "wheel_viscous_friction": 0.0, "motor_strength": 1.0,
                       "action_delay": 0}
            unknown = sorted(set(given) - set(nominal))
            if unknown:
                raise ValueError(f"unknown scenario values {unknown}; valid: {', '.join(nominal)}")
            sc = {**nominal, **given}
            if sc["floor_friction"] is None and self._friction is not None:
                sc["floor_friction"] = self.params.contact.friction
            for key, ready in (("payload_mass", self._payload_fields is not None),
                               ("payload_offset", self._payload_fields is not None),
                               ("floor_friction", self._friction is not None or self.plant.ideal),
                               ("wheel_friction", self._dof_friction is not None or self.plant.ideal),
                               ("wheel_viscous_friction", self._dof_friction is not None or self.plant.ideal)):
                if key in given and np.any(np.asarray(given[key], dtype=float)) and not ready:
                    raise ValueError(f"{key} can be set only on an env made with a {key} argument (its model "
                                     "field is per-simulation only then)")
            sc["motor_strength"] = np.broadcast_to(np.asarray(sc["motor_strength"], dtype=float),
                                                   (4 + self.n_arm,)).copy()
            self.scenarios[i] = sc
            self._delay[i] = int(sc["action_delay"])
            if self._delay[i] >= self._delay_len:
                raise ValueError(f"action_delay {self._delay[i]} beyond the env's range (made with action_delay "
                                 f"up to {self._delay_len - 1})")
            if self._apply_scenario(i, sc):
                changed.append(i)
        if changed:
            self.physics.set_const(np.asarray(changed))

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Put rows ``ids`` at the state ``qpos`` (len(ids), nq), ``qvel`` (len(ids), nv) and observe them
        there (returns their observations); their episode and scenario go on. For re-simulating stretches
        of a log from states estimated from it."""
        ids = np.asarray(ids, dtype=int)
        self.physics.qpos[ids] = qpos
        self.physics.qvel[ids] = qvel
        self.physics.forward(ids)
        with np.errstate(all="ignore"):
            self._observe(ids)
        self.last_obs[ids] = self._obs[ids]
        return self._obs[ids]

    def _apply_scenario(self, i: int, sc: dict[str, Any]) -> bool:
        """Set row i's drawn mismatch on its simulation; True if its masses changed."""
        p, mm = self.plant, self.mismatch
        changed = False
        if self._payload_fields is not None:
            mass_f, ipos_f, inertia_f = self._payload_fields
            body = self._payload_body
            mass = max(float(sc["payload_mass"]), 1e-9)
            offset = sc.get("payload_offset", mm.payload_offset)
            if not (mass_f[i, body] == mass and np.array_equal(ipos_f[i, body], offset)):
                mass_f[i, body] = mass
                ipos_f[i, body] = offset
                inertia_f[i, body] = payload_inertia(mass)
                changed = True
        if self._friction is not None:
            mu = sc["floor_friction"]
            self._friction[i, self._floor_geom, 0] = mu
            self._friction[i, p.roller_geoms, 0] = mu
        viscous = self.params.base.wheel_damping + sc["wheel_viscous_friction"]
        if self._dof_friction is not None:
            self._dof_friction[0][i, p.wheel_dof] = sc["wheel_friction"]
            self._dof_friction[1][i, p.wheel_dof] = viscous
        self._wheel_coulomb[i], self._wheel_damping[i] = sc["wheel_friction"], viscous
        self._any_coulomb = bool(self._wheel_coulomb.any())
        s = sc["motor_strength"]
        self._wheel_strength[i], self._arm_strength[i] = s[:4], s[4:]
        return changed

    # ------------------------------------------------------------------ step
    def _bind_step(self) -> tuple[Any, ...]:
        """:func:`~omni_gym.kernels.act` and the task's :attr:`step_kernel` compiled for this core's
        records (:func:`omni_gym.kernels.compiled`), bound at the first step, once the records exist; where
        Python has a part before the observation (:attr:`_split`), also the two halves of the step
        (:func:`~omni_gym.kernels.stepped`, the task's :attr:`observed_kernel`) and the sensor model's
        :func:`~omni_gym.kernels.measure` of every row."""
        c, t, rows = self.buffers, self.task_buffers, self.all_rows
        bound = (kernels.compiled(kernels.act, c, np.zeros((self.n, self.action_space.shape[0])), rows),
                 kernels.compiled(self.step_kernel, c, t))
        if self._split:
            bound += (kernels.compiled(kernels.stepped, c),
                      kernels.compiled(kernels.measure, self.sensor_buffers, rows),
                      kernels.compiled(self.observed_kernel, c, t))
        self._bound = bound
        return bound

    def check_actions(self, actions: Any) -> np.ndarray:
        """The actions (N, n_act) as float64, with an error naming any bad entry."""
        return checked_actions(actions, "actions", (self.n, *self.action_space.shape))

    def step(self, a: np.ndarray, ids: np.ndarray | None = None, copy: bool = True
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step rows ``ids`` (default: all) with checked actions ``a`` (N, n_act float64, as
        :meth:`check_actions` returns them; other rows' are ignored).

        Returns the observations (N, n_obs; rows not stepped as last observed), rewards, terminated and
        truncated (N,; False where not stepped) and the info of every row (N, ...; zero where not
        stepped). The info arrays are :attr:`info`'s views, which the next step overwrites: a caller that
        keeps them copies them (``info.copy()``, ``info.row(i)``). With ``copy=False`` the other four may
        be the core's buffers too (the single env, which copies its one row).
        """
        n = self.n
        every = ids is None
        if every:
            ids = self.all_rows
        ph, c = self.physics, self.buffers
        bound = self._bound or self._bind_step()
        ph.sync()
        if every and a.ndim == 2 and a.flags.c_contiguous:  # the types its compiled code was bound for
            bound[0](c, a, ids)
        else:
            kernels.act(c, a, ids)
        if ids.size:
            ph.step(None if every else ids, self.frame_skip, self.kinematics)
        healthy, truncated = self._healthy, self._truncated
        info = self.info.views
        code = -1
        if every and not self._split:  # every row stepped, nothing of Python's in the observation: fused
            code = bound[1](c, self.task_buffers)
        elif every:  # the two halves of the fused kernel around Python's part (noise draws, a user's reference)
            code = 1
            if bound[2](c):  # every row healthy, and sensed
                if self.sensing:
                    self._measure(ids, bound[3])
                if self.reference_rows is not None:
                    with np.errstate(all="ignore"):  # (a user reference's at() may warn)
                        self._prepare(ids)
                else:
                    self._prepare(ids)
                code = bound[4](c, self.task_buffers)
        if code == 0:  # the usual step: every row stepped, observed and in bound
            return self._usual_results(copy)
        all_healthy = code == 2 if code >= 0 else kernels.outcome(c, ids)
        # a row whose physics step failed is not observed (no noise drawn, no task state advanced); one
        # observed beyond the observation bound diverged too
        everyone = every and all_healthy
        seen = ids if everyone else ids[healthy[ids]]
        if code == 2:  # observed, and out of bound
            all_in_bound = False
        else:
            if self._split:  # (a user reference's at(), the sensing model: NumPy on a diverged state)
                with np.errstate(all="ignore"):
                    self._observe(seen)
            else:  # every line of it compiled: no floating-point warnings to silence
                self._observe(seen)
            all_in_bound = kernels.terms(c, seen)
        if everyone and all_in_bound:
            kernels.finish(c)
            return self._usual_results(copy)
        in_bound = self._in_bound[seen]
        reward = np.zeros(n)
        reward[seen] = self._reward[seen]
        good = seen[in_bound]
        diverged = np.union1d(ids[~healthy[ids]], seen[~in_bound])
        self.last_obs[good] = self._obs[good]
        applied = {k: info[k][diverged].copy() for k in ("wheel_torques", "arm_torques", "action_clipped",
                                                          "torque_scale", "clipped_action")}
        unseen = np.setdiff1d(self.all_rows, seen)
        for arr in self.info.arrays.values():
            arr[unseen] = 0
        terminated = np.zeros(n, dtype=bool)
        if diverged.size:  # the last finite observation and info; the episode ends here
            for k, arr in self.info.arrays.items():
                arr[diverged] = self._last_info.arrays[k][diverged]
            for k, v in applied.items():
                info[k][diverged] = v
            info["generalized_force"][diverged] = np.concatenate(
                [applied["wheel_torques"] @ self._jb_t, applied["arm_torques"]], axis=1)
            for k in self.reward_keys:
                info[k][diverged] = 0.0
            info["diverged"][diverged] = True
            info["reward_divergence"][diverged] = -self.divergence_penalty
            info["time"][diverged] = self.elapsed[diverged]
            reward[diverged] = -self.divergence_penalty
            terminated[diverged] = True
        truncated = truncated & ~terminated
        if not every:
            truncated[np.setdiff1d(self.all_rows, ids)] = False
        self.info.save(self._last_info, good)
        return self.last_obs.copy(), reward, terminated, truncated, info

    def _usual_results(self, copy: bool
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """A step's results where every row stepped, was observed and is in bound (none terminated)."""
        if not copy:
            return self.last_obs, self._reward, self._none_terminated, self._truncated, self.info.views
        return (self.last_obs.copy(), self._reward.copy(), np.zeros(self.n, dtype=bool), self._truncated.copy(),
                self.info.views)

    # ------------------------------------------------------------------ sensing
    def _sense(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The true state of rows ``ids`` into the state buffers (:func:`omni_gym.kernels.sense`), then what
        the sensors report of it (:meth:`_measure`); returns the (N, ·) buffers to observe from: planar
        state, arm joints and rates, wheel speeds, as the sensors report them (the true ones without
        sensing)."""
        kernels.sense(self.buffers, ids)
        if not self.sensing:
            return self._planar, self._joints, self._joint_rates, self._wheels
        self._measure(ids)
        return self._measured

    def _measure(self, ids: np.ndarray, measure: Any = kernels.measure) -> None:
        """What the robots' sensors report of rows ``ids`` (:func:`omni_gym.kernels.measure`: encoders
        quantised at the motor, Gaussian noise of ``obs_noise_std`` on every entry), the noise drawn from
        each row's own generator, in the order of ``ids``: the one per-row loop of the step. ``measure``:
        the kernel, or its compiled code bound for every row."""
        if self._noise.shape[1]:
            noise, rngs = self._noise, self.rngs
            for i in ids.tolist():
                rngs[i].standard_normal(out=noise[i])
        measure(self.sensor_buffers, ids)
