"""The paper's force-mapping operator, for any set of wheels (Obregon-Flores & Morales-Díaz, §2).

From a list of wheels (pose in the base frame, radius, roller angle) this module builds, as pure
functions named after the paper:

- the adjoint map Ad_X and its dual Ad*_X = Gᵀ (eqs. 1–4) that carry a wheel's wrench to the base,
- each wheel's wrench per unit motor torque (eqs. 6–7, corrected, see below) and Λ_x, Λ_y, Λ_z (9–11),
- the operators A, B, C (12–16) and the torque distribution J (17),
- the M-weighted pseudo-inverse C_M⁺, C^♯ and the projector N_c (26–28),
- J_b (32) and its pseudo-inverse J_b⁺ (34), the map from a generalized base wrench to wheel torques.

Conventions: base frame x forward, y left, z up. Wrenches are ordered F = (f, n) = (fx, fy, fz, nx,
ny, nz) and twists ν = (v, ω), so that F·ν is power; the paper orders twists (ω, v) in eq. (2) but
wrenches (f, n) in eq. (4) and (6); one ordering is used here for both.

Where the paper cannot be followed literally, the code does the following instead:

1. **Lateral wheel forces (eqs. 6–8).** The paper's f_y for wheels 1, 3 and 2, 4 are equal and opposite,
   so they cancel in eq. (5) for wheel frames aligned with the base: the B·τ_b term of eq. (16) is zero
   and J of eq. (17) could not produce a sideways force. Here a wheel's lateral force is derived from its
   roller direction: the floor can push a roller only along the roller's spin axis a (it rolls freely
   across it), and a motor torque τ needs a force of τ/(r·sin∠(a, axle)) along a to balance it. In the
   wheel frame that is f = (τ/r)·(1, cot γ) with γ the signed angle from the axle to a: τ_b = Γ·τ_m,
   Γ = diag(cot γ_i), replacing the averaged τ_b of eq. (8). γ = ±45° is a mecanum wheel, 90° an omni
   wheel (f_y = 0), 0° a conventional fixed wheel (no rollers: its lateral force is a constraint force,
   added to C, see 2).
2. **Cᵀ M⁻¹ C is singular (eqs. 25–27).** C maps the w normal forces f_zi to the base; for w > 3 its
   columns span only (fz, nx, ny), so C (6×w) has rank 3 and Cᵀ M⁻¹ C (w×w) cannot be inverted. Here C̄,
   an orthonormal basis of C's column space (6×r), is used in eqs. (26)–(28): C_M⁺ = (C̄ᵀM⁻¹C̄)⁻¹C̄ᵀM⁻¹,
   which gives the same projector N_c (it depends only on the span of C).
3. **N_c or N_cᵀ in eq. (32).** Multiplying eq. (30) by M gives M·ν̇ = M·N_cᵀ·M⁻¹(Jτ − h) = N_c(Jτ − h),
   since M N_cᵀ M⁻¹ = I − C C_M⁺ = N_c; the paper writes N_cᵀ. The wrench projector is N_c (its range is
   the wrenches that do work on admissible motions); N_cᵀ projects twists. Here J_b = N_c·J, which equals
   the paper's N_cᵀ·J only when the constraint directions are M-orthogonal to the admissible ones.
4. **Reduced coordinates.** The paper's J_b is 6×w with rank m − r; eq. (37) uses the (m−r)×w operator.
   :func:`reduce_to_admissible` expresses J_b in a basis E of the admissible twists (null space of Cᵀ):
   J_b,r = Eᵀ·N_c·J. For wheels with rollers E is (vx, vy, ωz) and J_b,r is the familiar 3×w matrix that
   maps wheel torques to (Fx, Fy, Mz). Note Eᵀ C = 0, so Eᵀ N_c J = Eᵀ J: the projector does not change the
   reduced operator, whatever M is.

J_b⁺ (eq. 34) is the Moore–Penrose pseudo-inverse, the minimum-norm wheel torques for a wrench. The
null space of the youBot's J_b is (1, 1, −1, −1) in the order FL, FR, RL, RR: front wheels forward,
rear wheels backward, squeezing against each other. (Some write (1, −1, −1, 1); with this J_b that vector
gives Fy = −4/r, so it is not in the null space. The tests check (1, 1, −1, −1).)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Wheel",
    "ForceMapping",
    "skew",
    "adjoint",
    "dual_adjoint",
    "wheel_frame",
    "wheel_wrench_per_torque",
    "operators_abc",
    "torque_distribution",
    "spatial_inertia",
    "constraint_pseudo_inverse",
    "null_space_projector",
    "jb_operator",
    "reduce_to_admissible",
    "mecanum_wheels",
    "omni_wheels",
]

_FIXED_EPS = 1e-9


@dataclass(frozen=True)
class Wheel:
    """One wheel of an omnidirectional vehicle.

    Attributes:
        position: axle centre in the base frame (m).
        radius: wheel radius r (m).
        roller_angle: signed angle γ (rad) between the wheel axle y_w and the spin axis a of the
            roller touching the floor, a = sin γ·x_w + cos γ·y_w (so γ turns the axle towards the
            rolling direction, clockwise seen from above): ±π/4 mecanum, π/2 omni, 0 a conventional
            (fixed) wheel.
        heading: angle (rad) of the wheel's rolling direction x_w from the base x axis, about +z; the
            axle is y_w and positive torque drives along +x_w.
    """

    position: tuple[float, float, float]
    radius: float
    roller_angle: float
    heading: float = 0.0

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise ValueError(f"wheel radius must be positive, got {self.radius}")
        if len(self.position) != 3:
            raise ValueError(f"wheel position must have 3 entries, got {self.position}")

    @property
    def is_fixed(self) -> bool:
        """True for a conventional wheel (no rollers): its lateral force is a constraint force."""
        return abs(math.sin(self.roller_angle)) < _FIXED_EPS


def skew(v: Sequence[float]) -> np.ndarray:
    """S(v): the skew-symmetric matrix with S(v)·u = v × u (so(3))."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def adjoint(R: np.ndarray, d: Sequence[float]) -> np.ndarray:
    """Ad_X for X = (R, d), eqs. (1)–(2), acting on twists ordered (v, ω).

    With frame {i} at position d and orientation R in frame {b}, Ad_X maps a twist expressed in {i}
    to {b}: ω_b = R ω_i, v_b = R v_i + d × (R ω_i).
    """
    R = np.asarray(R, dtype=float)
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[:3, 3:] = skew(d) @ R
    out[3:, 3:] = R
    return out


