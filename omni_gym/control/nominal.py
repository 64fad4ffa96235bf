"""The nominal (analytic) model the controllers plan on: eqs. (36)–(39) from MuJoCo's own functions.

The nominal model is the paper's: the base on planar joints q_b = (x, y, ψ) (world frame) plus the arm
q_a (zero-at-candle), built from the same :class:`~omni_gym.robot.params.YoubotParams` as the plant
by :func:`~omni_gym.robot.mjcf.build_spec` with ``wheel_model="ideal"``. It has no contacts and no
rollers: whatever the plant does beyond that (roller contact, slip, mismatched masses) is model error
the controller does not know about.

Wheel spin inertia: ``include_wheel_inertia=True`` (the default, and what the baseline uses) adds the
wheels' spin inertia I_w·diag(J_b J_bᵀ) to H's base block. The paper leaves it out, but it is +11 % of
the translational and +34 % of the rotational inertia of the bare base (facts file); a computed-torque
law that ignores it under-commands every acceleration by that much, which the PD gains then have to
absorb as tracking error.

For q = (x, y, ψ, q_a) and q̇ = (ẋ, ẏ, ψ̇, q̇_a):

- H(q): ``mujoco.mj_fullM`` (armature included) — eq. (36);
- h(q, q̇): Coriolis, centrifugal and gravity forces, ``mujoco.mj_rne`` with q̈ = 0 — eq. (36);
- D: the diagonal viscous friction ``model.dof_damping`` — eq. (36);
- x = f(q): end-effector position and quaternion of site ``ee`` — eq. (38);
- J (geometric, 6×n: linear then angular velocity, world frame), ``mj_jac`` at the site;
- J_a (analytic, 7×n, eq. 39): ṗ = J_p q̇ and θ̇ = ½ ω ⊗ θ, i.e. J_a = [J_p; ½ E(θ) J_ω];
- J̇q̇: the site's acceleration at q̈ = 0 from MuJoCo's ``cdof_dot`` (equal to ``mj_jacDot`` times q̇).

:meth:`NominalModel.dynamics` evaluates them for N states in one ``mujoco.batch`` call (the controllers
are batched; one observation is a batch of one); the single-state helpers (``inertia``, ``bias``,
``ee_pose``, the Jacobians) call MuJoCo's ``mj_fullM``, ``mj_rne`` and ``mj_jacSite`` directly.

Generalized forces are world-frame for the base slides (Q_x, Q_y) and about z for ψ; the plant's body
wrench is F = (R(ψ)ᵀ (Q_x, Q_y), Q_ψ) (:meth:`NominalModel.base_force_to_body_wrench`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from omni_gym import kernels
from omni_gym.plant import wheel_inertia_armature, youbot_force_mapping
from omni_gym.robot.mjcf import build_spec
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["NominalModel", "Dynamics", "quat_rate_matrix"]


def quat_rate_matrix(quat: np.ndarray) -> np.ndarray:
    """E(θ) (4×3) with θ̇ = ½ E(θ) ω for a world-frame angular velocity ω: θ̇ = ½ (0, ω) ⊗ θ."""
    w, x, y, z = quat
    return np.array([[-x, -y, -z], [w, z, -y], [-z, w, x], [y, -x, w]])


@dataclass
class Dynamics:
    """The nominal model at N states (arrays with a leading N axis, dropped for one state given as 1-D);
    the end-effector fields are set only for a model with the arm on joints."""

    H: np.ndarray
    """Inertia matrices (N, n, n), eq. (36)."""
    h: np.ndarray
    """Coriolis, centrifugal and gravity forces (N, n), eq. (36)."""
    D: np.ndarray
    """Viscous friction coefficients (n), the diagonal of eq. (36)'s D."""
    J: np.ndarray | None = None
    """Geometric end-effector Jacobians (N, 6, n), linear then angular, world frame."""
    Jdot_qdot: np.ndarray | None = None
    """J̇ q̇ (N, 6)."""
    ee_position: np.ndarray | None = None
    ee_quat: np.ndarray | None = None


