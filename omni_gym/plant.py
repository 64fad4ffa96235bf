"""The simulated youBot: a compiled MuJoCo model with named, physically meaningful addresses.

The plant knows the robot and nothing of any task: the model, its force mapping J_b, J_b⁺, the
addresses of the base, wheel and arm joints and actuators (public, looked up once), the motors'
torque-speed envelope and the planar state of any number of simulations. Stepping, commanding torques
and model mismatch are the env core's (:mod:`omni_gym.envs.core`), over N ≥ 1 simulations.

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

from omni_gym import kernels
from omni_gym.mapping import ForceMapping, mecanum_wheels
from omni_gym.robot.mjcf import ARM_MODES, WHEEL_MODELS, WHEEL_NAMES, build_spec
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["PAYLOAD_LOCATIONS", "YoubotPlant", "payload_inertia", "youbot_force_mapping", "wheel_inertia_armature"]

PAYLOAD_LOCATIONS = ("base", "ee")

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
    """One youBot model (see the module docstring).

    Args:
        params: robot parameters.
        wheel_model: ``"rollers"`` (default) or ``"ideal"``.
        arm: ``"joints"`` (torque-controlled arm) or ``"fixed"`` (welded at ``arm_q``).
        arm_q: welded arm pose (zero-at-candle, rad) for ``arm="fixed"``.
        reference_markers: mocap spheres to draw the reference with.

    Addresses (ints or index arrays, FL, FR, RL, RR for the wheels): ``base_qpos``, ``base_dof`` (the
    base's first qpos and dof: x, y, ψ slides and hinge on the ideal plant, the free joint with
    rollers); ``wheel_act``, ``wheel_dof``, ``wheel_qpos``, ``roller_geoms`` (rollers only);
    ``wrench_act`` (the ideal plant's Fx, Fy, Mz actuators); ``arm_qpos``, ``arm_dof``, ``arm_act``
    (``arm="joints"``); ``ee_site``.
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
        self.spec = build_spec(params, wheel_model, arm, arm_q, armature, reference_markers)
        """The model's :class:`mujoco.MjSpec`; its ``home`` keyframe is the settled home state."""
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        """An MjData of the model at the home state (the single env's simulation runs on it)."""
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
            self.wheel_act = self.wheel_dof = self.wheel_qpos = None
            self.roller_geoms = np.zeros(0, dtype=int)
        else:
            self.base_qpos = m.joint("base").qposadr[0]
            self.base_dof = m.joint("base").dofadr[0]
            self.wrench_act = None
            self.wheel_act = np.array([m.actuator(f"wheel_{n}").id for n in WHEEL_NAMES])
            self.wheel_dof = np.array([m.joint(f"wheel_{n}").dofadr[0] for n in WHEEL_NAMES])
            self.wheel_qpos = np.array([m.joint(f"wheel_{n}").qposadr[0] for n in WHEEL_NAMES])
            self.roller_geoms = np.array([m.body(f"roller_{n}_{k}").geomadr[0] for n in WHEEL_NAMES
                                          for k in range(params.contact.n_rollers)])
        self.arm_qpos = self.arm_dof = self.arm_act = np.zeros(0, dtype=int)
        if self.n_arm:
            names = [j.name for j in params.arm.joints]
            self.arm_qpos = np.array([m.joint(n).qposadr[0] for n in names])
            self.arm_dof = np.array([m.joint(n).dofadr[0] for n in names])
            self.arm_act = np.array([m.actuator(n).id for n in names])
        self.ee_site = m.site("ee").id
        if not self.ideal:
            self._settle()
        self._qpos_home = self.data.qpos.copy()
        self.home_key = m.key("home").id
        """The ``home`` keyframe of :attr:`model` and :attr:`spec`: the state :meth:`reset` puts the robot in
        at the origin (with rollers, settled into its contacts)."""
        m.key_qpos[self.home_key] = self.spec.keys[self.home_key].qpos = self.initial_qpos()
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
    def xml(self) -> str:
        """The model as MJCF text (:attr:`spec`'s XML, the settled ``home`` keyframe included; 6 significant
        digits, MuJoCo's writer)."""
        return self.spec.to_xml()

    @property
    def dt(self) -> float:
        """Physics time step (s)."""
        return float(self.model.opt.timestep)

    def reset(self, base_pose: Sequence[float] = (0.0, 0.0, 0.0), arm_q: Sequence[float] | None = None) -> None:
        """Put :attr:`data` at rest at ``base_pose`` = (x, y, yaw) with the arm at ``arm_q`` (mj_forward)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.initial_qpos(base_pose, arm_q)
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

    # ------------------------------------------------------------------ motors and state
    def wheel_torque_envelope(self, wheel_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) wheel torques (N·m) the motors give at wheel speeds (N, 4): ±τ_max, and in the
        driving direction τ_max·(1 − |ω|/ω₀), the torque-speed envelope of a current-controlled motor
        (back-EMF)."""
        return kernels.motor_envelope(np.ascontiguousarray(wheel_speeds, dtype=float), self.wheel_torque_limit,
                                      self._inv_no_load)

    def planar_states(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """(x, y, ψ, ẋ, ẏ, ψ̇) of base_link (world frame, ψ in (−π, π]) of states ``qpos`` (N, nq),
        ``qvel`` (N, nv) → (N, 6)."""
        return kernels.planar_states(qpos, qvel, int(self.base_qpos), int(self.base_dof), self.ideal)

    @staticmethod
    def body_twists(planar: np.ndarray) -> np.ndarray:
        """(vx, vy, ωz) of base_link in the body frame of planar states (N, 6) = (x, y, ψ, ẋ, ẏ, ψ̇) → (N, 3)."""
        return kernels.body_twists(planar)


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m omni_gym.plant --out youbot.xml``: write the settled model with its ``home`` keyframe, for
    MuJoCo's viewer (``python -m mujoco.viewer --mjcf=youbot.xml``, then load the keyframe)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m omni_gym.plant", description=main.__doc__)
    parser.add_argument("--wheel-model", choices=WHEEL_MODELS, default="rollers")
    parser.add_argument("--arm", choices=ARM_MODES, default="joints")
    parser.add_argument("--out", required=True, help="the MJCF file to write")
    args = parser.parse_args(argv)
    plant = YoubotPlant(wheel_model=args.wheel_model, arm=args.arm)
    with open(args.out, "w", encoding="utf-8") as f:
        f.write(plant.xml)
    print(f"wrote {args.out}: youBot, {args.wheel_model} wheels, arm {args.arm}, keyframe 'home'")


if __name__ == "__main__":
    main()
