"""The simulated youBot: a compiled MuJoCo model with named, physically meaningful accessors.

The plant knows the robot and nothing of any task: it takes wheel torques (N·m, FL, FR, RL, RR) and arm
joint torques, steps the physics, and reports the base pose and twist, wheel speeds, arm state and
end-effector pose. Names and addresses are looked up once, at construction.

``wheel_model="rollers"``: the wheel torques drive the wheel hinges; the base moves only through the
roller–floor contacts. ``wheel_model="ideal"``: the wheel torques become the body wrench F = J_b·τ
(eq. 32) exactly, applied to planar base joints; the wheels' spin inertia is kept as the armature
I_w·diag(J_b·J_bᵀ) of those joints, exact because the wheel speeds are ω = J_bᵀ·ν (power balance) and
J_b·J_bᵀ is diagonal and isotropic in x, y for the youBot (checked at construction).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from omni_gym.mapping import ForceMapping, mecanum_wheels
from omni_gym.robot.mjcf import WHEEL_MODELS, WHEEL_NAMES, build_mjcf
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["PAYLOAD_LOCATIONS", "YoubotPlant", "payload_inertia", "youbot_force_mapping", "wheel_inertia_armature"]

PAYLOAD_LOCATIONS = ("base", "ee")

_BADQPOS, _BADQVEL, _BADQACC = (int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                                int(mujoco.mjtWarning.mjWARN_BADQACC))
_SETTLE_TIME = 0.2  # s of zero-torque settling on the rollers, done once per plant


def youbot_force_mapping(params: YoubotParams = DEFAULT_PARAMS) -> ForceMapping:
    """The youBot's J_b and J_b⁺ (3×4, 4×3) from its wheel geometry."""
    b = params.base
    return ForceMapping.from_wheels(mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles))


def wheel_inertia_armature(mapping: ForceMapping, spin_inertia: float) -> np.ndarray:
    """Armature (kg, kg, kg·m²) of planar joints x, y, yaw equal to the wheels' spin inertia.

    Kinetic energy of the wheels ½·I_w·|ω|² with ω = J_bᵀ·ν is ½·νᵀ(I_w·J_b·J_bᵀ)ν. World-frame slide
    joints can carry it only if that matrix is diagonal with equal x and y entries.
    """
    M_w = spin_inertia * mapping.J_b @ mapping.J_b.T
    if not (np.allclose(M_w - np.diag(np.diag(M_w)), 0.0, atol=1e-9 * M_w.max())
            and math.isclose(M_w[0, 0], M_w[1, 1], rel_tol=1e-9)):
        raise ValueError(f"wheel spin inertia I_w·J_b·J_bᵀ is not diagonal and isotropic:\n{M_w}")
    return np.diag(M_w).copy()


def payload_inertia(mass: float) -> float:
    """Principal inertia (kg·m²) of the payload of ``mass`` (kg): a 5 cm solid sphere, 0.4·m·r²."""
    return 0.4 * mass * 0.05**2


