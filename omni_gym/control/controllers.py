"""The paper's controllers as policies: observation in, normalised action out.

- :class:`VehicleComputedTorque`: the vehicle's torque-mode PD of §6 (eq. 44 form) on the nominal base
  dynamics, its generalized force mapped through J_b⁺ by the environment.
- :class:`WholeBodyComputedTorque`: the task-space computed-torque law of eqs. (41)–(44) for the 8-DOF
  mobile manipulator, with an orientation error on the quaternion group and a null-space posture
  term in the two redundant degrees of freedom.

Both work from the observation alone (no access to the simulator), so they run inside wrappers and
vector environments; a batch of observations (N, n_obs) gives a batch of actions (N, n_act). They never
raise in the middle of an episode: a non-finite observation gives the zero action, and every
pseudo-inverse is damped.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Any

import numpy as np

from omni_gym import kernels
from omni_gym.control.nominal import NominalModel
from omni_gym.envs.base_tracking_v0 import BASE_OBSERVATION_STRUCTURE
from omni_gym.envs.whole_body_tracking_v0 import WHOLE_BODY_OBSERVATION_STRUCTURE
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["BaselinePolicy", "VehicleComputedTorque", "WholeBodyComputedTorque", "damped_pinv"]


def _slices(structure: dict[str, int]) -> dict[str, slice]:
    out, i = {}, 0
    for name, n in structure.items():
        out[name] = slice(i, i + n)
        i += n
    return out


def damped_pinv(A: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse Aᵀ(AAᵀ + λ²I)⁻¹: bounded near singularities."""
    return A.T @ np.linalg.inv(A @ A.T + damping**2 * np.eye(A.shape[0]))