def dual_adjoint(R: np.ndarray, d: Sequence[float]) -> np.ndarray:
    """Gᵀ = Ad*_X, eq. (4): maps a wrench (f, n) expressed in frame {i} to frame {b}.

    f_b = R f_i, n_b = R n_i + d × (R f_i). It is the transpose of the inverse adjoint G = Ad_X⁻¹ (in
    the (v, ω) twist ordering used here), so wrench and twist transforms preserve power. The paper's
    eq. (4) writes the same operator for X read as the pose of {b} in {i}, hence its Rᵀ.
    """
    R = np.asarray(R, dtype=float)
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, :3] = skew(d) @ R
    out[3:, 3:] = R
    return out


def wheel_frame(wheel: Wheel) -> tuple[np.ndarray, np.ndarray]:
    """(R_b^wi, d_b^wi): frame Σ_wi at the wheel's floor contact point, x_w along the rolling direction.

    The contact point lies a radius below the axle centre; forces act there (the paper's d = [d ℓ h]).
    """
    c, s = math.cos(wheel.heading), math.sin(wheel.heading)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x, y, z = wheel.position
    return R, np.array([x, y, z - wheel.radius])


LAMBDA_X = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
"""Λ_x of eq. (9) times r: a unit force along the wheel's rolling direction."""
LAMBDA_Y = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
"""Λ_y of eq. (10) times r: a unit force along the wheel's axle."""
LAMBDA_Z = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
"""Λ_z of eq. (11): a unit normal force at the contact."""


def wheel_wrench_per_torque(wheel: Wheel) -> np.ndarray:
    """F_wi / τ_mi in the wheel frame, eqs. (6)–(7) corrected (module docstring, item 1).

    (1/r)·(1, cot γ, 0, 0, 0, 0); a fixed wheel's lateral force is a constraint force, not a function
    of τ, so its f_y entry is 0 here.
    """
    lateral = 0.0 if wheel.is_fixed else 1.0 / math.tan(wheel.roller_angle)
    return (LAMBDA_X + lateral * LAMBDA_Y) / wheel.radius


