"""Identify the plant from logs: payload, floor and gearbox friction, motor strengths and loop delay.

A log (:mod:`omni_gym.driver`, one session of the robot) holds the commands sent, the currents the motors
drew, the encoders and, with motion capture, the base pose. The identification fits the mismatch
arguments of the envs (:mod:`omni_gym.envs.mismatch`) so that the nominal model with them explains what
was measured, in three steps (:func:`identify`):

1. **The delay, exactly**, from the currents: the current of period k is that of the command sent d
   periods before it (inside the motor's limits), so d is the lag at which they agree
   (:func:`estimate_delay`). On the real robot this is the loop's latency plus the driver's; the current
   shows it, the torque does not.
2. **The rigid-body model** (:class:`InverseDynamics`, filtered inverse dynamics): the ideal plant (the
   paper's model, eq. 32) with ``mj_inverse`` gives the generalized force the low-passed motion needed;
   the commands through the candidate's strengths, limits, back-EMF envelope and gearbox friction give
   the force the motors applied, low-passed alike. A fit of their difference takes seconds and needs no
   state estimate, but it reads the rollers' small force shortfall against J_b (3–5 % in y and yaw) as
   weaker motors.
3. **The rollers plant** (:class:`Resimulator`, multiple shooting), from step 2's values: short windows of
   the log (default 48 of 0.25 s), each from the state estimated at its start (base pose from motion
   capture, the base twist from the wheel encoders through J_bᵀ, eq. 33, the wheel hinges at the encoders'
   angles, arm angles and rates from the arm encoders; local quadratic fits; a window that would start
   where the wheels slip is left out,
   :data:`SLIP_TWIST`) and driven by the commands sent ``d`` periods earlier through the
   env's own motor model, are re-simulated on the env core (:class:`omni_gym.envs.core.YoubotCore`, one
   row per window and candidate, ``set_scenario`` and ``set_state``). The residual is the predicted minus
   the measured wheel angles, base pose and arm angles, each over its error at the start, and each
   window's taken off the directions in which an error in its start twist would move it
   (:meth:`Resimulator.start_errors`, :data:`START_TWIST_STEP`). On the whole body the fit then fits each
   window's start velocities (the twist and the arm's rates) to its signals at the refined values, takes
   the misfit off all of their directions and refines again from there
   (:meth:`Resimulator.fit_start_velocities`, :data:`START_FITS`). The rollers'
   own state (roller spins, the base rocking on its contacts) is not in a log, and its effect grows with
   the window: 0.25 s windows gave −20 % on one draw's payload where 1 s gave −63 %. The windows have
   local minima, and the refinement starts from several points (:data:`REFINEMENT_STARTS`,
   :func:`refinement_starts`), the lowest minimum kept.
4. **The floor friction from slip tests** (:class:`SlipTest`, :func:`floor_from_slip`), where the log has
   them (:func:`slip_tests`: torques along the wheels' null space, :data:`NULL_SPACE`, raised until the
   wheels slip): each test re-simulated on the rollers plant under a grid of frictions, the friction whose
   onset of slip matches the measured one. The floor is then held in step 3, and the tests are left out of
   steps 2 and 3 (neither model has the rollers' state through a slip). Without slip tests the floor
   friction is one of step 3's parameters, and tracking alone never makes the wheels slip.

The solver is ``mujoco.sysid.optimize`` (MuJoCo's box-constrained Gauss-Newton; its finite-difference
Jacobian evaluated in one batched call), the intervals ``mujoco.sysid.calculate_intervals``. Parameters
are fitted in units of their search range, so one finite-difference step suits all of them.

What the data can tell apart is read from the fit, not assumed: the correlation of two estimates near ±1
(the pairs are reported), and the rise of the residual when a parameter moves by a tenth of its range
(``FitResult.sensitivity``; without slip tests the floor friction, which matters only where the wheels slip,
shows none). On a
flat floor a heavier payload and weaker motors slow the base alike; :func:`effective_inertia` gives what
the motion measures whatever the split: the base's inertia over the wheels' mean strength.
:func:`combinations` finds such combinations from the fit itself: the eigenvectors of its curvature in
units of each parameter's value, each with the residual's measured rise along it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from omni_gym.driver import DriverSpec
from omni_gym.envs.core import COULOMB_SMOOTHING
from omni_gym.plant import payload_inertia, youbot_force_mapping

__all__ = ["PAYLOAD_LOCATION", "FitResult", "InverseDynamics", "LogSignals", "Resimulator", "combinations",
           "effective_inertia", "estimate_delay", "identify", "parameter_space", "refinement_starts"]

WHEELS = ("fl", "fr", "rl", "rr")
VEHICLE, WHOLE_BODY = "omni_gym/YoubotBaseTracking-v0", "omni_gym/YoubotWholeBodyTracking-v0"
PAYLOAD_LOCATION = {VEHICLE: "base", WHOLE_BODY: "ee"}
"""Where the fit puts the payload (the envs' ``payload_location``): on the vehicle's base plate, at its fitted
offset; in the whole body's gripper. It is the user's to know, not the fit's to find."""
_HALF_SPAN = 5  # periods each side of a window's start in the local fit of its base pose
_TWIST_OF_SPEEDS = np.linalg.pinv(youbot_force_mapping().J_b.T)  # wheel speeds ω = J_bᵀ ν (eq. 33): ν = (J_bᵀ)⁺ ω
_RATE_SPAN = 2  # and of the encoders (the wheels can reverse within a few periods)

START_TWIST_STEP = 1e-3
"""m/s and rad/s by which :meth:`Resimulator.start_errors` moves each window's start twist (central
differences).

A window's start twist comes from local fits of the wheels' encoders (eq. 33), and its error carries
through the whole window: the parameters would absorb it. On a vehicle log (60 s, ``all``, seed 3 of
``baselines.identify_study``) that start twist was off the simulation's true base velocity by 3 mm/s and
5 mrad/s rms, and with every other part of the start state from the log the truth was not the windows'
minimum: refined from the truth, the fit went to the payload −14 %, the wheels' strengths 3–8 % and the
gearbox Coulomb friction 5 % low, the viscous 34 % high, much as every vehicle draw of the study had come
out. With the true start twist the residual at the truth fell from 5,860 to 3,364 (with the whole true
state 2,597, and from there the fit stayed within 0.6 % of the truth). With the residual taken off the
three directions in which the start twist moves each window (:func:`identify`), the fit from the truth
stays within 1.7 %, and from the rigid fit it reached the payload −4 %, the strengths within 0.3 % and the
Coulomb friction −1 %. (Taking it off the arm's start rates too, on the whole body's seed 8, put the
Coulomb friction +5.7 % and the payload −4 % off where the twist alone gave −1.3 % and −0.3 %.)"""


def parameter_space(env_id: str, wheel_model: str, n_arm: int) -> dict[str, tuple[float, float, float]]:
    """The fitted parameters: name → (start, low, high). Scalars of the mismatch arguments, the payload
    offset as ``payload_offset_x``/``_y`` (vehicle: on the chassis top) and one ``motor_strength_*`` per
    motor (wheels FL, FR, RL, RR, then the arm joints). The floor friction only on the rollers model (the
    ideal plant does not slip)."""
    space: dict[str, tuple[float, float, float]] = {}
    if env_id == VEHICLE:
        space["payload_mass"] = (5.0, 0.0, 25.0)
        space["payload_offset_x"] = (0.0, -0.2, 0.2)
        space["payload_offset_y"] = (0.0, -0.15, 0.15)
    else:
        space["payload_mass"] = (0.5, 0.0, 2.0)
    if wheel_model == "rollers":
        space["floor_friction"] = (0.9, 0.2, 1.5)
    space["wheel_friction"] = (0.05, 0.0, 0.3)
    space["wheel_viscous_friction"] = (0.002, 0.0, 0.012)
    for name in WHEELS:
        space[f"motor_strength_{name}"] = (0.95, 0.5, 1.2)
    for j in range(n_arm):
        space[f"motor_strength_a{j + 1}"] = (0.95, 0.5, 1.2)
    return space


def to_scenario(values: dict[str, float], n_arm: int) -> dict[str, Any]:
    """Fitted values → the mismatch values of one row (``YoubotCore.set_scenario``)."""
    sc: dict[str, Any] = {"motor_strength": np.array([values[f"motor_strength_{n}"] for n in WHEELS]
                                                     + [values[f"motor_strength_a{j + 1}"] for j in range(n_arm)])}
    for key in ("payload_mass", "floor_friction", "wheel_friction", "wheel_viscous_friction"):
        if key in values:
            sc[key] = float(values[key])
    if "payload_offset_x" in values:
        sc["payload_offset"] = (float(values["payload_offset_x"]), float(values["payload_offset_y"]), 0.0)
    return sc


def _sysid() -> Any:
    """``mujoco.sysid``, or an ImportError saying how to install it (without its extra the module imports
    but is empty)."""
    import mujoco.sysid as sysid

    if not hasattr(sysid, "optimize"):
        raise ImportError("the identification needs mujoco's sysid extra: pip install 'omni_gym[sysid]' "
                          "(or 'mujoco[sysid]')")
    return sysid


def effective_inertia(env_id: str, values: dict[str, float]) -> dict[str, float]:
    """What a log of the vehicle pins down even where payload and motor strength trade off: the base's
    inertia in x, y and yaw (kg, kg, kg·m²: the rigid model's mass matrix, the wheels' spin inertia and
    the payload included) over the wheels' mean motor strength, i.e. in units of commanded torque. A
    heavier payload and weaker motors slow the base alike; these ratios are what its motion measures. With
    a floor friction, also ``floor_grip``: the friction times the robot's weight (N) over the mean strength,
    what a slip test measures (the commanded torque at which the wheels slip grows with it)."""
    from omni_gym.plant import YoubotPlant

    plant = YoubotPlant(wheel_model="ideal", arm="fixed" if env_id == VEHICLE else "joints")
    m, d = plant.model, mujoco.MjData(plant.model)
    b = m.body(f"payload_{PAYLOAD_LOCATION[env_id]}").id
    m.body_sameframe[b] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
    mass = max(float(values["payload_mass"]), 1e-9)
    m.body_mass[b], m.body_inertia[b] = mass, payload_inertia(mass)
    m.body_ipos[b] = (values.get("payload_offset_x", 0.0), values.get("payload_offset_y", 0.0), 0.0)
    d.qpos[:] = plant.initial_qpos()
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    s = float(np.mean([values[f"motor_strength_{w}"] for w in WHEELS]))
    out = {"mass_x": full[0, 0] / s, "mass_y": full[1, 1] / s, "yaw_inertia": full[2, 2] / s}
    if "floor_friction" in values:
        out["floor_grip"] = float(values["floor_friction"]) * float(m.body_mass.sum()) * -float(m.opt.gravity[2]) / s
    return out


# ---------------------------------------------------------------------------------------------- the log
@dataclass
class LogSignals:
    """A log's signals in SI units at the output: per reading k (T rows; reading 0 is the reset's)."""

    period: float
    wheel_angle: np.ndarray  # (T, 4) rad, the middle of each encoder step
    arm_angle: np.ndarray  # (T, n_arm)
    pose: np.ndarray | None  # (T, 3) motion capture, or None
    command: np.ndarray  # (T, 4 + n_arm) N·m sent before reading k
    driven: np.ndarray  # (T, 4 + n_arm) N·m the motors were driven with in period k (from the currents)
    tick: np.ndarray  # (4 + n_arm,) rad per encoder step
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_log(cls, data: dict[str, np.ndarray], meta: dict[str, Any]) -> LogSignals:
        driver = DriverSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["driver"].items()})
        n_arm = data["arm_ticks"].shape[1]
        tick = driver.tick_angles(n_arm)
        nm_per_amp = driver.torque_constants(n_arm) * driver.gears(n_arm)
        ticks = np.concatenate([data["wheel_ticks"], data["arm_ticks"]], axis=1).astype(float)
        angle = (ticks + 0.5) * tick
        current = np.concatenate([data["wheel_current"], data["arm_current"]], axis=1)
        command = np.concatenate([data["wheel_torque_command"], data["arm_torque_command"]], axis=1)
        return cls(float(meta["control_period"]), angle[:, :4], angle[:, 4:], data.get("base_pose"), command,
                   current * nm_per_amp, tick, meta)

    @property
    def n_arm(self) -> int:
        return self.arm_angle.shape[1]

    def __len__(self) -> int:
        return self.command.shape[0]