class BaselinePolicy(abc.ABC):
    """Common policy interface: ``policy(obs)`` and SB3-style ``policy.predict(obs)``.

    Args:
        action_scale: the env's ``action_scale`` (SI value of action ±1 per entry).
        action_mode: the env's ``action_mode`` ("wrench" or "wheel_torque").
        params: robot parameters of the nominal model.
    """

    n_obs: int

    def __init__(self, action_scale: np.ndarray, action_mode: str, params: YoubotParams) -> None:
        self.action_scale = np.asarray(action_scale, dtype=np.float64)
        self.action_mode = action_mode
        self.params = params
        self.n_act = self.action_scale.size
        self.last_info: dict[str, Any] = {}

    def _to_actions(self, wrench: np.ndarray, arm_torques: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """SI base wrenches (N, 3; body frame) and arm torques (N, n_arm) → normalised actions of the env's
        action mode (wheel torques through J_b⁺, eq. 34); rows with ``ok`` False (non-finite
        observations) act zero."""
        a, saturated, _ = kernels.normalised_actions(wrench, arm_torques, ok, self.action_scale,
                                                     self.action_mode != "wrench", self.model.mapping.J_b_pinv)
        # (a row whose action is not finite, e.g. from a 1e306 error, acts zero too: never pass a NaN on)
        self.last_info["saturated"] = saturated
        self.last_info["invalid_observation"] = ~ok
        return a

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (N, n_act) float32 for observations (N, n_obs); one observation (n_obs,) is a batch of
        one (its action (n_act,), and ``last_info`` that row's). A non-finite observation acts zero."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.n_obs:
            raise ValueError(f"observation has shape {obs.shape}; expected ({self.n_obs},) or (N, {self.n_obs})")
        if obs.ndim == 2 and obs.shape[0] == 0:
            return np.zeros((0, self.n_act), dtype=np.float32)
        with np.errstate(all="ignore"):  # a row that overflows is zeroed in _to_actions
            act = self._act_batch(np.atleast_2d(obs)).astype(np.float32)
        if obs.ndim == 1:
            self.last_info = {k: v[0].item() if v.ndim == 1 else v[0] for k, v in self.last_info.items()}
            return act[0]
        return act

    @abc.abstractmethod
    def _act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Observations (N, n_obs) → normalised actions (N, n_act), filling ``last_info`` with (N, ...) arrays."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's policy interface."""
        return self(observation), None


class VehicleComputedTorque(BaselinePolicy):
    """Torque-mode PD of the paper's §6 on the nominal vehicle dynamics (eq. 44 form).

    ë = ẍ_d − K_D ė − K_P e (eq. 44, on x = (x, y, ψ)), Q = H(q) ë + h(q, q̇) (eq. 36 with the base's
    own dynamics), then F = (R(ψ)ᵀ Q_xy, Q_ψ), the body wrench that the environment maps through J_b⁺
    (eq. 34). Defaults K_P = 200, K_D = 150 are the paper's (§6); they act on accelerations, so the error
    dynamics are ë + 150 ė + 200 e = 0 (poles −1.35 and −148.7 s⁻¹).

    Args:
        kp, kd: gains (scalars or 3 values for x, y, ψ).
        include_wheel_inertia: nominal model with the wheels' spin inertia (default True).
        arm_q: pose of the welded arm in the nominal model (the env's).
    """

    n_obs = sum(BASE_OBSERVATION_STRUCTURE.values())

    def __init__(
        self,
        action_scale: np.ndarray,
        action_mode: str = "wrench",
        params: YoubotParams = DEFAULT_PARAMS,
        kp: float | Sequence[float] = 200.0,
        kd: float | Sequence[float] = 150.0,
        include_wheel_inertia: bool = True,
        arm_q: Sequence[float] | None = None,
        observation_size: int = sum(BASE_OBSERVATION_STRUCTURE.values()),
    ) -> None:
        super().__init__(action_scale, action_mode, params)
        n_min = sum(BASE_OBSERVATION_STRUCTURE.values())
        if isinstance(observation_size, bool) or not isinstance(observation_size, (int, np.integer)) \
                or observation_size < n_min:
            raise ValueError(f"observation_size must be an integer ≥ {n_min}; got {observation_size!r}")
        self.n_obs = int(observation_size)  # entries past the first n_min (base-frame errors) unused
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (3,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), (3,)).copy()
        self.model = NominalModel(params, arm="fixed", arm_q=arm_q, include_wheel_inertia=include_wheel_inertia)
        self._s = _slices(BASE_OBSERVATION_STRUCTURE)

    def _act_batch(self, obs: np.ndarray) -> np.ndarray:
        """The law for N observations in one pass: H and h of all N states from one ``mujoco.batch`` call
        (:meth:`NominalModel.dynamics`), the rest a compiled loop over the rows
        (:func:`omni_gym.kernels.vehicle_law`)."""
        s = self._s
        ok = np.isfinite(obs).all(axis=1)
        o = np.where(ok[:, None], obs, 0.0)
        q, qd = o[:, s["base_pose"]], o[:, s["base_velocity"]]
        dyn = self.model.dynamics(q, qd)
        # eq. (44), then Q = H ë + h + D q̇ and its body wrench: one compiled pass over the rows
        Q, wrench, acc = kernels.vehicle_law(o, s["base_pose"].start, s["reference_acceleration"].start,
                                             s["pose_error"].start, s["velocity_error"].start, self.kp, self.kd,
                                             dyn.H, dyn.h, dyn.D, qd)
        self.last_info = {"generalized_force": Q, "wrench": wrench, "desired_acceleration": acc}
        return self._to_actions(wrench, np.zeros((obs.shape[0], 0)), ok)


class WholeBodyComputedTorque(BaselinePolicy):
    r"""Task-space computed-torque control of the mobile manipulator, eqs. (41)–(44).

    With the end-effector task x = (p, θ) and its geometric Jacobian J (6×8):

    - error e = (p − p_d, log(θ ⊗ θ_d⁻¹)) and ė = J q̇ − ẋ_d. The paper's e = x − x_d (eq. 40) on the
      quaternion's components is not an orientation error (it is not a rotation, depends on the sign of
      θ, and has four components for three degrees of freedom); the rotation vector is used instead;
    - the reference task acceleration ë_ref = ẍ_d − K_v ė − K_p e (eq. 44), with e clamped to
      ``max_position_error`` / ``max_orientation_error`` so that a far target gives a bounded approach
      speed instead of a saturating step;
    - Q = J H⁻¹ and μ = Q (h + D q̇) − J̇ q̇ (eq. 42, D folded into h), and τ = Q^{#H}(ë_ref + μ) (eq. 43),
      where Q^{#H} = H Qᵀ (Q H Qᵀ)⁻¹ = Jᵀ Λ, Λ = (J H⁻¹ Jᵀ)⁻¹ the task-space inertia — the H-weighted
      (minimum τᵀH⁻¹τ) inverse of Q. Q is 6×8, so this is a right inverse; the paper calls it a left
      one. Λ is damped near singularities only: (J H⁻¹ Jᵀ + μI)⁻¹ with μ = λ²(1 − σ/ε)² while the
      smallest eigenvalue σ of J H⁻¹ Jᵀ is below ε = ``singular_threshold`` (1/kg), else μ = 0 (a
      constant damping would leak the posture term into the task: 1.3 mm at λ = 0.05);
    - the task part leaves h's null-space component uncompensated, so the null-space term is
      τ_0 = H acc_0 + h + D q̇; in total τ = Jᵀ Λ (ë_ref − J̇q̇) + h + D q̇ + Nᵀ H acc_0;
    - joint-limit clamping: an arm joint within ``limit_margin`` of a limit has its Jacobian column
      faded out of the task (J → J·W) and is pushed back by the limit term, so that an infeasible
      reference ends in the nearest reachable pose rather than against the joint stops;
    - the two redundant degrees of freedom (8 joints, 6 task coordinates) carry a posture term
      τ_0 = H (K_n (q_0 − q) − D_n q̇) on the arm joints (q_0 = ``posture``) plus a repulsion from joint
      limits inside ``limit_margin``, and damping −D_n q̇ on the base; it is projected with the
      dynamically consistent null space (I − Jᵀ J̄ᵀ), J̄ = H⁻¹ Jᵀ Λ, so it does not disturb the task;
    - the base part of τ, world-frame (Q_x, Q_y, Q_ψ), becomes the body wrench the env maps through J_b⁺.

    ``observation_size`` is the length of the env's observation: 67, or more with the env's
    ``include_base_frame_errors`` or ``reference_preview`` (:func:`make_baseline` reads it from the
    env); the controller reads the first 67 entries only, unless ``preview_at`` is given.

    Anticipation (not in the paper): with ``preview_at``, the index of the env's
    ``preview_position_error`` entry (an env with ``reference_preview=h``; ``make_baseline(env,
    anticipate=True)`` fills it in), the law aims at the reference h s ahead while the current
    reference is a setpoint (zero reference velocity and acceleration): e is the preview error
    (p − p_d(t + h), log(θ ⊗ θ_d(t + h)⁻¹)) there, so the robot sets off towards the next stage h s
    before the reference jumps. On a moving reference it is the paper's law. This is the expert that
    ``baselines.train``'s ``imitation`` stage clones, not the baseline: the paper's controller waits for
    the jump (§5's simulation has a jump of 1.87 m at 15 s).
    """

    n_obs = sum(WHOLE_BODY_OBSERVATION_STRUCTURE.values())

    def __init__(
        self,
        action_scale: np.ndarray,
        action_mode: str = "wrench",
        params: YoubotParams = DEFAULT_PARAMS,
        kp_position: float = 25.0,
        kd_position: float = 10.0,
        kp_orientation: float = 25.0,
        kd_orientation: float = 10.0,
        max_position_error: float = 0.3,
        max_orientation_error: float = 0.5,
        posture: Sequence[float] | None = None,
        kp_posture: float = 10.0,
        kd_posture: float = 5.0,
        limit_margin: float = 0.2,
        kp_limit: float = 50.0,
        damping: float = 0.05,
        singular_threshold: float = 0.01,
        include_wheel_inertia: bool = True,
        observation_size: int = sum(WHOLE_BODY_OBSERVATION_STRUCTURE.values()),
        preview_at: int | None = None,
    ) -> None:
        super().__init__(action_scale, action_mode, params)
        n_min = sum(WHOLE_BODY_OBSERVATION_STRUCTURE.values())
        if isinstance(observation_size, bool) or not isinstance(observation_size, (int, np.integer)) \
                or observation_size < n_min:
            raise ValueError(f"observation_size must be an integer ≥ {n_min}; got {observation_size!r}")
        self.n_obs = int(observation_size)  # entries past the first n_min (e.g. base-frame errors) unused
        if preview_at is not None and (isinstance(preview_at, bool) or not isinstance(preview_at, (int, np.integer))
                                       or not n_min <= preview_at <= self.n_obs - 6):
            raise ValueError(f"preview_at must be the index of the 6 preview entries, an integer in "
                             f"[{n_min}, {self.n_obs - 6}]; got {preview_at!r}")
        self.preview_at = None if preview_at is None else int(preview_at)
        self.kp = np.array([kp_position] * 3 + [kp_orientation] * 3, dtype=float)
        self.kd = np.array([kd_position] * 3 + [kd_orientation] * 3, dtype=float)
        self.max_position_error = float(max_position_error)
        self.max_orientation_error = float(max_orientation_error)
        self.posture = np.asarray(posture if posture is not None else params.arm.home_q, dtype=float)
        self.kp_posture, self.kd_posture = float(kp_posture), float(kd_posture)
        self.limit_margin, self.kp_limit = float(limit_margin), float(kp_limit)
        self.damping = float(damping)
        self.singular_threshold = float(singular_threshold)
        self.ranges = params.arm.ranges
        self._lo, self._hi = np.ascontiguousarray(self.ranges[:, 0]), np.ascontiguousarray(self.ranges[:, 1])
        self.model = NominalModel(params, arm="joints", include_wheel_inertia=include_wheel_inertia)
        self._s = _slices(WHOLE_BODY_OBSERVATION_STRUCTURE)

    def _act_batch(self, obs: np.ndarray) -> np.ndarray:
        """The law (class docstring) for N observations in one pass: the nominal model of all N states from
        one ``mujoco.batch`` call (:meth:`NominalModel.dynamics`); the task side and the torques are
        compiled loops over the rows (:func:`omni_gym.kernels.whole_body_task`,
        :func:`~omni_gym.kernels.whole_body_torques`), around NumPy's batched H⁻¹, eigenvalues and Λ."""
        s = self._s
        ok = np.isfinite(obs).all(axis=1)
        o = np.where(ok[:, None], obs, 0.0)
        q, qd = o[:, s["q"]], o[:, s["qdot"]]
        dyn = self.model.dynamics(q, qd)
        H = dyn.H
        # the task error, ë_ref (eq. 44), J·W, the bias and the null-space acceleration: one compiled pass
        e, acc_ref, Jw, bias, acc0 = kernels.whole_body_task(
            o, s["q"].start, s["qdot"].start, s["reference_position"].start, s["reference_quat"].start,
            s["reference_velocity"].start, s["reference_acceleration"].start,
            -1 if self.preview_at is None else self.preview_at, dyn.ee_position, dyn.ee_quat, dyn.J, self.kp,
            self.kd, self.max_position_error, self.max_orientation_error, self._lo, self._hi, self.limit_margin,
            self.posture, self.kp_posture, self.kd_posture, self.kp_limit, dyn.h, dyn.D)
        Hinv = np.linalg.inv(H)
        A = Jw @ Hinv @ Jw.transpose(0, 2, 1)
        lam_min = np.linalg.eigvalsh(A)[:, 0]
        mu_damp = self.damping**2 * np.maximum(0.0, 1.0 - lam_min / self.singular_threshold) ** 2
        Lam = np.linalg.inv(A + mu_damp[:, None, None] * np.eye(6))
        # eqs. (42)–(43) and the null-space term, and the base part's body wrench: one compiled pass
        tau, wrench = kernels.whole_body_torques(H, Hinv, Jw, Lam, acc_ref, dyn.Jdot_qdot, bias, acc0, q[:, 2])
        self.last_info = {"generalized_force": tau, "wrench": wrench, "task_error": e}
        return self._to_actions(wrench, tau[:, 3:], ok)