class YoubotPlant:
    """One youBot simulation.

    Args:
        params: robot parameters.
        wheel_model: ``"rollers"`` (default) or ``"ideal"``.
        arm: ``"joints"`` (torque-controlled arm) or ``"fixed"`` (welded at ``arm_q``).
        arm_q: welded arm pose (zero-at-candle, rad) for ``arm="fixed"``.
        reference_markers: mocap spheres to draw the reference with.
    """

    def __init__(
        self,
        params: YoubotParams = DEFAULT_PARAMS,
        wheel_model: str = "rollers",
        arm: str = "joints",
        arm_q: Sequence[float] | None = None,
        reference_markers: int = 0,
    ) -> None:
        if wheel_model not in WHEEL_MODELS:
            raise ValueError(f"unknown wheel_model {wheel_model!r}; valid: {', '.join(WHEEL_MODELS)}")
        self.params = params
        self.wheel_model = wheel_model
        self.arm_mode = arm
        self.mapping = youbot_force_mapping(params)
        armature = (0.0, 0.0, 0.0)
        if wheel_model == "ideal":
            armature = tuple(wheel_inertia_armature(self.mapping, params.base.wheel_spin_inertia))
        self.xml = build_mjcf(params, wheel_model, arm, arm_q, armature, reference_markers)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.ideal = wheel_model == "ideal"
        self.n_arm = params.arm.n_joints if arm == "joints" else 0
        self.wheel_torque_limit = params.base.wheel_torque_limit
        self._inv_no_load = 1.0 / params.base.wheel_no_load_speed
        self.arm_torque_limits = params.arm.torque_limits[: self.n_arm].copy()

        if self.ideal:
            self.base_qpos = m.joint("base_x").qposadr[0]
            self.base_dof = m.joint("base_x").dofadr[0]
            self.wrench_act = np.array([m.actuator(f"base_{n}").id for n in ("fx", "fy", "mz")])
            self.wheel_act = None
            self.wheel_dof = None
            self._wheel_damping = params.base.wheel_damping
            self._wheel_coulomb = 0.0
            self.roller_geoms = np.zeros(0, dtype=int)
        else:
            self.base_qpos = m.joint("base").qposadr[0]
            self.base_dof = m.joint("base").dofadr[0]
            self.wheel_act = np.array([m.actuator(f"wheel_{n}").id for n in WHEEL_NAMES])
            self.wheel_dof = np.array([m.joint(f"wheel_{n}").dofadr[0] for n in WHEEL_NAMES])
            self.wheel_qpos = np.array([m.joint(f"wheel_{n}").qposadr[0] for n in WHEEL_NAMES])
            self.roller_geoms = np.array([m.body(f"roller_{n}_{k}").geomadr[0] for n in WHEEL_NAMES
                                           for k in range(params.contact.n_rollers)])
        if self.n_arm:
            names = [j.name for j in params.arm.joints]
            self.arm_qpos = np.array([m.joint(n).qposadr[0] for n in names])
            self.arm_dof = np.array([m.joint(n).dofadr[0] for n in names])
            self.arm_act = np.array([m.actuator(n).id for n in names])
        self.ee_site = m.site("ee").id
        self._jac = np.zeros((6, m.nv))
        self._healthy = True
        self._warnings = self.data.warning.number  # a live view of MuJoCo's warning counters
        self._wheel_cmd = np.zeros(4)
        self.wheel_clipped = False
        self._wheel_strength = np.ones(4)
        self._arm_strength = np.ones(self.n_arm)
        if not self.ideal:
            self._settle()
        self._qpos_home = self.data.qpos.copy()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _settle(self) -> None:
        """Let the robot sink into the stiff roller contacts once, so each reset starts at rest."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        if self.n_arm:
            d.qpos[self.arm_qpos] = self.params.arm.home_q
        n = int(round(_SETTLE_TIME / self.model.opt.timestep))
        for _ in range(n):
            if self.n_arm:  # hold the arm still while the base settles
                d.qpos[self.arm_qpos] = self.params.arm.home_q
                d.qvel[self.arm_dof] = 0.0
            mujoco.mj_step(self.model, d)
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.qpos[self.base_qpos: self.base_qpos + 2] = 0.0  # recentre the (µm) settling drift
        d.time = 0.0

    @property
    def dt(self) -> float:
        """Physics time step (s)."""
        return float(self.model.opt.timestep)

    def reset(self, base_pose: Sequence[float] = (0.0, 0.0, 0.0), arm_q: Sequence[float] | None = None) -> None:
        """Put the robot at rest at ``base_pose`` = (x, y, yaw) with the arm at ``arm_q``."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.initial_qpos(base_pose, arm_q)
        self._healthy = True
        self._wheel_cmd[:] = 0.0
        mujoco.mj_forward(m, d)

    def initial_qpos(self, base_pose: Sequence[float] = (0.0, 0.0, 0.0),
                     arm_q: Sequence[float] | None = None) -> np.ndarray:
        """The qpos :meth:`reset` writes: the settled robot moved to ``base_pose`` = (x, y, yaw), the arm
        at ``arm_q`` (default: home)."""
        qpos = self._qpos_home.copy()
        x, y, yaw = (float(v) for v in base_pose)
        a = self.base_qpos
        if self.ideal:
            qpos[a: a + 3] = (x, y, yaw)
        else:
            qpos[a: a + 2] = (x, y)
            qpos[a + 3: a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        if self.n_arm:
            qpos[self.arm_qpos] = self.params.arm.home_q if arm_q is None else arm_q
        return qpos

    # ------------------------------------------------------------------ model mismatch
    def set_payload(self, mass: float, location: str = "base", offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Put a point-like payload (kg) on the chassis top (``"base"``) or the tool tip (``"ee"``).

        ``offset`` (m) moves its centre of mass in that body's frame. Replaces any payload there.
        Recomputes the model's constants (``mj_setConst``), which resets the state: call before
        :meth:`reset`.
        """
        if location not in PAYLOAD_LOCATIONS:
            raise ValueError(f"unknown payload location {location!r}; valid: {', '.join(PAYLOAD_LOCATIONS)}")
        if not (math.isfinite(mass) and mass >= 0):
            raise ValueError(f"payload mass must be finite and ≥ 0, got {mass}")
        m = self.model
        body = m.body(f"payload_{location}").id
        mass = max(float(mass), 1e-9)
        if m.body_mass[body] == mass and np.array_equal(m.body_ipos[body], offset):
            return
        m.body_mass[body] = mass
        m.body_ipos[body] = offset
        m.body_inertia[body] = payload_inertia(mass)
        mujoco.mj_setConst(m, self.data)

    def set_contact_friction(self, mu: float) -> None:
        """Sliding friction of the roller–floor contact (rollers model; the ideal model has none)."""
        if not (math.isfinite(mu) and mu >= 0):
            raise ValueError(f"friction must be finite and ≥ 0, got {mu}")
        m = self.model
        m.geom_friction[m.geom("floor").id, 0] = mu
        m.geom_friction[self.roller_geoms, 0] = mu

    def set_wheel_friction(self, coulomb: float = 0.0, viscous: float = 0.0) -> None:
        """Gearbox friction at each wheel: Coulomb (N·m) and viscous (N·m·s/rad)."""
        if not (coulomb >= 0 and viscous >= 0):
            raise ValueError(f"wheel friction must be ≥ 0, got coulomb={coulomb}, viscous={viscous}")
        if self.ideal:
            self._wheel_coulomb, self._wheel_damping = float(coulomb), float(viscous)
        else:
            self.model.dof_frictionloss[self.wheel_dof] = coulomb
            self.model.dof_damping[self.wheel_dof] = viscous

    def set_motor_strength(self, wheels: Sequence[float] | float = 1.0, arm: Sequence[float] | float = 1.0) -> None:
        """Scale the torque each motor actually delivers (1 = nominal): weak or strong motors."""
        w = np.broadcast_to(np.asarray(wheels, dtype=float), (4,)).copy()
        a = np.broadcast_to(np.asarray(arm, dtype=float), (self.n_arm,)).copy()
        if not (np.isfinite(w).all() and np.isfinite(a).all() and (w >= 0).all() and (a >= 0).all()):
            raise ValueError("motor strengths must be finite and ≥ 0")
        self._wheel_strength, self._arm_strength = w, a

    # ------------------------------------------------------------------ commands
    def wheel_torque_bounds(self, wheel_speeds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) wheel torque available now (N·m): ±τ_max, and in the driving direction
        τ_max·(1 − |ω|/ω₀), the torque-speed envelope of a current-controlled motor (back-EMF)."""
        w = self.wheel_speeds() if wheel_speeds is None else wheel_speeds
        lim, k = self.wheel_torque_limit, self._inv_no_load
        speeds = w.tolist() if isinstance(w, np.ndarray) else list(w)
        hi = [lim * min(1.0, max(0.0, 1.0 - x * k)) for x in speeds]
        lo = [-lim * min(1.0, max(0.0, 1.0 + x * k)) for x in speeds]
        return np.array(lo), np.array(hi)

    def wheel_torque_envelope(self, wheel_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`wheel_torque_bounds` of many wheel-speed vectors at once, (N, 4) → (low, high)."""
        lim, k = self.wheel_torque_limit, self._inv_no_load
        hi = lim * np.minimum(1.0, np.maximum(0.0, 1.0 - wheel_speeds * k))
        lo = -lim * np.minimum(1.0, np.maximum(0.0, 1.0 + wheel_speeds * k))
        return lo, hi

    def set_torques(self, wheel_torques: np.ndarray, arm_torques: np.ndarray | None = None,
                    bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Command wheel torques (4, N·m) and arm torques (n_arm, N·m); both clipped at their limits.

        Wheel torques are clipped to ±τ_max and, in the driving direction, to τ_max·(1 − |ω|/ω₀) at
        the current wheel speed ω (the motor's back-EMF), held until the next command. ``bounds`` is
        :meth:`wheel_torque_bounds` of this instant, if the caller already has it.
        """
        d = self.data
        lo, hi = self.wheel_torque_bounds() if bounds is None else bounds
        # a weak motor (strength s < 1) delivers s·τ; no motor exceeds its envelope
        delivered = np.asarray(wheel_torques) * self._wheel_strength
        tau = np.minimum(np.maximum(delivered, lo), hi)
        self.wheel_clipped = bool((tau != delivered).any())
        """True when the last command was cut by the motor envelope."""
        self._wheel_cmd[:] = tau
        if self.ideal:
            if self._wheel_damping or self._wheel_coulomb:
                # gearbox friction on the ideal wheels (the rollers model has it on the hinges);
                # Coulomb smoothed over ±0.01 rad/s so that it does not chatter at rest
                w = self.wheel_speeds()
                tau = tau - self._wheel_damping * w - self._wheel_coulomb * np.tanh(w / 0.01)
            d.ctrl[self.wrench_act] = self.mapping.J_b @ tau
        else:
            d.ctrl[self.wheel_act] = tau
        if self.n_arm and arm_torques is not None:
            lim = self.arm_torque_limits
            d.ctrl[self.arm_act] = np.minimum(np.maximum(np.asarray(arm_torques) * self._arm_strength, -lim), lim)

    def step(self, n: int = 1) -> bool:
        """Advance ``n`` physics steps with the current command. Returns False if the state diverged.

        MuJoCo resets the data (time back to 0) when the state goes bad (mjWARN_BADQACC etc.) and
        counts a warning: the step is unhealthy when such a warning was counted or simulated time did
        not advance by n·dt.
        """
        m, d = self.model, self.data
        t_end = d.time + n * m.opt.timestep
        w = self._warnings
        bad0 = int(w[_BADQPOS]) + int(w[_BADQVEL]) + int(w[_BADQACC])
        mujoco.mj_step(m, d, nstep=n)
        # mj_step leaves positions and Jacobians at the state before its last integration: refresh them
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        bad = int(w[_BADQPOS]) + int(w[_BADQVEL]) + int(w[_BADQACC])
        self._healthy = bad == bad0 and abs(d.time - t_end) < 1e-6 * m.opt.timestep + 1e-12
        return self._healthy

    def healthy(self) -> bool:
        """False when the last step diverged or the state is no longer finite."""
        d = self.data
        return self._healthy and bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())

    # ------------------------------------------------------------------ state
    def planar_state(self) -> tuple[float, float, float, float, float, float]:
        """(x, y, ψ, ẋ, ẏ, ψ̇) of base_link: world frame, ψ in (−π, π], as Python floats."""
        a, b = self.base_qpos, self.base_dof
        if self.ideal:
            x, y, yaw = self.data.qpos[a: a + 3].tolist()
            vx, vy, wz = self.data.qvel[b: b + 3].tolist()
            return x, y, math.remainder(yaw, 2 * math.pi), vx, vy, wz
        x, y, _, qw, qx, qy, qz = self.data.qpos[a: a + 7].tolist()
        vx, vy, _, wx, wy, wz = self.data.qvel[b: b + 6].tolist()
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        # free joint: angular velocity in the body frame; world z component = third row of R
        wz_world = 2 * (qx * qz - qw * qy) * wx + 2 * (qy * qz + qw * qx) * wy + (1 - 2 * (qx * qx + qy * qy)) * wz
        return x, y, yaw, vx, vy, wz_world

    def planar_states(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """:meth:`planar_state` of many states at once: ``qpos`` (N, nq), ``qvel`` (N, nv) → (N, 6)."""
        a, b = self.base_qpos, self.base_dof
        out = np.empty((qpos.shape[0], 6))
        if self.ideal:
            out[:, :3] = qpos[:, a: a + 3]
            out[:, 3:] = qvel[:, b: b + 3]
            yaw = out[:, 2]
            if np.abs(yaw).max(initial=0.0) > np.pi:  # (within ±π the wrap changes nothing)
                out[:, 2] = yaw - 2 * np.pi * np.round(yaw / (2 * np.pi))  # math.remainder: ties to even
            return out
        qw, qx, qy, qz = qpos[:, a + 3], qpos[:, a + 4], qpos[:, a + 5], qpos[:, a + 6]
        wx, wy, wz = qvel[:, b + 3], qvel[:, b + 4], qvel[:, b + 5]
        out[:, :2] = qpos[:, a: a + 2]
        out[:, 2] = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        out[:, 3:5] = qvel[:, b: b + 2]
        out[:, 5] = 2 * (qx * qz - qw * qy) * wx + 2 * (qy * qz + qw * qx) * wy + (1 - 2 * (qx * qx + qy * qy)) * wz
        return out

    def base_pose(self) -> np.ndarray:
        """(x, y, yaw) of base_link in the world (m, m, rad), yaw in (−π, π]."""
        return np.array(self.planar_state()[:3])

    def base_velocity(self) -> np.ndarray:
        """(ẋ, ẏ, ψ̇): time derivative of the planar pose, world frame (m/s, m/s, rad/s)."""
        return np.array(self.planar_state()[3:])

    def base_twist(self) -> np.ndarray:
        """(vx, vy, ωz) of base_link in the body frame (m/s, m/s, rad/s)."""
        _, _, yaw, vx, vy, wz = self.planar_state()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * vx + s * vy, -s * vx + c * vy, wz])

    @staticmethod
    def body_twists(planar: np.ndarray) -> np.ndarray:
        """:meth:`base_twist` of many planar states (N, 6) = (x, y, ψ, ẋ, ẏ, ψ̇) → (N, 3)."""
        c, s = np.cos(planar[:, 2]), np.sin(planar[:, 2])
        vx, vy = planar[:, 3], planar[:, 4]
        out = np.empty((planar.shape[0], 3))
        out[:, 0] = c * vx + s * vy
        out[:, 1] = c * vy - s * vx
        out[:, 2] = planar[:, 5]
        return out

    def wheel_speeds(self) -> np.ndarray:
        """Wheel angular velocities (rad/s, FL, FR, RL, RR); ideal model: J_bᵀ·ν."""
        if self.ideal:
            return self.mapping.wheel_speeds(self.base_twist())
        return self.data.qvel[self.wheel_dof]

    def wheel_positions(self) -> np.ndarray:
        """Wheel angles (rad). Rollers model only: the ideal model has no wheel joints."""
        if self.ideal:
            raise AttributeError("the ideal wheel model has no wheel joints (its wheels are visuals)")
        return self.data.qpos[self.wheel_qpos]

    def arm_q(self) -> np.ndarray:
        """Arm joint angles, zero-at-candle (rad)."""
        return self.data.qpos[self.arm_qpos].copy() if self.n_arm else np.zeros(0)

    def arm_qd(self) -> np.ndarray:
        """Arm joint velocities (rad/s)."""
        return self.data.qvel[self.arm_dof].copy() if self.n_arm else np.zeros(0)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position (m) and quaternion (w, x, y, z) in the world frame."""
        d = self.data
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self.ee_site])
        return d.site_xpos[self.ee_site].copy(), quat

    def ee_velocity(self) -> np.ndarray:
        """End-effector linear and angular velocity (world frame, 6)."""
        jac = self._jac
        mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], self.ee_site)
        return jac @ self.data.qvel

    def applied_wheel_torques(self) -> np.ndarray:
        """The wheel torques the motors deliver for the current command: motor strength and envelope
        applied (N·m)."""
        return self._wheel_cmd.copy()

    @property
    def time(self) -> float:
        return float(self.data.time)