def estimate_delay(log: LogSignals, max_delay: int = 20) -> tuple[int, np.ndarray]:
    """The loop's delay (control periods) from command to motor: the lag d at which the currents match
    the commands sent d periods earlier; and the mean mismatch (N·m) at each lag 0..max_delay. The
    commands are clipped to the currents' range at each step (the motors' limits), so saturation does
    not bias it."""
    T = len(log)
    errors = np.full(max_delay + 1, np.inf)
    for d in range(min(max_delay, T - 2) + 1):
        sent = log.command[1: T - d]  # sent before reading k, in effect d periods later
        got = log.driven[1 + d: T]
        errors[d] = np.mean(np.abs(np.clip(sent, -np.abs(got) - 1e-3, np.abs(got) + 1e-3) - got))
    return int(np.argmin(errors)), errors


def _local_fit(y: np.ndarray, k: int, dt: float, h: int = _HALF_SPAN) -> tuple[np.ndarray, np.ndarray]:
    """Value and rate at sample k of a quadratic fitted to y[k−h: k+h+1] (least squares)."""
    seg = y[k - h: k + h + 1]
    t = np.arange(-h, h + 1) * dt
    A = np.stack([np.ones_like(t), t, t * t], axis=1)
    coef, *_ = np.linalg.lstsq(A, seg, rcond=None)
    return coef[0], coef[1]