class NominalModel:
    """Planar base + arm nominal model (see the module docstring).

    Args:
        params: robot parameters (the same as the plant's, or deliberately different for mismatch).
        arm: ``"joints"`` (n = 8) or ``"fixed"`` (n = 3, arm welded at ``arm_q``).
        arm_q: welded arm pose for ``arm="fixed"``.
        include_wheel_inertia: add the wheels' spin inertia to the base (default True).
    """

    def __init__(
        self,
        params: YoubotParams = DEFAULT_PARAMS,
        arm: str = "joints",
        arm_q: Sequence[float] | None = None,
        include_wheel_inertia: bool = True,
    ) -> None:
        self.params = params
        self.mapping = youbot_force_mapping(params)
        armature = (0.0, 0.0, 0.0)
        if include_wheel_inertia:
            armature = tuple(wheel_inertia_armature(self.mapping, params.base.wheel_spin_inertia))
        self.include_wheel_inertia = include_wheel_inertia
        self.model = build_spec(params, "ideal", arm, arm_q, armature).compile()
        self.data = mujoco.MjData(self.model)
        self.nv = self.model.nv
        self.has_arm = arm == "joints"
        self._site = self.model.site("ee").id
        self._body = self.model.site_bodyid[self._site]
        self._H = np.zeros((self.nv, self.nv))
        self._h = np.zeros(self.nv)
        self._jac = np.zeros((6, self.nv))
        self._jacdot = np.zeros((6, self.nv))

    def set_state(self, q: np.ndarray, qdot: np.ndarray) -> None:
        """Load q, q̇ and run MuJoCo's position and velocity stages."""
        m, d = self.model, self.data
        d.qpos[:] = q
        d.qvel[:] = qdot
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)

    def dynamics(self, q: np.ndarray, qdot: np.ndarray) -> Dynamics:
        """H, h, D, J, J̇q̇ and the end-effector pose at N states (N, n) at once (eq. 36–39), from one
        ``mujoco.batch`` call; one state (n,) gives the fields of that state without the N axis.

        MuJoCo's quantities: H from MuJoCo's sparse mass matrix ``M``, h = ``qfrc_bias`` (mj_rne
        without accelerations), the site pose, J from ``Batch.jac`` (mj_jac at the site, as
        mj_jacSite). J̇q̇, which ``mujoco.batch`` has no call for, is the end effector's acceleration at
        q̈ = 0 from MuJoCo's ``cdof_dot`` and ``cvel``: the spatial acceleration Σ_j cdof_dot_j q̇_j over
        the dofs that move the end-effector body, shifted to the site (a_p = a_O + α × (p − O) + ω × v_p,
        O the subtree centre of mass the com-based vectors refer to); it equals mj_jacDot·q̇ (tested).
        """
        if np.ndim(q) == 1:
            one = self.dynamics(np.asarray(q)[None], np.asarray(qdot)[None])
            return Dynamics(*(v if k == "D" or v is None else v[0] for k, v in vars(one).items()))
        n = q.shape[0]
        m = self.model
        if getattr(self, "_batch", None) is None or self._batch.nsim != n:
            # one thread per CPU, at most N (as the vector env's physics): the simulations are independent,
            # so the result does not depend on it; at N = 128 two threads take 0.6× the time of one
            b = self._batch = mujoco.batch.Batch(m, n, nthread=min(os.cpu_count() or 1, n), persistent=False)
            # outputs are copied out only for fields bound before the call
            self._batch_fields = {f: b.bind(f) for f in ("qpos", "qvel", "M", "qfrc_bias", "site_xpos",
                                                          "site_xquat", "cvel", "cdof_dot", "subtree_com")}
            rows = np.repeat(np.arange(self.nv), m.M_rownnz)
            self._m_index = (rows, m.M_colind.copy())
            chain, body = set(), int(self._body)
            while body > 0:
                chain.add(body)
                body = int(m.body_parentid[body])
            self._ee_dofs = np.array([j for j in range(self.nv) if int(m.dof_bodyid[j]) in chain], dtype=int)
        f = self._batch_fields
        f["qpos"][:] = q
        f["qvel"][:] = qdot
        self._batch.forward(stage=int(mujoco.mjtStage.mjSTAGE_VEL))
        H = np.zeros((n, self.nv, self.nv))
        rows, cols = self._m_index
        H[:, rows, cols] = f["M"]
        H[:, cols, rows] = f["M"]
        out = Dynamics(H, f["qfrc_bias"].copy(), m.dof_damping.copy())
        if not self.has_arm:
            return out
        site, body = self._site, int(self._body)
        pos = f["site_xpos"][:, site].copy()
        quat = f["site_xquat"][:, site].copy()
        quat[quat[:, 0] < 0] *= -1.0
        jacp, jacr = self._batch.jac(body, pos)
        # J̇q̇: spatial acceleration at q̈ = 0, com-based (angular; linear at O), then at the site
        out.Jdot_qdot = kernels.site_bias_accelerations(f["cdof_dot"], np.ascontiguousarray(qdot, dtype=float),
                                                        self._ee_dofs, f["cvel"][:, body], pos,
                                                        f["subtree_com"][:, int(m.body_rootid[body])])
        out.J = np.concatenate([jacp, jacr], axis=1)
        out.ee_position, out.ee_quat = pos, quat
        return out

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """H(q), eq. (36)."""
        self.set_state(q, np.zeros(self.nv))
        H = np.zeros((self.nv, self.nv))
        mujoco.mj_fullM(self.model, self.data, H)
        return H

    def bias(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """h(q, q̇) = C(q, q̇) q̇ + g(q), eq. (36)."""
        self.set_state(q, qdot)
        h = np.zeros(self.nv)
        mujoco.mj_rne(self.model, self.data, 0, h)
        return h

    def ee_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x = f(q): end-effector position (m) and unit quaternion (w ≥ 0), eq. (38)."""
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._site])
        return d.site_xpos[self._site].copy(), (quat if quat[0] >= 0 else -quat)

    def geometric_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J (6×n): end-effector linear and angular velocity = J q̇ (world frame)."""
        self.set_state(q, np.zeros(self.nv))
        J = np.zeros((6, self.nv))
        mujoco.mj_jacSite(self.model, self.data, J[:3], J[3:], self._site)
        return J

    def analytic_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_a (7×n), eq. (39): (ṗ, θ̇) = J_a q̇ with θ̇ = ½ E(θ) ω."""
        J = self.geometric_jacobian(q)
        _, quat = self.ee_pose(q)
        return np.vstack([J[:3], 0.5 * quat_rate_matrix(quat) @ J[3:]])

    @staticmethod
    def base_force_to_body_wrench(Q: np.ndarray, yaw: float) -> np.ndarray:
        """(Q_x, Q_y, Q_ψ) world-frame generalized base force → body wrench (Fx, Fy, Mz)."""
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * Q[0] + s * Q[1], -s * Q[0] + c * Q[1], Q[2]])
