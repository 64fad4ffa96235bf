"""Physics validation of the force mapping: push the base with τ = J_b⁺·F, compare with M_eff⁻¹·F.

The paper's claim (eqs. 32–34) is that wheel torques τ = J_b⁺·F produce the generalized base force
F. On a robot at rest every velocity-dependent term vanishes, so the base must start with the planar
acceleration a = M_eff⁻¹·F, where M_eff (3×3, for the planar body twist ν = (vx, vy, ωz)) is the
vehicle's inertia *including the wheels' spin inertia* (the motors also have to spin the wheels up).

This module measures that, with no pytest in it, so the tests, ``baselines/validate_mapping.py`` and
anyone at a prompt share one implementation and one set of limits:

- :func:`push_test`: constant τ = J_b⁺·F from rest; mean body-frame acceleration over the first
  ``duration`` s, yaw reached at ``yaw_duration`` s, both compared with the prediction and with the
  same push on the ideal plant.
- :func:`effective_mass_ideal` and :func:`effective_mass_rollers`: M_eff two independent ways, from
  the ideal plant's mass matrix (its base armature carries the wheel spin, :func:`omni_gym.plant.
  wheel_inertia_armature`) and from the rollers model as Gᵀ·M·G with the rollers frozen.
- :func:`power_balance`: wheel work Σ∫τ_i·ω_i dt against the change of kinetic energy.
- :func:`criteria` and :func:`validate_all`: the pass/fail limits of the validation issue.

Frames: body x forward, y left, z up; wrench F = (Fx, Fy, Mz) in N, N, N·m; accelerations
(ax, ay, α) in m/s², m/s², rad/s², all in the base frame. The limits were set against what stiff roller
contacts deliver in MuJoCo (96–99 % of the commanded acceleration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from omni_gym.plant import YoubotPlant, wheel_inertia_armature
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = [
    "AXES",
    "drive",
    "torque_driven",
    "VALIDATION_WRENCHES",
    "RATIO_TOL_FORCE",
    "RATIO_TOL_MOMENT",
    "RATIO_TOL_IDEAL",
    "DIRECTION_TOL_DEG",
    "UNWANTED_YAW_TOL_DEG",
    "MEFF_RTOL",
    "SPIN_RTOL",
    "POWER_LOSS_TOL",
    "PushResult",
    "Criterion",
    "PowerBalance",
    "planar_twist_map",
    "effective_mass_ideal",
    "effective_mass_rollers",
    "wheel_spin_inertia",
    "meff_mismatch",
    "push_test",
    "criteria",
    "meff_criteria",
    "validate_all",
    "power_balance",
    "power_criteria",
]

AXES = ("Fx", "Fy", "Mz")
VALIDATION_WRENCHES: tuple[tuple[float, float, float], ...] = ((20.0, 0.0, 0.0), (0.0, 20.0, 0.0),
                                                               (0.0, 0.0, 5.0))
"""The issue's three pushes: 20 N forward, 20 N left, 5 N·m counter-clockwise."""