# ---------------------------------------------------------------------------------------------- re-simulation
class Resimulator:
    """Windows of a log re-simulated on the nominal model with candidate parameters, in one batch.

    Each window starts from the state the log gives at its first reading: the base pose from the motion
    capture, its twist from the wheels' encoders (eq. 33), the arm's angles and rates from its encoders, and
    on the rollers plant each wheel's hinge at its encoder's angle. The hinge angle says which rollers touch
    the floor, and so where the contacts are and how much grip they give; the rollers' own spin does not
    matter (they are round). Started with every hinge at its home angle instead, the six slip tests of a
    whole-body log (``all``, seed 2 of ``baselines.identify_study``, floor 0.697) read 0.541–0.695, mean
    0.645, with every other parameter at its truth; from the hinges' true angles 0.666–0.697, mean 0.683;
    from the simulation's whole true state 0.664–0.697, mean 0.684; from the encoders' angles, as now,
    0.663–0.703, mean 0.686.

    Args:
        log: the log's signals.
        env_id: the env the log was recorded on (vehicle: the arm welded).
        delay: periods from command to effect (:func:`estimate_delay`); each window is driven by the
            commands sent that long before.
        wheel_model: the model to fit, ``"rollers"`` (what the log was recorded on) or ``"ideal"``.
        window: window length (s); ``skip`` (s) of the log's start are left out (the robot at rest).
        max_windows: use at most this many windows, spread over the log.
        columns: candidates evaluated at once (the finite-difference Jacobian needs one per parameter).
        nthread: physics threads.
        slipping: what becomes of the windows that would start where the wheels slip (their twist, J_bᵀ⁺ of
            the encoders' rates, eq. 33, and the motion capture's disagree: :data:`SLIP_TWIST`): ``"drop"``
            (default) leaves them out, as the slip tests are; ``"mocap"`` starts them from the motion
            capture's twist; ``"keep"`` from the wheels', as every other window. Windows given as ``starts``
            are kept whatever their start.

    :attr:`slip_starts` lists the periods at which windows would have started where the wheels slip
    (dropped, or started from the twist ``slipping`` says).
    """

    def __init__(self, log: LogSignals, env_id: str, delay: int, *, wheel_model: str = "rollers", window: float = 1.0,
                 skip: float = 0.5, max_windows: int | None = None, columns: int = 1, nthread: int = 1,
                 starts: list[int] | None = None, exclude: list[tuple[int, int]] = (),
                 slipping: str = "drop") -> None:
        if env_id not in (VEHICLE, WHOLE_BODY):
            raise ValueError(f"unknown env {env_id!r}; logs come from {VEHICLE} or {WHOLE_BODY}")
        if slipping not in ("drop", "mocap", "keep"):
            raise ValueError(f"unknown slipping {slipping!r}; valid: drop, mocap, keep")
        if log.pose is None:
            raise ValueError("the log has no base_pose: the fit needs motion capture of the base")
        self.log, self.env_id, self.delay, self.slipping = log, env_id, int(delay), slipping
        self.W = w = int(round(window / log.period))
        first = max(_HALF_SPAN, self.delay + 1, int(round(skip / log.period)))
        self._poses = log.pose.copy()
        self._poses[:, 2] = np.unwrap(self._poses[:, 2])
        ts = np.arange(-_HALF_SPAN, _HALF_SPAN + 1) * log.period  # the motion capture's rate: noise / √(Σ t²)
        noise = max(float(log.meta.get("mocap_noise", 0.0)), 1e-4) / math.sqrt(float(ts @ ts))
        self._slip_tolerance = max(SLIP_TWIST * noise, SLIP_TWIST_FLOOR)
        self.slip_starts = np.zeros(0, dtype=int)
        if starts is None:
            starts = np.arange(first, len(log) - w - _HALF_SPAN, w)
            for a, b in exclude:  # windows that overlap an excluded span
                starts = starts[(starts + w < a) | (starts > b)]
            slips = np.array([self._slips(k) for k in starts], dtype=bool)
            self.slip_starts = starts[slips]
            if slipping == "drop":
                starts = starts[~slips]
        else:
            starts = np.asarray(starts, dtype=int)
            if starts.size and (starts.min() < first or starts.max() >= len(log) - w - _HALF_SPAN):
                raise ValueError(f"windows must start from period {first} and end {_HALF_SPAN} before the log's end")
        if max_windows is not None and starts.size > max_windows:
            starts = starts[np.linspace(0, starts.size - 1, max_windows).round().astype(int)]
        if starts.size == 0:
            raise ValueError(f"the log ({len(log) * log.period:.1f} s) is shorter than one {window} s window "
                             f"after the first {skip} s")
        self.starts = starts
        self.n_windows = starts.size
        self.columns = columns
        self.space = parameter_space(env_id, wheel_model, log.n_arm)
        ranges = {k: [lo, hi] for k, (_, lo, hi) in self.space.items()
                  if k in ("payload_mass", "floor_friction", "wheel_friction", "wheel_viscous_friction")}
        kwargs = dict(wheel_model=wheel_model, action_mode="wheel_torque", episode_duration=math.inf,
                      reset_noise_scale=0.0, motor_strength=[0.5, 1.2], payload_location=PAYLOAD_LOCATION[env_id],
                      **ranges)
        if env_id == VEHICLE:
            kwargs["payload_offset"] = (0.1, 0.0, 0.0)  # any non-zero offset: per-row offsets then
        self.env = gym.make_vec(env_id, num_envs=self.n_windows * columns, vectorization_mode="vector_entry_point",
                                nthread=nthread, **kwargs)
        self.core = core = self.env.unwrapped.core
        self.env.reset(seed=0)
        self.plant = p = core.plant
        if p.n_arm != log.n_arm:
            raise ValueError(f"the log has {log.n_arm} arm joints, {env_id} has {p.n_arm}")
        self.limits = core.action_scale
        self._qpos, self._qvel = self._initial_states()
        self.measured = self._measured()

    def _initial_states(self) -> tuple[np.ndarray, np.ndarray]:
        log, p, dt = self.log, self.plant, self.log.period
        qpos = np.empty((self.n_windows, p.model.nq))
        qvel = np.zeros((self.n_windows, p.model.nv))
        self._wheel0 = np.empty((self.n_windows, 4))
        slip_starts = set(self.slip_starts.tolist())
        for w, k in enumerate(self.starts):
            pose, wheels, rate, wheel, speeds = self._twists(k)
            self._wheel0[w] = wheel
            arm_q, arm_rate = (_local_fit(log.arm_angle, k, dt, _RATE_SPAN) if log.n_arm else (None, None))
            qpos[w] = p.initial_qpos(pose, arm_q)
            if self.slipping == "mocap" and int(k) in slip_starts:
                wheels = rate
            qvel[w, self.twist_dofs] = wheels
            if not p.ideal:
                qpos[w, p.wheel_qpos] = wheel  # the encoders' angles: which rollers touch the floor
                qvel[w, p.wheel_dof] = speeds
            if log.n_arm:
                qvel[w, p.arm_dof] = arm_rate
        return qpos, qvel

    def _twists(self, k: int) -> tuple[np.ndarray, ...]:
        """At reading k (local fits): the base pose (motion capture); the base twist (ẋ, ẏ world frame, ψ̇)
        from the wheels' encoders (J_bᵀ⁺ ω, eq. 33) and from the motion capture (its pose's rate); the wheel
        angles and speeds."""
        dt = self.log.period
        pose, rate = _local_fit(self._poses, k, dt)
        wheel, speeds = _local_fit(self.log.wheel_angle, k, dt, _RATE_SPAN)
        vx, vy, wz = _TWIST_OF_SPEEDS @ speeds
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return pose, np.array([c * vx - s * vy, s * vx + c * vy, wz]), rate, wheel, speeds

    def _slips(self, k: int) -> bool:
        """Whether the wheels slip at reading k: their twist and the motion capture's differ by more than
        :data:`SLIP_TWIST` times the latter's noise, and more than ``SLIP_TWIST_FLOOR``, in ẋ, ẏ or ψ̇."""
        _, wheels, rate, _, _ = self._twists(k)
        return bool(np.any(np.abs(wheels - rate) > self._slip_tolerance))

    def _signals(self, qpos: np.ndarray, qvel: np.ndarray, wheel_angle: np.ndarray) -> np.ndarray:
        """(rows, 4 + 3 + n_arm): wheel angles, base pose, arm angles."""
        planar = self.plant.planar_states(qpos, qvel)
        return np.concatenate([wheel_angle, planar[:, :3], qpos[:, self.plant.arm_qpos]], axis=1)

    def _measured(self) -> np.ndarray:
        """(n_windows, W, n_signals): what the log measured at each step of each window."""
        log = self.log
        idx = self.starts[:, None] + np.arange(1, self.W + 1)
        pose = log.pose.copy()
        pose[:, 2] = np.unwrap(pose[:, 2])
        return np.concatenate([log.wheel_angle[idx], pose[idx], log.arm_angle[idx]], axis=2)

    def noise(self) -> np.ndarray:
        """The standard deviation of each signal's measurement: an encoder step over √12, the motion
        capture's noise (at least 0.1 mm, 0.1 mrad)."""
        mocap = max(float(self.log.meta.get("mocap_noise", 0.0)), 1e-4)
        tick = self.log.tick / math.sqrt(12)
        return np.concatenate([tick[:4], [mocap] * 3, tick[4:]])

    @property
    def twist_dofs(self) -> list[int]:
        """The velocity indices of the base's planar twist (ẋ, ẏ world frame, ψ̇): on the rollers plant the
        free joint's, its angular velocity in the body frame (the base is level)."""
        b = self.plant.base_dof
        return [b, b + 1, b + 2 if self.plant.ideal else b + 5]

    @property
    def start_dofs(self) -> list[int]:
        """The velocity indices of what each window's start takes from local fits of the encoders and may get
        wrong: the base twist (:attr:`twist_dofs`) and, with an arm, its joint rates."""
        return self.twist_dofs + (np.atleast_1d(self.plant.arm_dof).astype(int).tolist() if self.log.n_arm else [])

    def _start_jacobian(self, values: dict[str, float], scale: np.ndarray, dofs: list[int]) -> np.ndarray:
        """(n_windows, W · n_signals, len(dofs)): how each window's signals, each over ``scale``, move with its
        start velocities ``dofs`` at ``values``, by central differences (:data:`START_TWIST_STEP`)."""
        h = START_TWIST_STEP
        qvel, columns = self._qvel, []
        try:
            for dof in dofs:
                moved = []
                for way in (1.0, -1.0):
                    self._qvel = qvel.copy()
                    self._qvel[:, dof] += way * h
                    moved.append(self.simulate([values])[0] / scale)
                columns.append(((moved[0] - moved[1]) / (2 * h)).reshape(self.n_windows, -1))
        finally:
            self._qvel = qvel
        return np.stack(columns, axis=2)

    def start_errors(self, values: dict[str, float], scale: np.ndarray, dofs: list[int] | None = None
                     ) -> np.ndarray:
        """(n_windows, W · n_signals, len(dofs)): per window, an orthonormal basis of how its signals, each
        over ``scale``, move with an error in its start velocities ``dofs`` (default :attr:`twist_dofs`, the
        start twist from the wheels' encoders, eq. 33; :attr:`start_dofs` adds the arm's rates), linearised
        at ``values``. :meth:`residuals` takes the windows' misfit off these directions."""
        basis, _ = np.linalg.qr(self._start_jacobian(values, scale, self.twist_dofs if dofs is None else dofs))
        return basis

    def fit_start_velocities(self, values: dict[str, float], scale: np.ndarray, steps: int = 2
                             ) -> tuple[float, float]:
        """Each window's start velocities (:attr:`start_dofs`) fitted to its own signals at ``values``:
        ``steps`` Gauss-Newton steps, each kept only in the windows whose misfit it lowers (else half of
        it, else none). The windows then start there. Returns the misfit (sum of squares over ``scale``)
        before and after.

        The local fits cannot give the arm's rates: at 100 Hz the encoders of joints 4 and 5 step by
        0.022 rad/s a period, and the excitation's 5-10 Hz content bends the rate within the fit's span;
        on one whole-body log their start rates were off the simulation's by 0.03 and 0.07 rad/s rms, and
        with the true ones the truth was the windows' minimum again (:data:`START_FITS`)."""
        def misfit() -> np.ndarray:  # (n_windows, W · n_signals), nothing taken off
            return self.residuals([values], scale)[0].reshape(self.n_windows, -1)

        dofs = self.start_dofs
        e = misfit()
        before = float(np.sum(e ** 2))
        for _ in range(steps):
            S = self._start_jacobian(values, scale, dofs)
            step = np.stack([np.linalg.lstsq(S[w], -e[w], rcond=None)[0] for w in range(self.n_windows)])
            kept, costs = self._qvel.copy(), np.sum(e ** 2, axis=1)
            done = np.zeros(self.n_windows, dtype=bool)
            for share in (1.0, 0.5):
                trial = kept.copy()
                trial[:, dofs] += share * step
                self._qvel = np.where(done[:, None], self._qvel, trial)
                e_new = misfit()
                better = ~done & (np.sum(e_new ** 2, axis=1) < costs)
                e[better] = e_new[better]
                done |= better
                self._qvel = np.where(done[:, None], self._qvel, kept)
        return before, float(np.sum(e ** 2))

    def residuals(self, values: list[dict[str, float]], scale: np.ndarray, basis: np.ndarray | None = None
                  ) -> np.ndarray:
        """(len(values), n_windows · W · n_signals): each window's re-simulated minus measured signals over
        ``scale``, taken off the directions ``basis`` spans (:meth:`start_errors`), if given."""
        e = ((self.simulate(values) - self.measured[None]) / scale).reshape(len(values), self.n_windows, -1)
        if basis is not None:
            e = e - np.einsum("wmc,kwc->kwm", basis, np.einsum("wmc,kwm->kwc", basis, e))
        return e.reshape(len(values), -1)

    def simulate(self, values: list[dict[str, float]]) -> np.ndarray:
        """Re-simulate every window under each candidate (≤ ``columns``) → (len(values), n_windows, W,
        n_signals)."""
        k, nw, core, p = len(values), self.n_windows, self.core, self.plant
        if not 1 <= k <= self.columns:
            raise ValueError(f"{k} candidates; this re-simulator evaluates 1 to {self.columns} at once")
        rows = np.arange(k * nw)
        core.set_scenario(rows, [to_scenario(v, p.n_arm) for v in values for _ in range(nw)])
        core.set_state(rows, np.tile(self._qpos, (k, 1)), np.tile(self._qvel, (k, 1)))
        out = np.empty((k * nw, self.W, self.measured.shape[2]))
        action = np.zeros((core.n, self.limits.size))
        wheel = np.tile(self._wheel0, (k, 1))  # the wheel angles at the windows' starts, estimated
        jb = p.mapping.J_b
        for j in range(self.W):
            drive = self.log.command[self.starts + j + 1 - self.delay]  # (nw, 4 + n_arm), in effect then
            action[rows] = np.tile(drive / self.limits, (k, 1))
            _, _, _, _, info = core.step(action, rows)
            qpos, qvel = core.physics.qpos[rows], core.physics.qvel[rows]
            if p.ideal:
                wheel = wheel + info["base_twist"][rows] @ jb * core.dt
            else:
                wheel = qpos[:, p.wheel_qpos]  # the hinges started at the encoders' angles
            out[:, j] = self._signals(qpos, qvel, wheel)
        return out.reshape(k, nw, self.W, -1)


