"""A driver-shaped interface: what a controller loop on the real youBot sends and reads, and its log.

The youBot's driver (``youbot_driver``, KUKA's C++ library over EtherCAT at 1 kHz) takes per-joint
setpoints (torque, current, velocity or position) and reads back encoder ticks, velocities and motor
currents. A controller written against :class:`Robot` runs against the simulated plant here
(:class:`SimulatedRobot`) and, through an adapter with the same methods, against the real driver.

Conversions of the real driver (:class:`DriverSpec`): a joint torque τ (at the output) is the motor current
i = τ / (k_t · N) through the torque constant k_t and the gear ratio N; an encoder counts ``ticks_per_rev``
ticks per *motor* revolution, so one tick is 2π / (ticks_per_rev · N) rad at the output.

The log of a run (:func:`save_log`, :func:`load_log`) is one ``.npz`` per run, format
``omni_gym.robot_log`` version 1 (``LOG_FIELDS`` lists the arrays; ``meta`` is a JSON object with the
driver's conversions, the control period and, for a simulated run, the model mismatch that was drawn:
the truth an identification is checked against).
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from omni_gym._checks import as_real_array, check_number
from omni_gym.policy_files import atomic_write
from omni_gym.robot.params import DEFAULT_PARAMS

__all__ = ["LOG_FIELDS", "LOG_FORMAT", "DriverSpec", "Reading", "Robot", "SimulatedRobot", "load_log", "save_log"]

LOG_FORMAT, LOG_VERSION = "omni_gym.robot_log", 1
LOG_FIELDS = {
    "time": "s, the reading's time from the run's start (T,)",
    "wheel_torque_command": "N·m at the wheel, what was sent (T, 4), FL FR RL RR",
    "arm_torque_command": "N·m at the joint, what was sent (T, n_arm)",
    "wheel_ticks": "encoder ticks at the wheel motors (T, 4), int64",
    "wheel_velocity": "rad/s at the wheel, from the ticks over one control period (T, 4)",
    "wheel_current": "A, measured motor current (T, 4)",
    "arm_ticks": "encoder ticks at the arm motors (T, n_arm), int64",
    "arm_velocity": "rad/s at the joint (T, n_arm)",
    "arm_current": "A (T, n_arm)",
    "base_pose": "x, y (m), ψ (rad) of base_link from motion capture (T, 3); absent without it",
}
"""The arrays of a log and their units."""


@dataclass(frozen=True)
class DriverSpec:
    """The real driver's conversions.

    Wheels: gear 9405/364 = 25.84, k_t 0.0335 N·m/A (0.866 N·m of wheel torque per ampere) and 4000 ticks
    per motor revolution, from youbot_driver's ``youbot-base.cfg``. Arm: gears 156, 156, 100, 71, 71
    (``youbot-manipulator.cfg``, as in :mod:`omni_gym.robot.params`); the arm motors' torque constants and
    encoder resolution are not in the sources used here, so the wheels' values are assumed. The current
    resolution (1 mA, the driver reports integer milliamperes) is an assumption too.
    """

    wheel_gear: float = DEFAULT_PARAMS.base.wheel_gear_ratio
    wheel_torque_constant: float = 0.0335
    wheel_ticks_per_rev: int = 4000
    arm_gears: tuple[float, ...] = tuple(j.gear for j in DEFAULT_PARAMS.arm.joints)
    arm_torque_constant: float = 0.0335
    arm_ticks_per_rev: int = 4000
    current_resolution: float = 1e-3

    def gears(self, n_arm: int) -> np.ndarray:
        return np.array([self.wheel_gear] * 4 + list(self.arm_gears[:n_arm]))

    def torque_constants(self, n_arm: int) -> np.ndarray:
        return np.array([self.wheel_torque_constant] * 4 + [self.arm_torque_constant] * n_arm)

    def tick_angles(self, n_arm: int) -> np.ndarray:
        """The output angle (rad) of one tick of each wheel and arm encoder."""
        ticks = np.array([self.wheel_ticks_per_rev] * 4 + [self.arm_ticks_per_rev] * n_arm)
        return 2 * math.pi / (ticks * self.gears(n_arm))


@dataclass
class Reading:
    """One reading of the robot (see ``LOG_FIELDS`` for the units)."""

    time: float
    wheel_ticks: np.ndarray
    wheel_velocity: np.ndarray
    wheel_current: np.ndarray
    arm_ticks: np.ndarray
    arm_velocity: np.ndarray
    arm_current: np.ndarray
    base_pose: np.ndarray | None = None


class Robot(Protocol):
    """What a controller loop needs of the robot: the control period, commands in torque or current, and
    readings. On the real robot time runs by itself and :meth:`read` returns the latest reading; in
    simulation each :meth:`read` is one control period of the plant under the command in effect."""

    control_period: float
    n_arm: int

    def reset(self, seed: int | None = None) -> Reading: ...

    def send(self, wheel: Any, arm: Any = None, *, mode: str = "torque") -> None: ...

    def read(self) -> Reading: ...


class SimulatedRobot:
    """:class:`Robot` on the simulated youBot (rollers plant), with the real loop's effects.

    Args:
        env_id: ``omni_gym/YoubotWholeBodyTracking-v0`` (base and arm) or ``omni_gym/YoubotBaseTracking-v0``
            (the arm welded).
        latency: control periods between a command and its effect (1: applied from the next period on).
        mocap: read the base pose (a motion-capture system); False: ``base_pose`` is None.
        mocap_noise: standard deviation of Gaussian noise on that pose (m on x, y; rad on ψ), drawn from the
            reset's seed.
        driver: the conversions (:class:`DriverSpec`).
        **env_kwargs: the env's arguments (``scenario=``, mismatch, ``frame_skip``...); ``action_mode`` and
            ``wheel_model`` are this class's.

    The commands reach the plant as joint torques through the env's motor model (the torque limits, the
    back-EMF envelope and any drawn motor strength). ``wheel_current`` and ``arm_current`` report the
    current the driver's current loop makes flow: the command in effect (after the latency and any
    ``action_delay``) inside the torque limits and the back-EMF envelope at the period's start, rounded to
    the driver's resolution. A weak motor (``motor_strength`` < 1) gives less torque for that current, as a
    real one with a lower torque constant or a lossy gearbox would: the current does not show it.
    """

    def __init__(self, env_id: str = "omni_gym/YoubotWholeBodyTracking-v0", *, latency: int = 1, mocap: bool = True,
                 mocap_noise: float = 0.0, driver: DriverSpec = DriverSpec(), **env_kwargs: Any) -> None:
        for key in ("action_mode", "wheel_model"):
            if key in env_kwargs:
                raise ValueError(f"{key} is set by SimulatedRobot (wheel_torque on the rollers plant: real wheels "
                                 "with encoders); leave it out")
        if isinstance(latency, bool) or not isinstance(latency, int) or latency < 0:
            raise ValueError(f"latency must be a whole number of control periods ≥ 0, got {latency!r}")
        env_kwargs.setdefault("episode_duration", math.inf)  # a session runs until the loop stops
        self.env = gym.make(env_id, action_mode="wheel_torque", wheel_model="rollers", **env_kwargs).unwrapped
        """The simulation (its ``data`` is the live MjData)."""
        plant = self.env.plant
        self.n_arm = plant.n_arm
        self.control_period = float(self.env.dt)
        self.driver, self.mocap = driver, bool(mocap)
        self.mocap_noise = check_number("mocap_noise", mocap_noise, low=0.0, high=1.0, unit="(m, rad)")
        self._noise = np.random.default_rng()
        self._limits = self.env.action_scale  # τ_max of each wheel, then each joint
        self._tick = driver.tick_angles(self.n_arm)
        self._amps_per_nm = 1.0 / (driver.torque_constants(self.n_arm) * driver.gears(self.n_arm))
        self._joints = np.concatenate([plant.wheel_qpos, plant.arm_qpos]).astype(int)
        self.latency = latency
        self._pending: deque[np.ndarray] = deque()  # commands sent, not yet in effect
        self._ticks = np.zeros(4 + self.n_arm, dtype=np.int64)
        self._time = 0.0
        self.scenario: dict[str, Any] = {}
        """The mismatch drawn at the last reset (the truth behind a simulated log)."""
        self.observation: np.ndarray | None = None
        """The env's observation at the last reading: the simulator's view, for a controller that has no
        other (the paper's, in ``baselines.record``); the real robot has only its readings."""

    def reset(self, seed: int | None = None) -> Reading:
        """A new run: the robot at rest at its start pose, a scenario drawn, no command pending."""
        self.observation, info = self.env.reset(seed=seed)
        self._noise = np.random.default_rng(None if seed is None else [int(seed), 0x6D6F636170])  # "mocap"
        self.scenario = info["scenario"]
        self._pending = deque(np.zeros(4 + self.n_arm) for _ in range(self.latency))
        self._time = 0.0
        self._ticks = self._read_ticks()
        return self._reading(np.zeros(4 + self.n_arm), np.zeros(4 + self.n_arm))

    def send(self, wheel: Any, arm: Any = None, *, mode: str = "torque") -> None:
        """Command the wheels (4: FL, FR, RL, RR) and the arm joints (``n_arm``; omitted: zero) in
        ``"torque"`` (N·m at the output) or ``"current"`` (A)."""
        if mode not in ("torque", "current"):
            raise ValueError(f"unknown mode {mode!r}; valid: torque, current")
        w = as_real_array(wheel, "wheel command", (4,))
        a = np.zeros(self.n_arm) if arm is None else as_real_array(arm, "arm command", (self.n_arm,))
        cmd = np.concatenate([w, a])
        if not np.isfinite(cmd).all():
            raise ValueError(f"the command has non-finite entries at {np.flatnonzero(~np.isfinite(cmd)).tolist()}")
        if mode == "current":
            cmd = cmd / self._amps_per_nm
        self._pending.append(cmd)

    def read(self) -> Reading:
        """One control period under the command in effect (sent ``latency`` periods ago), then the reading."""
        if not self._pending:
            raise RuntimeError("send() a command before each read(): a control loop sends once per period")
        command = self._pending.popleft()
        action = (command / self._limits).astype(np.float32)  # the env's action path clips to ±1
        plant = self.env.plant
        low, high = plant.wheel_torque_envelope(self.env.data.qvel[plant.wheel_dof][None])
        self.observation, _, terminated, _, info = self.env.step(action)
        if terminated:
            raise RuntimeError("the simulation diverged; reset() the robot")
        self._time += self.control_period
        driven = info["clipped_action"] * self._limits  # the command in effect, inside the torque limits
        driven[:4] = np.clip(driven[:4], low[0], high[0])
        previous, self._ticks = self._ticks, self._read_ticks()
        velocity = (self._ticks - previous) * self._tick / self.control_period
        return self._reading(velocity, driven)

    # ------------------------------------------------------------------ internals
    def _read_ticks(self) -> np.ndarray:
        return np.floor(self.env.data.qpos[self._joints] / self._tick).astype(np.int64)

    def _reading(self, velocity: np.ndarray, torque: np.ndarray) -> Reading:
        res = self.driver.current_resolution
        current = np.round(torque * self._amps_per_nm / res) * res
        pose = None
        if self.mocap:
            d = self.env.data
            pose = self.env.plant.planar_states(d.qpos[None], d.qvel[None])[0, :3].copy()
            if self.mocap_noise > 0:
                pose += self._noise.normal(0.0, self.mocap_noise, 3)
        return Reading(self._time, self._ticks[:4].copy(), velocity[:4], current[:4], self._ticks[4:].copy(),
                       velocity[4:], current[4:], pose)


# ---------------------------------------------------------------------------------------------- the log
def save_log(path: str | Path, readings: list[Reading], commands: np.ndarray, meta: dict[str, Any]) -> None:
    """Write a run: ``readings`` (T) and the ``commands`` (T, 4 + n_arm; N·m) sent before each of them."""
    commands = np.asarray(commands, dtype=float)
    if commands.shape[0] != len(readings):
        raise ValueError(f"{len(readings)} readings but {commands.shape[0]} commands")
    arrays: dict[str, np.ndarray] = {
        "time": np.array([r.time for r in readings]),
        "wheel_torque_command": commands[:, :4], "arm_torque_command": commands[:, 4:],
        **{k: np.stack([getattr(r, k) for r in readings]) for k in
           ("wheel_ticks", "wheel_velocity", "wheel_current", "arm_ticks", "arm_velocity", "arm_current")},
    }
    if readings and readings[0].base_pose is not None:
        arrays["base_pose"] = np.stack([r.base_pose for r in readings])
    header = {"format": LOG_FORMAT, "version": LOG_VERSION, **meta}
    text = json.dumps(header, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else asdict(o))
    atomic_write(Path(path), lambda p: np.savez_compressed(p, meta=np.array(text), **arrays))


def load_log(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A log's arrays and ``meta``; ValueError naming the file and the problem (format, version, a missing
    or ragged array, a non-finite entry)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no log file at {path}")
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a readable .npz log: {err}") from None
    try:
        meta = json.loads(str(data.pop("meta")))
    except (KeyError, json.JSONDecodeError):
        raise ValueError(f"{path}: no meta header; not an omni_gym robot log") from None
    if meta.get("format") != LOG_FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r}, expected {LOG_FORMAT!r}")
    if meta.get("version") != LOG_VERSION:
        raise ValueError(f"{path}: log version {meta.get('version')!r}; this omni_gym reads version {LOG_VERSION}")
    required = [k for k in LOG_FIELDS if k != "base_pose"]
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    n = data["time"].shape[0]
    for k, v in data.items():
        if v.shape[0] != n:
            raise ValueError(f"{path}: {k} has {v.shape[0]} rows, time has {n}")
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            raise ValueError(f"{path}: {k} has non-finite entries")
    return data, meta