def operators_abc(wheels: Sequence[Wheel]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C of eqs. (12)–(15) and Γ, the roller ratio that gives τ_b = Γ τ_m (replaces eq. 8).

    Returns:
        A (6×w): a_i = G_iᵀ Λ_x / r, the wrench of a unit motor torque pushing along x_w.
        B (6×w): b_i = G_iᵀ Λ_y / r, the wrench of a unit "lateral torque" τ_bi.
        C (6×k): the constraint wrenches: c_i = G_iᵀ Λ_z for each wheel's normal force, then one
            G_iᵀ Λ_y column for each fixed wheel's lateral (no-slip) force; k = w + #fixed.
        Γ (w×w): diag(cot γ_i), 0 for fixed wheels.
    """
    w = len(wheels)
    if w == 0:
        raise ValueError("need at least one wheel")
    A = np.zeros((6, w))
    B = np.zeros((6, w))
    C_cols = []
    lateral_cols = []
    gamma = np.zeros(w)
    for i, wheel in enumerate(wheels):
        Gt = dual_adjoint(*wheel_frame(wheel))
        A[:, i] = Gt @ LAMBDA_X / wheel.radius
        B[:, i] = Gt @ LAMBDA_Y / wheel.radius
        C_cols.append(Gt @ LAMBDA_Z)
        if wheel.is_fixed:
            lateral_cols.append(Gt @ LAMBDA_Y)
        else:
            gamma[i] = 1.0 / math.tan(wheel.roller_angle)
    C = np.column_stack(C_cols + lateral_cols)
    return A, B, C, np.diag(gamma)


def torque_distribution(wheels: Sequence[Wheel]) -> np.ndarray:
    """J of eq. (17): F_m = J τ_m with J = A + B Γ (eq. 16 with τ_a = τ_m, τ_b = Γ τ_m). 6×w."""
    A, B, _, gamma = operators_abc(wheels)
    return A + B @ gamma


def spatial_inertia(mass: float, com: Sequence[float], inertia_com: np.ndarray) -> np.ndarray:
    """M of eq. (22) about the base origin, for twists (v, ω): M = [[mI, −mS(c)], [mS(c), I_c − mS(c)²]]."""
    S = skew(com)
    M = np.zeros((6, 6))
    M[:3, :3] = mass * np.eye(3)
    M[:3, 3:] = -mass * S
    M[3:, :3] = mass * S
    M[3:, 3:] = np.asarray(inertia_com, dtype=float) - mass * S @ S
    return M


def _column_basis(C: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """C̄: an orthonormal basis of the column space of C (module docstring, item 2)."""
    U, s, _ = np.linalg.svd(C, full_matrices=False)
    rank = int(np.sum(s > tol * max(1.0, s[0])))
    return U[:, :rank]


def constraint_pseudo_inverse(C: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C_M⁺ (eq. 26), C^♯ (eq. 27) and M_c⁻¹, on the column basis C̄ of C.

    Returns (C̄, C_M⁺, C^♯) with C_M⁺ = (C̄ᵀM⁻¹C̄)⁻¹C̄ᵀM⁻¹ (r×6), C^♯ = (C_M⁺)ᵀ, so C_M⁺ C̄ = I and
    C̄ᵀ C^♯ = I. The paper's M_c⁻¹ = [CᵀM⁻¹C]⁻¹ does not exist for four wheels; (C̄ᵀM⁻¹C̄)⁻¹ is used.
    """
    Cb = _column_basis(C)
    Minv = np.linalg.inv(M)
    Mc = Cb.T @ Minv @ Cb
    CM_plus = np.linalg.solve(Mc, Cb.T @ Minv)
    return Cb, CM_plus, CM_plus.T


def null_space_projector(C: np.ndarray, M: np.ndarray) -> np.ndarray:
    """N_c = I − C C_M⁺, eq. (28): removes from a wrench what the constraint forces absorb.

    N_c C = 0 and C_M⁺ N_c = 0; rank N_c = 6 − rank C, the number of admissible motions.
    """
    Cb, CM_plus, _ = constraint_pseudo_inverse(C, M)
    return np.eye(6) - Cb @ CM_plus


def jb_operator(wheels: Sequence[Wheel], M: np.ndarray) -> np.ndarray:
    """J_b = N_c J, eq. (32) corrected to N_c (module docstring, item 3): 6×w, F = J_b τ_m."""
    _, _, C, _ = operators_abc(wheels)
    return null_space_projector(C, M) @ torque_distribution(wheels)


def admissible_basis(C: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """E: an orthonormal basis (6×(6−r)) of the admissible twists, the null space of Cᵀ (eq. 19).

    Where that null space is the planar (vx, vy, ωz) subspace, E is returned as exactly those three
    axes in that order, so that reduced wrenches read (Fx, Fy, Mz).
    """
    planar = np.zeros((6, 3))
    planar[0, 0] = planar[1, 1] = planar[5, 2] = 1.0
    Cb = _column_basis(C, tol)
    if Cb.shape[1] == 3 and np.allclose(Cb.T @ planar, 0.0, atol=1e-9):
        return planar
    U, s, _ = np.linalg.svd(Cb, full_matrices=True)
    return U[:, Cb.shape[1]:]


def reduce_to_admissible(Jb: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J_b,r, E): J_b in the admissible coordinates, J_b,r = Eᵀ J_b ((m−r)×w), eq. (37)'s J_b."""
    E = admissible_basis(C)
    return E.T @ Jb, E


@dataclass(frozen=True)
class ForceMapping:
    """The force-mapping operators of one vehicle, computed once.

    Attributes:
        wheels: the wheels, in order.
        J: torque distribution, eq. (17), 6×w.
        C: constraint operator, eq. (15) (plus fixed-wheel lateral constraints), 6×k.
        N_c: null-space projector of C, eq. (28), 6×6.
        E: admissible twist basis, 6×(6−r).
        J_b: reduced J_b = Eᵀ N_c J, eqs. (32), (37): wheel torques → generalized base force, (6−r)×w.
        J_b_pinv: J_b⁺, eq. (34): generalized base force → minimum-norm wheel torques, w×(6−r).
        null_space: orthonormal basis of J_b's null space, w×(w − rank J_b): torques that do nothing.
    """

    wheels: tuple[Wheel, ...]
    J: np.ndarray
    C: np.ndarray
    N_c: np.ndarray
    E: np.ndarray
    J_b: np.ndarray
    J_b_pinv: np.ndarray
    null_space: np.ndarray

    @classmethod
    def from_wheels(cls, wheels: Sequence[Wheel], M: np.ndarray | None = None) -> ForceMapping:
        """Build every operator. M is the vehicle's spatial inertia (eq. 22); only N_c depends on it
        (the reduced J_b does not, module docstring item 4); default: unit mass and inertia."""
        wheels = tuple(wheels)
        M = np.eye(6) if M is None else np.asarray(M, dtype=float)
        if M.shape != (6, 6):
            raise ValueError(f"M must be 6×6, got {M.shape}")
        J = torque_distribution(wheels)
        _, _, C, _ = operators_abc(wheels)
        N_c = null_space_projector(C, M)
        J_b, E = reduce_to_admissible(N_c @ J, C)
        _, s, Vt = np.linalg.svd(J_b)
        rank = int(np.sum(s > 1e-10 * s[0]))
        return cls(wheels, J, C, N_c, E, J_b, np.linalg.pinv(J_b), Vt[rank:].T)

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    def wrench(self, wheel_torques: np.ndarray) -> np.ndarray:
        """F = J_b τ_m (eq. 32): generalized base force of the wheel torques (last axis w)."""
        return np.asarray(wheel_torques) @ self.J_b.T

    def wheel_torques(self, wrench: np.ndarray) -> np.ndarray:
        """τ_m = J_b⁺ F (eq. 34): minimum-norm wheel torques producing the generalized force F."""
        return np.asarray(wrench) @ self.J_b_pinv.T

    def wheel_speeds(self, twist: np.ndarray) -> np.ndarray:
        """Wheel angular velocities of a base twist in admissible coordinates: ω = J_bᵀ ν (power)."""
        return np.asarray(twist) @ self.J_b


def mecanum_wheels(
    positions: Sequence[Sequence[float]], radius: float, roller_angles: Sequence[float]
) -> list[Wheel]:
    """Wheels with axles along the base y axis (heading 0), e.g. the youBot's four mecanum wheels."""
    return [Wheel(tuple(map(float, p)), radius, float(g)) for p, g in zip(positions, roller_angles, strict=True)]


def omni_wheels(n: int, distance: float, radius: float, height: float = 0.0, offset: float = 0.0) -> list[Wheel]:
    """n omni wheels (γ = 90°) evenly spaced on a circle, rolling tangentially (kiwi drive for n = 3).

    Wheel i sits at angle θ_i = offset + 2πi/n and rolls along the tangent θ_i + π/2.
    """
    wheels = []
    for i in range(n):
        th = offset + 2 * math.pi * i / n
        pos = (distance * math.cos(th), distance * math.sin(th), height)
        wheels.append(Wheel(pos, radius, math.pi / 2, heading=th + math.pi / 2))
    return wheels