# ---------------------------------------------------------------------------------------------- the fit
class InverseDynamics:
    """The log against the paper's rigid-body model, as generalized forces (filtered inverse dynamics).

    The model is the ideal plant (:class:`omni_gym.plant.YoubotPlant`, ``wheel_model="ideal"``: the base's
    planar joints driven by the wrench J_b·τ, eq. 32, the wheels' spin inertia as their armature; the
    arm's joints with their nominal damping). At each period of the log, the state (base pose from
    motion capture, arm angles from the encoders) is low-passed (4th-order Butterworth at ``cutoff`` Hz,
    forward and back, so without phase lag) and differentiated twice: MuJoCo's inverse dynamics
    (``mj_inverse``) on the model with the candidate's payload gives the generalized force the motion
    needed; the commands sent ``delay`` periods earlier, through the candidate's motor strengths, the
    motors' limits and back-EMF envelope (at the wheel speeds the encoders measured) and the candidate's
    gearbox friction, give the force the motors applied. Their difference, both filtered alike
    (differentiation commutes with the filter), is the residual, per joint over its typical force. The
    motion's high-frequency content (the rollers' contacts, which the rigid model lacks) is what the filter
    leaves out; the floor friction is not in this model (it does not slip), so it is not fitted here.
    """

    def __init__(self, log: LogSignals, env_id: str, delay: int, *, cutoff: float = 2.0, skip: float = 0.5,
                 decimate: int = 2, exclude: list[tuple[int, int]] = ()) -> None:
        _sysid()  # scipy comes with it
        from scipy.signal import butter, sosfiltfilt

        from omni_gym.plant import YoubotPlant

        if env_id not in (VEHICLE, WHOLE_BODY):
            raise ValueError(f"unknown env {env_id!r}; logs come from {VEHICLE} or {WHOLE_BODY}")
        if log.pose is None:
            raise ValueError("the log has no base_pose: the fit needs motion capture of the base")
        self.log, self.env_id, self.delay = log, env_id, int(delay)
        self.plant = p = YoubotPlant(wheel_model="ideal", arm="joints" if log.n_arm else "fixed")
        if p.n_arm != log.n_arm:
            raise ValueError(f"the log has {log.n_arm} arm joints, {env_id} has {p.n_arm}")
        self.model = m = p.model
        self.data = mujoco.MjData(m)
        self.space = parameter_space(env_id, "ideal", log.n_arm)
        self._payload = m.body(f"payload_{PAYLOAD_LOCATION[env_id]}").id
        # the payload's centre of mass moves with the candidate: its inertial frame is not the body's (MuJoCo
        # skips body_ipos for a body compiled with the two frames the same; mj_setConst would reset this)
        m.body_sameframe[self._payload] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        dt = log.period
        if not 2 * dt < 1.0 / cutoff < len(log) * dt / 10:
            raise ValueError(f"cutoff {cutoff} Hz must be below the Nyquist frequency ({0.5 / dt:g} Hz) and above "
                             "10 periods over the log")
        n = int(round(2.0 / (cutoff * dt)))  # the filter's edge effects die out within two cutoff periods
        first = max(n, self.delay + 1, int(round(skip / dt)))
        rows = np.arange(first, len(log) - n, decimate)
        for a, b in exclude:  # and the filter's reach either side of an excluded span
            rows = rows[(rows < a - n) | (rows > b + n)]
        if rows.size < 10:
            raise ValueError(f"the log ({len(log) * dt:.1f} s) is too short for the fit")
        self.rows = rows
        pose = log.pose.copy()
        pose[:, 2] = np.unwrap(pose[:, 2])
        q = np.concatenate([pose, log.arm_angle], axis=1)
        sos = butter(4, cutoff, fs=1.0 / dt, output="sos")
        lowpass = lambda x: sosfiltfilt(sos, x, axis=0)  # noqa: E731  (zero phase: forward and back)
        q_f = lowpass(q)
        qd = np.gradient(q_f, dt, axis=0)
        self.q, self.qd, self.qdd = q_f[rows], qd[rows], np.gradient(qd, dt, axis=0)[rows]
        self.wheel_speed = np.gradient(log.wheel_angle, dt, axis=0)  # the motors see the raw speed
        self._filter = lambda x: lowpass(x)[rows]
        sent = np.zeros_like(log.command)
        sent[self.delay:] = log.command[: len(log) - self.delay]
        self.sent = sent  # (T, 4 + n_arm): the command in effect in each period
        self.envelope = p.wheel_torque_envelope(self.wheel_speed)
        # the actuators' transmission at each row: generalized force = A_k · ctrl (wrench, arm torques)
        nv, nu = m.nv, m.nu
        self._moment = np.empty((rows.size, nv, nu))
        d = self.data
        for r in range(rows.size):
            d.qpos[:] = self.q[r]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_transmission(m, d)
            dense = np.zeros((nu, nv))
            mujoco.mju_sparse2dense(dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
            self._moment[r] = dense.T
        self.scale = np.maximum(np.sqrt(np.mean(self.applied(self.start_values()) ** 2, axis=0)), 1e-3)

    def start_values(self) -> dict[str, float]:
        return {k: v[0] for k, v in self.space.items()}

    def needed(self, values: dict[str, float]) -> np.ndarray:
        """(rows, nv): the generalized force the smoothed motion needs, with the candidate's payload."""
        m, d, b = self.model, self.data, self._payload
        mass = max(float(values["payload_mass"]), 1e-9)
        m.body_mass[b] = mass
        m.body_inertia[b] = payload_inertia(mass)
        if "payload_offset_x" in values:
            m.body_ipos[b] = (values["payload_offset_x"], values["payload_offset_y"], 0.0)
        out = np.empty((self.rows.size, m.nv))
        for r in range(self.rows.size):
            d.qpos[:], d.qvel[:], d.qacc[:] = self.q[r], self.qd[r], self.qdd[r]
            mujoco.mj_inverse(m, d)
            out[r] = d.qfrc_inverse
        return out

    def applied(self, values: dict[str, float]) -> np.ndarray:
        """(rows, nv): the generalized force the motors applied under the candidate (filtered as the motion)."""
        p, n_arm = self.plant, self.log.n_arm
        strength = np.array([values[f"motor_strength_{w}"] for w in WHEELS])
        low, high = self.envelope
        tau = np.clip(self.sent[:, :4] * strength, low, high)
        omega = self.wheel_speed
        tau = (tau - (p.params.base.wheel_damping + values["wheel_viscous_friction"]) * omega
               - values["wheel_friction"] * np.tanh(omega / COULOMB_SMOOTHING))
        ctrl = [tau @ p.mapping.J_b.T]
        if n_arm:
            s_arm = np.array([values[f"motor_strength_a{j + 1}"] for j in range(n_arm)])
            ctrl.append(np.clip(self.sent[:, 4:] * s_arm, -p.arm_torque_limits, p.arm_torque_limits))
        ctrl = self._filter(np.concatenate(ctrl, axis=1))  # (rows, nu) in the actuators' order
        order = np.concatenate([p.wrench_act, p.arm_act]).astype(int)
        u = np.empty_like(ctrl)
        u[:, order] = ctrl
        return np.einsum("rvu,ru->rv", self._moment, u)

    def residual(self, values: dict[str, float]) -> np.ndarray:
        """(rows, nv): needed − applied, per joint over its typical force."""
        return (self.needed(values) - self.applied(values)) / self.scale


# ---------------------------------------------------------------------------------------------- slip tests
NULL_SPACE = np.array([-0.5, -0.5, 0.5, 0.5])
"""The unit vector of wheel torques (FL, FR, RL, RR) that J_b maps to no wrench (J_b · NULL_SPACE = 0, eq. 32):
the front wheels back, the rear ones forward. On rigid mecanum wheels it strains the contacts and moves
nothing; raised until the floor gives, it spins the wheels against each other. It is also the one pattern
of wheel speeds no motion of the base makes (ω = J_bᵀ ν, eq. 33, is orthogonal to it), so the speeds'
component along it measures slip. ``baselines.record`` raises torques along it in slip tests; the
controllers' own commands (J_b⁺ F, eq. 34) have no component along it."""

SLIP_ANGLE = 0.3
"""rad the wheels have turned along :data:`NULL_SPACE` since a slip test began when it counts as slipped.
The floor does not give at once: the rollers creep (0.1–0.5 rad/s) for a while before the wheels spin
up. An angle averages over that creep; a speed threshold (3 rad/s) caught it at random points: each
test's friction scattered by 4–6 % (2–5 % with the angle) and the mean was up to 10 % off on a log of
a known floor (within 1.8 % with the angle, on seven logs)."""

SLIP_SETTLE = 0.5
"""s after a slip test during which the wheels spin down: left out of the other fits with the test."""

SLIP_TWIST, SLIP_TWIST_FLOOR = 4.0, 0.02
"""Where the base twist from the wheels (J_bᵀ⁺ of the encoders' rates, eq. 33) and the motion capture's (the
rate of its pose's local fit) differ by more than 4 times the latter's noise, and by more than 0.02 m/s or
rad/s in ẋ, ẏ or ψ̇, the wheels slip, and a window starting there is left out of the fit
(:class:`Resimulator`'s ``slipping``). Elsewhere the wheels' twist is the better by far: on a whole-body log
(60 s, ``all``, 2 mm motion capture, seed 7) its error against the simulation's true base velocity was about
0.001 m/s where the wheels rolled, against 0.02 m/s for the motion capture's. But in the first 1.5 s, where
the base set off towards the reference at up to 1.8 m/s and the wheels spun, it was off by up to 1 m/s, and
the two windows that started there biased the whole fit: payload −12.8 %, a wheel's strength −14.9 %; with
those windows left out −0.8 % and 3.5 % at worst."""


def slip_tests(log: LogSignals, min_length: float = 0.2) -> list[tuple[int, int]]:
    """The slip tests of a log: (first, last) command indices of each run of commands with a component along
    :data:`NULL_SPACE` (above 0.05 N·m) at least ``min_length`` s long. Found from the commands alone, as
    they would be in a log of the real robot."""
    on = np.abs(log.command[:, :4] @ NULL_SPACE) > 0.05
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)
            if b - a >= min_length / log.period]