RATIO_TOL_FORCE = 0.04
"""Rollers plant: |measured/predicted − 1| along a commanded force axis (Fx, Fy)."""
RATIO_TOL_MOMENT = 0.06
"""Rollers plant: the same along a commanded moment axis (Mz)."""
RATIO_TOL_IDEAL = 0.005
"""Ideal plant: every commanded axis."""
DIRECTION_TOL_DEG = 1.0
"""Measured vs predicted acceleration (deg), see :attr:`PushResult.direction_error_deg`."""
UNWANTED_YAW_TOL_DEG = 1.0
"""|yaw_rollers − yaw_ideal| after ``yaw_duration`` of a pure force push (deg)."""
MEFF_RTOL = 1e-6
"""Largest scaled difference of the two M_eff, :func:`meff_mismatch`."""
SPIN_RTOL = 1e-9
"""Wheel spin inertia of the rollers model against the ideal plant's armature (relative)."""
POWER_LOSS_TOL = 0.10
"""Fraction of the wheel work over 0.5 s of a push that the roller contacts may dissipate."""


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class PushResult:
    """One push test. Arrays are read-only; 3-vectors are (x, y, yaw) in the base frame.

    Attributes:
        wrench: commanded (Fx, Fy, Mz) [N, N, N·m].
        wheel_model: ``"rollers"`` or ``"ideal"``.
        arm: ``"fixed"`` or ``"joints"``.
        duration: averaging window of the acceleration [s].
        yaw_duration: time at which ``yaw_after`` is read [s].
        wheel_torques: τ = J_b⁺·F applied every step [N·m] (FL, FR, RL, RR).
        predicted_acc: M_eff⁻¹·F with this plant's own M_eff (ideal: mass matrix; rollers: Gᵀ·M·G)
            [m/s², m/s², rad/s²].
        measured_acc: (ν(duration) − ν(0)) / duration, ν the body twist (vx, vy, ωz).
        ratio: measured/predicted along each commanded axis (F_i ≠ 0); NaN on the others.
        direction_error_deg: force push: angle between measured and predicted (ax, ay); pure moment
            push: angle between the (ax, ay, α) vectors, numerically dominated by α (see
            ``linear_acc_error``) [deg].
        linear_acc_error: |(ax, ay)_measured − (ax, ay)_predicted| [m/s²], the linear drift.
        yaw_after: base yaw at ``yaw_duration`` [rad].
        ideal_yaw_after: the same push on the ideal plant [rad].
        unwanted_yaw_deg: |yaw_after − ideal_yaw_after| [deg]; 0 for the ideal plant itself.
        M_eff_ideal: 3×3 planar inertia from the ideal plant [kg, kg·m, kg·m²].
        M_eff_rollers: 3×3 planar inertia from the rollers model, rollers frozen.
    """

    wrench: tuple[float, float, float]
    wheel_model: str
    arm: str
    duration: float
    yaw_duration: float
    wheel_torques: np.ndarray
    predicted_acc: np.ndarray
    measured_acc: np.ndarray
    ratio: np.ndarray
    direction_error_deg: float
    linear_acc_error: float
    yaw_after: float
    ideal_yaw_after: float
    unwanted_yaw_deg: float
    M_eff_ideal: np.ndarray
    M_eff_rollers: np.ndarray

    def __post_init__(self) -> None:
        for name in ("wheel_torques", "predicted_acc", "measured_acc", "ratio", "M_eff_ideal",
                     "M_eff_rollers"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def is_moment_push(self) -> bool:
        """True for a pure moment (Fx = Fy = 0)."""
        return self.wrench[0] == 0.0 and self.wrench[1] == 0.0

    @property
    def commanded_axes(self) -> tuple[int, ...]:
        """Indices (0, 1, 2 = Fx, Fy, Mz) of the nonzero wrench components."""
        return tuple(i for i in range(3) if self.wrench[i] != 0.0)

    @property
    def label(self) -> str:
        """E.g. ``"Fx=20"``, ``"Mz=5"``."""
        parts = [f"{AXES[i]}={self.wrench[i]:g}" for i in self.commanded_axes]
        return ",".join(parts) if parts else "zero"


@dataclass(frozen=True)
class Criterion:
    """One pass/fail check: ``value`` against ``limit`` (``passed`` iff value ≤ limit)."""

    name: str
    value: float
    limit: float
    passed: bool


@dataclass(frozen=True)
class PowerBalance:
    """Energy bookkeeping of one push on the rollers plant (J, over ``duration`` s).

    Attributes:
        work_in: Σ_i ∫ τ_i·ω_i dt, ω_i the wheel hinge speeds (relative to the chassis).
        delta_kinetic: change of MuJoCo's kinetic energy ``data.energy[1]``.
        delta_potential: change of ``data.energy[0]`` (gravity; contact springs are not in it).
        lost_fraction: (work_in − delta_kinetic) / work_in.
        min_window_loss: smallest (work − ΔKE) over consecutive windows of ``window`` s, relative to
            that window's work: negative would mean the contacts hand energy back.
        window: the window length [s].
    """

    duration: float
    work_in: float
    delta_kinetic: float
    delta_potential: float
    lost_fraction: float
    min_window_loss: float
    window: float


# ----------------------------------------------------------------------------- effective inertia
def planar_twist_map(plant: YoubotPlant) -> np.ndarray:
    """G (nv×3): planar body twist (vx, vy, ωz) at yaw 0 → qvel of the rollers model.

    Free joint: world linear velocity (vx, vy, 0) of base_link (= body frame at yaw 0), body angular
    velocity (0, 0, ωz); wheel hinges ω = J_bᵀ·ν (:meth:`ForceMapping.wheel_speeds`); rollers and
    arm joints 0 (frozen).
    """
    if plant.ideal:
        raise ValueError("planar_twist_map needs the rollers model (a free-joint base)")
    m = plant.model
    G = np.zeros((m.nv, 3))
    b = plant.base_dof
    G[b, 0] = 1.0
    G[b + 1, 1] = 1.0
    G[b + 5, 2] = 1.0
    G[plant.wheel_dof, :] = plant.mapping.J_b.T
    return G


def _yaw(plant: YoubotPlant) -> float:
    d = plant.data
    return float(plant.planar_states(d.qpos[None], d.qvel[None])[0, 2])


def _full_mass_matrix(plant: YoubotPlant) -> np.ndarray:
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M


def effective_mass_ideal(plant: YoubotPlant) -> np.ndarray:
    """M_eff from the ideal plant at its current pose: the (x, y, yaw) block of the mass matrix.

    At yaw 0 the world slide joints are the body axes; the block includes the armature, i.e. the
    wheels' spin inertia (arm joints, if any, frozen).
    """
    if not plant.ideal:
        raise ValueError("effective_mass_ideal needs the ideal model")
    if abs(_yaw(plant)) > 1e-12:
        raise ValueError("effective_mass_ideal is defined at yaw 0; reset the plant first")
    b = plant.base_dof
    return _full_mass_matrix(plant)[b: b + 3, b: b + 3].copy()


def effective_mass_rollers(plant: YoubotPlant, wheel_spin: bool = True) -> np.ndarray:
    """M_eff = Gᵀ·M·G of the rollers model at its current pose (reset to yaw 0), rollers frozen.

    ``wheel_spin=False`` zeroes the wheel rows of G: the inertia with the wheels locked to the
    chassis.
    """
    if abs(_yaw(plant)) > 1e-12:
        raise ValueError("effective_mass_rollers is defined at yaw 0; reset the plant first")
    G = planar_twist_map(plant)
    if not wheel_spin:
        G[plant.wheel_dof, :] = 0.0
    M = _full_mass_matrix(plant)
    Me = G.T @ M @ G
    return 0.5 * (Me + Me.T)


def wheel_spin_inertia(params: YoubotParams = DEFAULT_PARAMS, arm: str = "fixed"
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(from the rollers model, ideal plant's armature): the wheels' spin inertia seen by the base.

    The first is Gᵀ·M·G minus the same with the wheel rows of G zeroed; the second is
    diag(I_w·J_b·J_bᵀ), the armature the ideal plant puts on its base joints.
    """
    plant = YoubotPlant(params, wheel_model="rollers", arm=arm)
    spin = effective_mass_rollers(plant) - effective_mass_rollers(plant, wheel_spin=False)
    armature = np.diag(wheel_inertia_armature(plant.mapping, params.base.wheel_spin_inertia))
    return spin, armature


def meff_mismatch(M_a: np.ndarray, M_b: np.ndarray) -> float:
    """max_ij |M_a − M_b|_ij / √(M_ii·M_jj), M = M_a: a unit-free relative difference."""
    s = np.sqrt(np.diag(M_a))
    return float(np.max(np.abs(M_a - M_b) / np.outer(s, s)))


# ----------------------------------------------------------------------------- push test
_ROW = np.arange(1)


def torque_driven(wheel_model: str, arm: str = "fixed", params: YoubotParams = DEFAULT_PARAMS) -> Any:
    """One robot on the env core (:mod:`omni_gym.envs.core`) driven by wheel torques at the physics rate
    (``action_mode="wheel_torque"``, ``frame_skip=1``), reset exactly at the start pose: the action path
    every env step takes, motor envelope included."""
    from omni_gym.envs.base_tracking_v0 import BaseTrackingCore
    from omni_gym.envs.whole_body_tracking_v0 import WholeBodyCore

    kind = BaseTrackingCore if arm == "fixed" else WholeBodyCore
    core = kind(1, backend="data", wheel_model=wheel_model, action_mode="wheel_torque", frame_skip=1,
                physics_dt=params.timestep, episode_duration=math.inf, reset_noise_scale=0.0, params=params)
    core.rngs[0] = np.random.default_rng(0)
    core.reset(_ROW)
    return core


def drive(core: Any, tau: np.ndarray, arm_torques: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One physics step of a :func:`torque_driven` core with wheel torques τ (N·m) and arm torques (N·m;
    default: the arm unactuated); its info (row 0)."""
    p = core.plant
    a = np.zeros((1, core.action_space.shape[0]))
    a[0, :4] = np.asarray(tau) / p.wheel_torque_limit
    if arm_torques is not None:
        a[0, 4:] = np.asarray(arm_torques) / p.arm_torque_limits
    terminated = core.step(a)[2]
    if terminated[0]:
        raise RuntimeError(f"{core.wheel_model} plant diverged at t = {core.elapsed[0]:.3f} s")
    return core.info.row(0)  # copied out: the next step overwrites the core's buffers


def _push(core: Any, tau: np.ndarray, n_acc: int, n_total: int) -> tuple[np.ndarray, float]:
    """Constant wheel torques from rest: (body twist after n_acc steps, yaw after n_total steps)."""
    core.reset(_ROW)
    twist_acc = None
    for k in range(1, n_total + 1):
        info = drive(core, tau)
        if k == n_acc:
            twist_acc = info["base_twist"].copy()
    assert twist_acc is not None
    return twist_acc, float(info["base_pose"][2])


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    if nu == 0.0 or nv == 0.0:
        return float("nan")
    c = float(np.clip(u @ v / (nu * nv), -1.0, 1.0))
    return math.degrees(math.acos(c))


def push_test(
    wrench: Sequence[float],
    wheel_model: str = "rollers",
    arm: str = "fixed",
    duration: float = 0.25,
    yaw_duration: float = 1.0,
    params: YoubotParams = DEFAULT_PARAMS,
) -> PushResult:
    """Push the base from rest with constant τ = J_b⁺·F and compare with M_eff⁻¹·F.

    Both plants are built: the ideal one gives M_eff_ideal and ideal_yaw_after, the rollers one
    M_eff_rollers (and, for ``wheel_model="rollers"``, the measurement). The prediction uses the
    measured plant's own M_eff.

    With ``arm="joints"`` the arm is left unactuated during the push while M_eff treats it as rigid,
    so the limits of :func:`criteria` are meant for ``arm="fixed"``.

    Args:
        wrench: (Fx, Fy, Mz) [N, N, N·m] in the base frame.
        wheel_model: the plant that is pushed, ``"rollers"`` or ``"ideal"``.
        arm: ``"fixed"`` or ``"joints"``.
        duration: acceleration averaging window [s].
        yaw_duration: when the yaw is read [s], ≥ duration.
        params: robot parameters (contact settings included).
    """
    F = np.asarray(wrench, dtype=float)
    if F.shape != (3,):
        raise ValueError(f"wrench must be (Fx, Fy, Mz), got shape {F.shape}")
    if not 0 < duration <= yaw_duration:
        raise ValueError(f"need 0 < duration ≤ yaw_duration, got {duration}, {yaw_duration}")
    ideal = YoubotPlant(params, wheel_model="ideal", arm=arm)
    rollers = YoubotPlant(params, wheel_model="rollers", arm=arm)
    M_ideal = effective_mass_ideal(ideal)
    M_rollers = effective_mass_rollers(rollers)

    dt = params.timestep
    n_acc = max(1, int(round(duration / dt)))
    n_total = max(n_acc, int(round(yaw_duration / dt)))
    tau = ideal.mapping.wheel_torques(F)
    if np.any(np.abs(tau) > params.base.wheel_torque_limit):
        raise ValueError(f"wrench {tuple(F)} needs wheel torques {tau} beyond the limit")

    twist_i, yaw_i = _push(torque_driven("ideal", arm, params), tau, n_acc, n_total)
    if wheel_model == "ideal":
        twist, yaw, M_pred = twist_i, yaw_i, M_ideal
    elif wheel_model == "rollers":
        twist, yaw = _push(torque_driven("rollers", arm, params), tau, n_acc, n_total)
        M_pred = M_rollers
    else:
        raise ValueError(f"unknown wheel_model {wheel_model!r}")

    predicted = np.linalg.solve(M_pred, F)
    measured = twist / (n_acc * dt)
    ratio = np.full(3, np.nan)
    for i in range(3):
        if F[i] != 0.0:
            ratio[i] = measured[i] / predicted[i]
    if F[0] == 0.0 and F[1] == 0.0:
        direction = _angle_deg(measured, predicted)
    else:
        direction = _angle_deg(measured[:2], predicted[:2])
    return PushResult(
        wrench=tuple(float(v) for v in F),
        wheel_model=wheel_model,
        arm=arm,
        duration=n_acc * dt,
        yaw_duration=n_total * dt,
        wheel_torques=tau,
        predicted_acc=predicted,
        measured_acc=measured,
        ratio=ratio,
        direction_error_deg=direction,
        linear_acc_error=float(np.linalg.norm(measured[:2] - predicted[:2])),
        yaw_after=yaw,
        ideal_yaw_after=yaw_i,
        unwanted_yaw_deg=math.degrees(abs(yaw - yaw_i)),
        M_eff_ideal=M_ideal,
        M_eff_rollers=M_rollers,
    )


# ----------------------------------------------------------------------------- criteria
def criteria(result: PushResult) -> list[Criterion]:
    """The issue's limits for one push.

    Rollers: |ratio − 1| ≤ 4 % (Fx, Fy), 6 % (Mz); direction ≤ 1°; for force pushes, unwanted yaw
    ≤ 1°. Ideal: |ratio − 1| ≤ 0.5 %, direction ≤ 1°.
    """
    out = []
    for i in result.commanded_axes:
        if result.wheel_model == "ideal":
            limit = RATIO_TOL_IDEAL
        else:
            limit = RATIO_TOL_MOMENT if i == 2 else RATIO_TOL_FORCE
        err = abs(float(result.ratio[i]) - 1.0)
        out.append(Criterion(f"ratio {AXES[i]}", err, limit, err <= limit))
    d = result.direction_error_deg
    out.append(Criterion("direction [deg]", d, DIRECTION_TOL_DEG, bool(d <= DIRECTION_TOL_DEG)))
    if result.wheel_model == "rollers" and not result.is_moment_push:
        y = result.unwanted_yaw_deg
        out.append(Criterion("unwanted yaw [deg]", y, UNWANTED_YAW_TOL_DEG,
                             y <= UNWANTED_YAW_TOL_DEG))
    return out


def meff_criteria(M_ideal: np.ndarray, M_rollers: np.ndarray,
                  params: YoubotParams = DEFAULT_PARAMS, arm: str = "fixed") -> list[Criterion]:
    """M_eff agreement (:data:`MEFF_RTOL`); spin part against the armature (:data:`SPIN_RTOL`)."""
    mis = meff_mismatch(M_ideal, M_rollers)
    spin, armature = wheel_spin_inertia(params, arm)
    spin_err = float(np.max(np.abs(spin - armature)) / np.max(armature))
    return [Criterion("M_eff ideal vs rollers", mis, MEFF_RTOL, mis <= MEFF_RTOL),
            Criterion("wheel spin vs armature", spin_err, SPIN_RTOL, spin_err <= SPIN_RTOL)]


def validate_all(
    arm: str = "fixed",
    params: YoubotParams = DEFAULT_PARAMS,
    wrenches: Sequence[Sequence[float]] = VALIDATION_WRENCHES,
    duration: float = 0.25,
    yaw_duration: float = 1.0,
) -> list[PushResult]:
    """:func:`push_test` for each wrench on the rollers plant, then on the ideal plant."""
    return [push_test(w, wheel_model=model, arm=arm, duration=duration, yaw_duration=yaw_duration,
                      params=params)
            for model in ("rollers", "ideal") for w in wrenches]


# ----------------------------------------------------------------------------- power balance
def power_balance(
    wrench: Sequence[float] = (20.0, 0.0, 0.0),
    duration: float = 0.5,
    window: float = 0.05,
    arm: str = "fixed",
    params: YoubotParams = DEFAULT_PARAMS,
) -> PowerBalance:
    """Wheel work against kinetic energy during a push of the rollers plant from rest.

    The work of step k is Σ_i τ_i·ω_i(k+1)·dt, exact for MuJoCo's implicitfast integration (qpos
    advances by dt·qvel_new), so it equals τ·Δθ_wheels. Energies are MuJoCo's own
    (``mjENBL_ENERGY``), recomputed with ``mj_forward`` at the sampling instants.
    """
    F = np.asarray(wrench, dtype=float)
    core = torque_driven("rollers", arm, params)
    plant = core.plant
    m, d = core.model, core.physics.data
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    tau = plant.mapping.wheel_torques(F)
    dt = plant.dt
    n = int(round(duration / dt))
    n_win = max(1, int(round(window / dt)))
    core.reset(_ROW)  # mj_forward: energy of the initial state

    def energies() -> tuple[float, float]:
        mujoco.mj_forward(m, d)
        return float(d.energy[0]), float(d.energy[1])

    pe0, ke0 = energies()
    work = 0.0
    win_work, win_ke0 = 0.0, ke0
    min_win = math.inf
    for k in range(1, n + 1):
        drive(core, tau)
        p = float(tau @ d.qvel[plant.wheel_dof]) * dt
        work += p
        win_work += p
        if k % n_win == 0:
            _, ke = energies()
            if win_work > 0:
                min_win = min(min_win, (win_work - (ke - win_ke0)) / win_work)
            win_work, win_ke0 = 0.0, ke
    pe1, ke1 = energies()
    return PowerBalance(
        duration=n * dt,
        work_in=work,
        delta_kinetic=ke1 - ke0,
        delta_potential=pe1 - pe0,
        lost_fraction=(work - (ke1 - ke0)) / work,
        min_window_loss=min_win,
        window=n_win * dt,
    )


def power_criteria(balance: PowerBalance) -> list[Criterion]:
    """0 ≤ lost fraction ≤ :data:`POWER_LOSS_TOL`; no window where the contacts give energy back."""
    lost = balance.lost_fraction
    return [Criterion("energy lost (fraction)", lost, POWER_LOSS_TOL,
                      0.0 <= lost <= POWER_LOSS_TOL),
            Criterion("energy returned in a window", -balance.min_window_loss, 0.0,
                      balance.min_window_loss >= 0.0)]