def slip_spans(log: LogSignals) -> list[tuple[int, int]]:
    """What the fits other than the slip tests leave out of a log: each slip test (:func:`slip_tests`) and
    :data:`SLIP_SETTLE` after it, as (first, last) indices."""
    settle = int(round(SLIP_SETTLE / log.period))
    return [(a, b + settle) for a, b in slip_tests(log)]


def slip_onset(wheel_angle: np.ndarray) -> float:
    """Periods from the first row of ``wheel_angle`` (rows, 4) to where the wheels have turned by
    :data:`SLIP_ANGLE` along :data:`NULL_SPACE` (linear between periods), or NaN if they do not."""
    slipped = np.abs((wheel_angle - wheel_angle[0]) @ NULL_SPACE)
    above = np.flatnonzero(slipped >= SLIP_ANGLE)
    if above.size == 0:
        return math.nan
    k = int(above[0])  # ≥ 1: row 0 has slipped by nothing
    return k - 1 + (SLIP_ANGLE - slipped[k - 1]) / (slipped[k] - slipped[k - 1])


class SlipTest:
    """The floor friction from a log's slip tests: at what torque along :data:`NULL_SPACE` the wheels began to
    slip, against when they do on the rollers plant.

    Each test is re-simulated (:class:`Resimulator`, one window from its first command to 0.3 s past its
    last) under a grid of floor frictions, the other parameters at ``values``; the simulated onset of slip
    grows with the friction, and the friction at which it matches the measured onset is that test's
    estimate (linear between grid points, on a coarse grid over the search range, then a fine one around
    it). The estimate is the tests' mean, its interval their spread (Student's t, 95 %). A test that did
    not slip bounds the friction from below and is counted apart. The onset depends on the normal forces,
    so on the payload and its position: :func:`identify` runs it with the rigid model's values and again
    with the refined ones.
    """

    def __init__(self, log: LogSignals, env_id: str, delay: int, *, nthread: int = 1, grid: int = 27) -> None:
        tests = slip_tests(log)
        length = max((b - a for a, b in tests), default=0) + int(round(0.3 / log.period))
        first = max(_HALF_SPAN, int(delay) + 1)  # where a window's state and its commands can be read
        # whole windows only: not one at the log's start (a controller's first commands can run along the null
        # space for a while), nor one that ends after it
        self.tests = [(a, b) for a, b in tests if a - 1 >= first and a - 1 + length < len(log) - _HALF_SPAN]
        if not self.tests:
            raise ValueError(f"the log has no slip tests (commands along the wheels' null space) that start "
                             f"{first} periods after it and end 0.3 s before it does")
        self.lo, self.hi = parameter_space(env_id, "rollers", log.n_arm)["floor_friction"][1:]
        self.grid = grid
        starts = [a - 1 for a, _ in self.tests]  # the window's first command is the test's first
        self.sim = Resimulator(log, env_id, delay, window=length * log.period, starts=starts, columns=grid,
                               nthread=nthread, skip=0.0)
        self.period = log.period
        self.measured = np.array([slip_onset(self.sim.measured[i, :, :4])
                                  for i in range(len(self.tests))])

    def onsets(self, values: dict[str, float], frictions: np.ndarray) -> np.ndarray:
        """(len(frictions), tests): simulated onset of slip (periods from each test's first command; NaN where
        it did not slip)."""
        out = self.sim.simulate([{**values, "floor_friction": float(mu)} for mu in frictions])
        return np.array([[slip_onset(out[c, i, :, :4]) for i in range(len(self.tests))]
                         for c in range(len(frictions))])

    def estimates(self, values: dict[str, float]) -> np.ndarray:
        """(tests,): each test's floor friction with the other parameters at ``values`` (NaN where the log did
        not slip, or the grid's ends do not bracket the measured onset)."""
        coarse = self._estimates(values, np.linspace(self.lo, self.hi, self.grid))
        if np.all(np.isnan(coarse)):
            return coarse
        centre, step = float(np.nanmedian(coarse)), (self.hi - self.lo) / (self.grid - 1)
        fine = self._estimates(values, np.linspace(max(self.lo, centre - 2 * step), min(self.hi, centre + 2 * step),
                                                   self.grid))
        return np.where(np.isnan(fine), coarse, fine)

    def _estimates(self, values: dict[str, float], frictions: np.ndarray) -> np.ndarray:
        onsets = self.onsets(values, frictions)
        onsets = np.where(np.isnan(onsets), np.inf, onsets)
        out = np.full(len(self.tests), np.nan)
        for i, m in enumerate(self.measured):
            o = np.maximum.accumulate(onsets[:, i])  # more friction, later slip
            if math.isnan(m) or not o[0] <= m <= o[-1]:
                continue
            j = min(max(int(np.searchsorted(o, m)), 1), len(o) - 1)
            if not np.isfinite(o[j]) or o[j] == o[j - 1]:
                out[i] = frictions[j - 1]
            else:
                out[i] = frictions[j - 1] + (m - o[j - 1]) / (o[j] - o[j - 1]) * (frictions[j] - frictions[j - 1])
        return out


def floor_from_slip(tests: list[SlipTest], values: dict[str, float]) -> dict[str, Any]:
    """The floor friction from the slip tests of one robot's logs, the other parameters at ``values``: the
    mean of the tests' estimates, its 95 % half-width (Student's t over the tests), each test's estimate and
    measured onset (s, None where it did not slip), and its sensitivity: the rise of the tests' disagreement
    with a friction a tenth of the search range from the mean, as :attr:`FitResult.sensitivity` gives the rise
    of the residual for the other parameters.

    The disagreement is Σ (μ_i − μ)² over the tests' estimates μ_i, plus each estimate's resolution (the
    fine grid's step δ, δ²/12 a test), which the mean minimises: moved by s, it rises by n s², so the
    sensitivity is n s² / (Σ (μ_i − μ)² + n δ²/12), never negative. (It had been the rise of the
    re-simulated onsets' misfit, which has cliffs: at the mean a test whose own estimate is lower can stop
    slipping within its window, and on one whole-body draw the misfit *fell* by 99.6 % a tenth of the range
    below the mean, which marked a floor found within 3 % as not identifiable.)"""
    per_test = np.concatenate([t.estimates(values) for t in tests])
    measured = np.concatenate([t.measured for t in tests])
    out: dict[str, Any] = {"tests": int(per_test.size), "slipped": int(np.sum(~np.isnan(measured))),
                           "onset_s": [None if math.isnan(m) else float(m * tests[0].period) for m in measured],
                           "per_test": [None if math.isnan(v) else float(v) for v in per_test],
                           "value": None, "interval": None, "sensitivity": 0.0}
    good = per_test[~np.isnan(per_test)]
    if good.size == 0:
        return out
    from scipy.stats import t as student

    mu = float(good.mean())
    half = (float(student.ppf(0.975, good.size - 1) * good.std(ddof=1) / math.sqrt(good.size)) if good.size > 1
            else math.inf)
    step = 0.1 * (tests[0].hi - tests[0].lo)
    resolution = 4.0 * (tests[0].hi - tests[0].lo) / (tests[0].grid - 1) / (tests[0].grid - 1)  # the fine grid's
    spread = float(np.sum((good - mu) ** 2)) + good.size * resolution**2 / 12.0
    return {**out, "value": mu, "interval": half, "sensitivity": good.size * step**2 / spread}


@dataclass
class FitResult:
    """What :func:`identify` found."""

    values: dict[str, float]
    interval: dict[str, float]  # 95 % half-widths
    correlation: np.ndarray
    names: list[str]
    delay: list[int]  # per log, control periods
    delay_errors: list[np.ndarray]
    rms_start: np.ndarray  # rigid model: per joint, in units of its typical force, at the start values
    rms_fit: np.ndarray  # and at its fit
    iterations: int
    confounded: list[tuple[str, str, float]]
    sensitivity: dict[str, float]  # the least rise of the residual's sum of squares with the parameter moved
    # by a tenth of its range either way (the others at the fit), over its value at the fit
    floor: dict[str, Any] | None = None  # the floor friction from the slip tests (floor_from_slip), if any
    start_costs: list[float] = field(default_factory=list)  # the refinement's minimum from each start
    combinations: list[dict[str, Any]] = field(default_factory=list)  # what the logs pin down (combinations())
    start_fits: list[tuple[float, float]] = field(default_factory=list)  # the windows' misfit before and after
    # each fit of their start velocities (Resimulator.fit_start_velocities), summed over the logs


START_FITS = {VEHICLE: 0, WHOLE_BODY: 1}
"""How many times :func:`identify` fits each window's start velocities to its signals after the refinement
(:meth:`Resimulator.fit_start_velocities`), each followed by the refinement again: once on the whole body,
never on the vehicle. On the whole body the start twist taken off was not enough: the arm's start rates,
from the encoders' local fits, were off the simulation's by 0.005–0.07 rad/s rms (``all``, seed 8 of
``baselines.identify_study``), and the truth's residual (5,821) was above the fit's (4,683); with the true
arm rates it was below (2,652 against 3,410). The vehicle's study was not rerun with the fit
(``docs/robot.md``, "The whole body's remaining bias")."""

REFINEMENT_STARTS = {VEHICLE: 4, WHOLE_BODY: 4}
"""How many points :func:`identify`'s refinement starts from, keeping the lowest of the minima it reaches
(:func:`refinement_starts`). The windows have local minima (measured before the windows started with the
wheel hinges at the encoders' angles, 62cf94b). On one whole-body log (``all``, seed 2, with
slip tests), refined from the rigid fit the payload came out +40 % (residual 9,637), from the search
range's start values +7 % (9,352), and from the truth within 1.2 % in every parameter (8,843). On one
vehicle log (``all``, seed 3 of ``baselines.identify_study``), refined from the rigid fit alone the payload
came out at 0 kg against 10.8 and the wheel strengths 8–19 % low (residual 8,200); the other three starts
reached 4,966–4,972, the payload −13 % and the strengths 2–9 % low. (On the vehicle's draw 2 four starts
had reached one minimum, 5,616–5,617, which is why it once kept one.)"""


def refinement_starts(space: dict[str, tuple[float, float, float]], fixed: dict[str, float],
                      rigid: dict[str, float], n: int) -> list[dict[str, float]]:
    """``n`` starting points of the refinement: the rigid fit's values, then the search range's start
    values, then quasi-random points of the box (a scrambled Sobol sequence with a fixed seed, so the same
    logs give the same fit); the parameters in ``fixed`` stay at their values."""
    from scipy.stats import qmc

    names = [k for k in space if k not in fixed]
    out = [rigid, {**rigid, **{k: space[k][0] for k in names}}][: max(n, 1)]
    if n > 2:
        # the first n − 2 points of the next power of two's (SciPy warns on other counts; the points are the same)
        z = qmc.Sobol(len(names), scramble=True, seed=0).random_base2(math.ceil(math.log2(n - 2)))[: n - 2]
        out += [{**rigid, **{k: space[k][1] + u * (space[k][2] - space[k][1]) for k, u in zip(names, row, strict=True)}}
                for row in z]
    return [{**o, **fixed} for o in out]


def _fit(space: dict[str, tuple[float, float, float]], fixed: dict[str, float], start: dict[str, float],
         evaluate: Any, max_iters: int, fd_step: float) -> dict[str, Any]:
    """Least squares over the parameters of ``space`` not in ``fixed`` (``mujoco.sysid.optimize``, in units
    of each parameter's range) from ``start``; ``evaluate(list of value dicts) → (len, m)`` residuals."""
    sysid = _sysid()

    names = [n for n in space if n not in fixed]
    lo = np.array([space[n][1] for n in names])
    span = np.array([space[n][2] for n in names]) - lo
    params = sysid.ParameterDict({n: sysid.Parameter(n, float(np.clip((start[n] - lo_) / s, 0.0, 1.0)), 0.0, 1.0)
                                  for n, lo_, s in zip(names, lo, span, strict=True)})

    def values_of(z: np.ndarray) -> dict[str, float]:
        return {**fixed, **{n: float(lo_ + s * v) for n, lo_, s, v in zip(names, lo, span, z, strict=True)}}

    def residual(x: np.ndarray, _params: Any) -> tuple[list[np.ndarray], None, None]:
        z = x.reshape(len(names), -1)
        r = evaluate([values_of(z[:, c]) for c in range(z.shape[1])]).T
        return [r if x.ndim > 1 else r[:, 0]], None, None

    r0 = residual(params.as_vector(), params)[0][0]
    opt, result = sysid.optimize(params, residual, optimizer="mujoco", verbose=False, max_iters=max_iters,
                                 eps=fd_step)
    z = opt.as_vector()
    r1 = residual(z, opt)[0][0]
    _, half = sysid.calculate_intervals([r1], result.jac)
    cov = np.linalg.pinv(result.jac.T @ result.jac)
    sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = cov / np.outer(sd, sd)
    confounded = [(names[i], names[j], float(corr[i, j])) for i in range(len(names))
                  for j in range(i + 1, len(names)) if abs(corr[i, j]) > 0.9]
    return {"values": values_of(z), "interval": {n: float(h * s) for n, h, s in zip(names, half, span, strict=True)},
            "correlation": corr, "names": names, "r0": r0, "r1": r1, "confounded": confounded,
            "iterations": len(result.extras.get("objective", [])), "jac": result.jac / span}


COMBINATION_STEP = 0.1
"""How far :func:`combinations` moves the parameters along each combination: a tenth, in units of their
values."""


def combinations(space: dict[str, tuple[float, float, float]], values: dict[str, float], names: list[str],
                 jac: np.ndarray, evaluate: Any, width: int) -> list[dict[str, Any]]:
    """The combinations of the parameters ``names`` that the logs pin down, and those they do not, from the
    fit's own curvature: the eigenvectors of JᵀJ at the fit (``jac``: the residuals' Jacobian, per unit of
    each parameter), in units of each parameter's value (floored at a twentieth of its search range, for
    the values near zero). A combination with weights w is, for small changes, the relative change of
    Π pᵢ^wᵢ: weights (0.7, −0.7) on payload and strength mean their ratio. For each, stiffest first, the
    residual's measured rise (``evaluate``, ``width`` value sets a call, as for ``FitResult.sensitivity``)
    with the parameters moved along it by :data:`COMBINATION_STEP` either way (each by the factor
    exp(± step · wᵢ), so that a ratio the logs cannot tell stays exactly the same; a floored one linearly),
    over its sum of squares at the fit; where one way leaves the search box, the move is shortened to stay
    inside and its rise scaled to the full step (quadratically; a fall is not scaled), and a way shortened
    below a fifth of it is not counted. A negative rise means the fit stopped short of a minimum along that
    combination. A rise below
    the identification threshold (``baselines.identify.IDENTIFIABLE``) means the logs do not tell that
    combination: what they measure is its complement. Returns dicts with ``weights`` (name → weight, unit
    norm, the largest positive), ``curvature`` (the eigenvalue) and ``sensitivity`` (the rise; NaN where
    neither way could move a fifth of the step), and ``scale`` (name → the unit of each weight)."""
    lo = np.array([space[n][1] for n in names])
    hi = np.array([space[n][2] for n in names])
    value = np.array([values[n] for n in names])
    scale = np.maximum(np.abs(value), 0.05 * (hi - lo))
    jr = np.asarray(jac) * scale  # the residuals per relative change of each parameter
    curvature, vectors = np.linalg.eigh(jr.T @ jr)
    curvature, vectors = curvature[::-1], vectors[:, ::-1].T  # rows, stiffest first
    vectors = vectors * np.sign(vectors[np.arange(len(names)), np.argmax(np.abs(vectors), axis=1)])[:, None]
    ratio = (value > 0) & (scale == value)  # moved by factors (a pure ratio of two stays exact), the rest linearly
    with np.errstate(divide="ignore"):  # a factor never takes a positive value to a bound at or below zero
        log_room = np.log(np.where(ratio, np.maximum(np.stack([lo, hi]), 0.0) / np.where(ratio, value, 1.0), 1.0))
    points, shares = [], []
    for v in vectors:
        for way in (-1.0, 1.0):
            step = way * COMBINATION_STEP * v  # in units of scale
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(ratio, np.where(step > 0, log_room[1] / step, log_room[0] / step),
                                np.where(step > 0, (hi - value) / (step * scale), (lo - value) / (step * scale)))
            share = float(min(1.0, np.nanmin(np.where(step == 0, np.inf, room))))
            moved = np.where(ratio, value * np.exp(share * step), value + share * step * scale)
            points.append({**values, **dict(zip(names, np.clip(moved, lo, hi).tolist(), strict=True))})
            shares.append(share)
    cost = float(np.sum(evaluate([values]) ** 2))
    costs = np.concatenate([np.sum(evaluate(points[i: i + width]) ** 2, axis=1)
                            for i in range(0, len(points), width)])
    shares_ = np.array(shares)
    change = costs / cost - 1.0  # a fall is kept as measured: scaled up it would claim more than was seen
    rise = np.where(shares_ >= 0.2, np.where(change > 0, change / np.maximum(shares_, 0.2) ** 2, change),
                    np.inf).reshape(-1, 2)
    rise = np.where(np.isinf(rise).all(axis=1), np.nan, rise.min(axis=1))
    scales = dict(zip(names, scale.tolist(), strict=True))
    return [{"weights": dict(zip(names, v.tolist(), strict=True)), "curvature": float(c), "sensitivity": float(r),
             "scale": scales} for v, c, r in zip(vectors, curvature, rise, strict=True)]


def identify(logs: list[LogSignals], env_id: str, *, max_iters: int = 50, fixed: dict[str, float] | None = None,
             cutoff: float = 2.0, refine: bool = True, window: float = 0.25, max_windows: int = 48,
             nthread: int = 1, starts: int | None = None, slipping: str = "drop", start_fits: int | None = None
             ) -> tuple[FitResult, list[InverseDynamics], list[Resimulator]]:
    """Fit the parameters of :func:`parameter_space` (those in ``fixed`` held at the value given) to one or
    more logs of one robot: each log's delay from its currents, then the filtered inverse dynamics of the
    rigid model from the start values, then (``refine``) the re-simulated windows (``max_windows`` per
    log) on the rollers plant from there. Where the logs have slip tests (:func:`slip_tests`), the floor
    friction comes from them (:func:`floor_from_slip`, with the rigid fit's values, then again with the
    refined ones) and is held there in the refinement; the tests, and :data:`SLIP_SETTLE` after each, are
    left out of the other fits (the rigid model does not slip, and the windows start from states without
    the rollers' own). Without slip tests the floor friction is one of the refinement's parameters. Returns
    the fit, the rigid models and the re-simulators (none without ``refine``). The refinement starts from
    ``starts`` points (:func:`refinement_starts`; default :data:`REFINEMENT_STARTS` of the env) and keeps the
    lowest minimum. ``start_fits`` (default :data:`START_FITS` of the env) is how many times each window's
    start velocities are then fitted to its signals at the refined values
    (:meth:`Resimulator.fit_start_velocities`), the misfit taken off all of their directions
    (:attr:`Resimulator.start_dofs`) and the refinement run again from there (0: never, and only the start
    twist is taken off)."""
    if not logs:
        raise ValueError("no logs to fit")
    if starts is not None and starts < 1:
        raise ValueError(f"starts must be at least 1, got {starts}")
    if start_fits is None:
        start_fits = START_FITS.get(env_id, 0)
    if isinstance(start_fits, bool) or not isinstance(start_fits, int) or start_fits < 0:
        raise ValueError(f"start_fits must be a whole number ≥ 0, got {start_fits!r}")
    delays = [estimate_delay(log) for log in logs]
    spans = [slip_spans(log) for log in logs]
    rigid = [InverseDynamics(log, env_id, d, cutoff=cutoff, exclude=sp)
             for log, (d, _), sp in zip(logs, delays, spans, strict=True)]
    space = parameter_space(env_id, "rollers", logs[0].n_arm)
    fixed = dict(fixed or {})
    unknown = sorted(set(fixed) - set(space))
    if unknown:
        raise ValueError(f"unknown parameters {unknown}; valid: {', '.join(space)}")
    slip = ([SlipTest(log, env_id, d, nthread=nthread) for log, (d, _), sp in zip(logs, delays, spans, strict=True)
             if sp] if "floor_friction" not in fixed else [])
    first = _fit(rigid[0].space, {k: v for k, v in fixed.items() if k in rigid[0].space}, rigid[0].start_values(),
                 lambda vs: np.stack([np.concatenate([m.residual(v).ravel() for m in rigid]) for v in vs]),
                 max_iters, 1e-4)
    if not refine:
        space = rigid[0].space
    out, sims, floor, misfits = first, [], None, []
    if slip:
        floor = floor_from_slip(slip, {**{k: v[0] for k, v in space.items()}, **first["values"]})
        if floor["value"] is not None:
            fixed = {**fixed, "floor_friction": floor["value"]}
    if refine:
        names = [n for n in space if n not in fixed]
        sims = [Resimulator(log, env_id, d, window=window, max_windows=max_windows, columns=len(names),
                            nthread=nthread, exclude=sp, slipping=slipping)
                for log, (d, _), sp in zip(logs, delays, spans, strict=True)]
        start = {**{k: v[0] for k, v in space.items()}, **first["values"]}
        # each signal over its error at the start: what the windows miss of it (the rollers' unmeasured
        # state, the encoders' steps) is far above the sensors' noise and differs between signals
        sigmas = [np.maximum(np.sqrt(((s.simulate([start])[0] - s.measured) ** 2).mean(axis=(0, 1))), s.noise())
                  for s in sims]

        # each window's misfit off what an error in its estimated start twist would do to it (START_TWIST_STEP)
        bases = [s.start_errors(start, g) for s, g in zip(sims, sigmas, strict=True)]

        def windows(vs: list[dict[str, float]]) -> np.ndarray:
            return np.concatenate([s.residuals(vs, g, q) for s, g, q in zip(sims, sigmas, bases, strict=True)],
                                  axis=1)

        fits = [_fit(space, fixed, begin, windows, max_iters, 2e-3)
                for begin in refinement_starts(space, fixed, start,
                                               REFINEMENT_STARTS[env_id] if starts is None else starts)]
        minima = [float(np.sum(f["r1"] ** 2)) for f in fits]
        out = {**fits[int(np.argmin(minima))], "starts": minima}  # the lowest of the local minima found
        for _ in range(start_fits):  # each window's start velocities fitted at the refined values, the misfit
            # taken off all of theirs, and the refinement again from there
            pairs = [s.fit_start_velocities(out["values"], g) for s, g in zip(sims, sigmas, strict=True)]
            misfits.append((sum(b for b, _ in pairs), sum(a for _, a in pairs)))
            bases = [s.start_errors(out["values"], g, s.start_dofs) for s, g in zip(sims, sigmas, strict=True)]
            out = {**_fit(space, fixed, out["values"], windows, max_iters, 2e-3), "starts": minima}
        evaluate, width = windows, len(names)
    else:
        def evaluate(vs: list[dict[str, float]]) -> np.ndarray:
            return np.stack([np.concatenate([m.residual(v).ravel() for m in rigid]) for v in vs])
        width = len(out["names"])
    # what moving each parameter by a tenth of its range either way does to the fit: where that hardly
    # raises the residual, the logs do not tell its value (the 95 % interval, which takes the residual for
    # white noise, would not say so)
    cost = float(np.sum(evaluate([out["values"]]) ** 2))
    ends = [{**out["values"], n: float(np.clip(out["values"][n] + k * 0.1 * (space[n][2] - space[n][1]),
                                               space[n][1], space[n][2]))}
            for n in out["names"] for k in (-1, 1)]
    costs = np.concatenate([np.sum(evaluate(ends[i: i + width]) ** 2, axis=1) for i in range(0, len(ends), width)])
    moved = np.array([e[n] != out["values"][n] for e, n in zip(ends, np.repeat(out["names"], 2), strict=True)])
    costs = np.where(moved, costs, np.inf)  # at a bound, only the move away from it counts
    sensitivity = {n: float(min(costs[2 * i], costs[2 * i + 1]) / cost - 1.0) for i, n in enumerate(out["names"])}
    combos = combinations(space, out["values"], out["names"], out["jac"], evaluate, width)
    values, interval, names = dict(out["values"]), dict(out["interval"]), list(out["names"])
    if floor is not None and floor["value"] is not None and refine:  # again, at the refined payload and strengths
        floor = floor_from_slip(slip, values)
    if floor is not None and floor["value"] is not None:
        values["floor_friction"], interval["floor_friction"] = floor["value"], floor["interval"]
        sensitivity["floor_friction"] = floor["sensitivity"]
        names.append("floor_friction")
    nv = rigid[0].model.nv
    fit = FitResult(values=values, interval=interval, correlation=out["correlation"],
                    names=names, delay=[d for d, _ in delays], delay_errors=[e for _, e in delays],
                    rms_start=np.sqrt((first["r0"].reshape(-1, nv) ** 2).mean(axis=0)),
                    rms_fit=np.sqrt((first["r1"].reshape(-1, nv) ** 2).mean(axis=0)), iterations=out["iterations"],
                    confounded=out["confounded"], sensitivity=sensitivity, floor=floor,
                    start_costs=out.get("starts", []), combinations=combos, start_fits=misfits)
    return fit, rigid, sims
