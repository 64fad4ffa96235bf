"""Unit tests of omni_gym.mapping (the paper's §2 force-mapping operator), against closed forms.

Closed forms for the youBot (the standard mecanum J_b with l = a + b); the others are derived in the test
bodies from first principles (geometry, power balance, constrained dynamics).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_gym.mapping import (
    ForceMapping,
    Wheel,
    adjoint,
    constraint_pseudo_inverse,
    dual_adjoint,
    jb_operator,
    mecanum_wheels,
    null_space_projector,
    omni_wheels,
    operators_abc,
    reduce_to_admissible,
    skew,
    spatial_inertia,
    torque_distribution,
    wheel_wrench_per_torque,
)
from omni_gym.plant import youbot_force_mapping
from omni_gym.robot.params import DEFAULT_PARAMS

R_W = DEFAULT_PARAMS.base.wheel_radius
A_HALF = 0.228
B_HALF = 0.158
L = A_HALF + B_HALF
TIGHT = dict(rtol=1e-12, atol=1e-12)

# index of (vx, vy, vz, wx, wy, wz) in a 6-vector twist / (fx, fy, fz, nx, ny, nz) wrench
VX, VY, VZ, WX, WY, WZ = range(6)


def _youbot_direct() -> ForceMapping:
    b = DEFAULT_PARAMS.base
    wheels = mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles)
    return ForceMapping.from_wheels(wheels)


YOUBOT_BUILDERS = {
    "plant.youbot_force_mapping": youbot_force_mapping,
    "mecanum_wheels": _youbot_direct,
}


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _nontrivial_inertia() -> np.ndarray:
    """A spatial inertia with a COM offset in all three axes and a full (non-diagonal) inertia."""
    Ic = np.array([[0.9, 0.12, -0.05], [0.12, 1.4, 0.08], [-0.05, 0.08, 1.9]])
    return spatial_inertia(31.8, (0.04, -0.015, 0.12), Ic)


# ----------------------------------------------------------------------------- youBot closed forms
@pytest.mark.parametrize("builder", list(YOUBOT_BUILDERS.values()), ids=list(YOUBOT_BUILDERS))
def test_youbot_jb_closed_form(builder):
    fm = builder()
    r = R_W
    expected = np.array([
        [1, 1, 1, 1],
        [-1, 1, 1, -1],
        [-L, L, -L, L],
    ]) / r
    assert fm.J_b.shape == (3, 4)
    np.testing.assert_allclose(fm.J_b, expected, **TIGHT)
    # component form of the facts file, on a random torque vector
    tau = np.random.default_rng(1).standard_normal(4)
    t1, t2, t3, t4 = tau
    F = fm.wrench(tau)
    np.testing.assert_allclose(F, [(t1 + t2 + t3 + t4) / r, (-t1 + t2 + t3 - t4) / r,
                                   L * (-t1 + t2 - t3 + t4) / r], **TIGHT)
    # the admissible coordinates are (vx, vy, wz), in that order
    E = np.zeros((6, 3))
    E[VX, 0] = E[VY, 1] = E[WZ, 2] = 1.0
    np.testing.assert_array_equal(fm.E, E)


@pytest.mark.parametrize("builder", list(YOUBOT_BUILDERS.values()), ids=list(YOUBOT_BUILDERS))
def test_youbot_jb_pinv_closed_form(builder):
    fm = builder()
    r = R_W
    expected = (r / 4) * np.array([
        [1, -1, -1 / L],
        [1, 1, 1 / L],
        [1, 1, -1 / L],
        [1, -1, 1 / L],
    ])
    assert fm.J_b_pinv.shape == (4, 3)
    np.testing.assert_allclose(fm.J_b_pinv, expected, **TIGHT)
    Fx, Fy, Mz = 3.0, -2.0, 0.7
    np.testing.assert_allclose(
        fm.wheel_torques(np.array([Fx, Fy, Mz])),
        (r / 4) * np.array([Fx - Fy - Mz / L, Fx + Fy + Mz / L,
                            Fx + Fy - Mz / L, Fx - Fy + Mz / L]),
        **TIGHT)


def test_youbot_wheel_speeds_closed_form():
    """r·ω = R·(vx, vy, wz) with R from the facts file."""
    fm = youbot_force_mapping()
    R = np.array([[1, -1, -L], [1, 1, L], [1, 1, -L], [1, -1, L]])
    nu = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(R_W * fm.wheel_speeds(nu), R @ nu, **TIGHT)


# ----------------------------------------------------------------------------- J_b J_b⁺ = I
VEHICLES = {
    "youbot": lambda: youbot_force_mapping(),
    "kiwi": lambda: ForceMapping.from_wheels(omni_wheels(3, 0.2, 0.05)),
    "kiwi_offset": lambda: ForceMapping.from_wheels(
        omni_wheels(3, 0.31, 0.04, height=0.03, offset=0.4)),
    "omni4": lambda: ForceMapping.from_wheels(omni_wheels(4, 0.25, 0.05)),
}


@pytest.mark.parametrize("make", list(VEHICLES.values()), ids=list(VEHICLES))
def test_jb_right_inverse(make):
    fm = make()
    assert fm.J_b.shape == (3, fm.n_wheels)
    np.testing.assert_allclose(fm.J_b @ fm.J_b_pinv, np.eye(3), atol=1e-12)
    # J_b⁺ is the Moore–Penrose inverse: torques are orthogonal to the null space
    if fm.null_space.size:
        np.testing.assert_allclose(fm.null_space.T @ fm.J_b_pinv, 0.0, atol=1e-12)


@pytest.mark.parametrize("distance, radius, offset", [(0.2, 0.05, 0.0), (0.31, 0.04, 0.4)])
def test_kiwi_closed_form(distance, radius, offset):
    """Wheel i at θ_i rolling along θ_i + π/2: J_b column [−sin θ_i, cos θ_i, d]/r."""
    fm = ForceMapping.from_wheels(omni_wheels(3, distance, radius, offset=offset))
    th = offset + 2 * np.pi * np.arange(3) / 3
    expected = np.vstack([-np.sin(th), np.cos(th), np.full(3, distance)]) / radius
    np.testing.assert_allclose(fm.J_b, expected, **TIGHT)
    assert fm.J_b.shape == (3, 3)
    assert np.linalg.matrix_rank(fm.J_b) == 3
    assert abs(np.linalg.det(fm.J_b)) > 1.0
    np.testing.assert_allclose(fm.J_b_pinv, np.linalg.inv(fm.J_b), rtol=1e-10, atol=1e-12)
    assert fm.null_space.shape == (3, 0)


def _assert_null_space(fm: ForceMapping, direction) -> None:
    v = np.asarray(direction, dtype=float)
    v /= np.linalg.norm(v)
    assert fm.null_space.shape == (fm.n_wheels, 1)
    n = fm.null_space[:, 0]
    assert abs(abs(n @ v) - 1.0) < 1e-12
    np.testing.assert_allclose(fm.J_b @ v, 0.0, atol=1e-12)


def test_youbot_null_space():
    """The torques that do nothing: front wheels forward, rear wheels backward, (1, 1, −1, −1).

    Not (1, −1, −1, 1) as the facts file and the mapping module docstring say: with the facts
    file's own J_b that vector gives Fy = −4/r.
    """
    fm = youbot_force_mapping()
    _assert_null_space(fm, (1, 1, -1, -1))
    np.testing.assert_allclose(fm.wrench(np.array([1.0, -1.0, -1.0, 1.0])), [0.0, -4.0 / R_W, 0.0],
                               atol=1e-12)


def test_omni4_null_space():
    _assert_null_space(ForceMapping.from_wheels(omni_wheels(4, 0.25, 0.05)), (1, -1, 1, -1))


# ----------------------------------------------------------------------------- N_c (eq. 28)
def test_null_space_projector_properties():
    b = DEFAULT_PARAMS.base
    wheels = mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles)
    _, _, C, _ = operators_abc(wheels)
    M = _nontrivial_inertia()
    assert C.shape == (6, 4)
    rank_c = np.linalg.matrix_rank(C)
    assert rank_c == 3  # four normal forces span only (fz, nx, ny)

    N = null_space_projector(C, M)
    Cb, CM_plus, C_sharp = constraint_pseudo_inverse(C, M)
    np.testing.assert_allclose(N @ C, 0.0, atol=1e-12)
    np.testing.assert_allclose(CM_plus @ N, 0.0, atol=1e-12)
    np.testing.assert_allclose(N @ N, N, atol=1e-12)
    assert np.linalg.matrix_rank(N) == 6 - rank_c == 3
    np.testing.assert_allclose(CM_plus @ Cb, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(C_sharp, CM_plus.T)
    # module docstring item 3: M N_cᵀ M⁻¹ = N_c
    np.testing.assert_allclose(M @ N.T @ np.linalg.inv(M), N, atol=1e-12)
    # C_M⁺ is M⁻¹-weighted: it is not the plain pseudo-inverse of C̄ for this M
    assert not np.allclose(CM_plus, np.linalg.pinv(Cb), atol=1e-3)


def test_jb_independent_of_inertia_but_projector_is_not():
    b = DEFAULT_PARAMS.base
    wheels = mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles)
    M = _nontrivial_inertia()
    fm_unit = ForceMapping.from_wheels(wheels)
    fm_M = ForceMapping.from_wheels(wheels, M)
    # the 6×6 projector depends on M ...
    assert np.abs(fm_unit.N_c - fm_M.N_c).max() > 1e-2
    # ... and so does the 6×w J_b = N_c J of eq. (32) ...
    assert np.abs(jb_operator(wheels, np.eye(6)) - jb_operator(wheels, M)).max() > 1e-2
    # ... but not its admissible part (docstring item 4)
    np.testing.assert_allclose(fm_M.J_b, fm_unit.J_b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fm_M.J_b_pinv, fm_unit.J_b_pinv, rtol=1e-12, atol=1e-12)
    Jr, E = reduce_to_admissible(jb_operator(wheels, M), fm_M.C)
    np.testing.assert_allclose(Jr, fm_unit.J_b, rtol=1e-12, atol=1e-12)


def test_nc_j_is_constrained_dynamics():
    """M ν̇ = N_c J τ solves M ν̇ = Jτ + Cλ, Cᵀν̇ = 0 (eqs. 23–32), for a non-trivial M."""
    b = DEFAULT_PARAMS.base
    wheels = mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles)
    M = _nontrivial_inertia()
    _, _, C, _ = operators_abc(wheels)
    J = torque_distribution(wheels)
    tau = np.array([0.7, -1.1, 0.4, 2.0])
    k = C.shape[1]
    kkt = np.block([[M, -C], [-C.T, np.zeros((k, k))]])
    rhs = np.concatenate([J @ tau, np.zeros(k)])
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]  # λ is not unique (rank C = 3 < 4)
    nu_dot = sol[:6]
    np.testing.assert_allclose(C.T @ nu_dot, 0.0, atol=1e-10)
    np.testing.assert_allclose(M @ nu_dot, null_space_projector(C, M) @ J @ tau, atol=1e-10)
    # and in admissible coordinates: (Eᵀ M E) q̈ = J_b τ
    fm = ForceMapping.from_wheels(wheels, M)
    q_ddot = fm.E.T @ nu_dot
    np.testing.assert_allclose(fm.E @ q_ddot, nu_dot, atol=1e-10)
    np.testing.assert_allclose(fm.E.T @ M @ fm.E @ q_ddot, fm.J_b @ tau, atol=1e-10)


# ----------------------------------------------------------------------------- spatial algebra
def test_skew_is_cross_product():
    rng = np.random.default_rng(2)
    v, u = rng.standard_normal(3), rng.standard_normal(3)
    np.testing.assert_allclose(skew(v) @ u, np.cross(v, u), **TIGHT)
    np.testing.assert_allclose(skew(v), -skew(v).T)


def test_adjoint_concrete_example():
    """Frame {i} at d = (1, 0, 0), R = I: spinning about its z moves {b}'s origin along −y."""
    Ad = adjoint(np.eye(3), (1.0, 0.0, 0.0))
    nu_b = Ad @ np.array([0, 0, 0, 0, 0, 1.0])
    np.testing.assert_allclose(nu_b, [0, -1, 0, 0, 0, 1], **TIGHT)
    # a force +y at (1, 0, 0) is a moment +z about {b}'s origin
    F_b = dual_adjoint(np.eye(3), (1.0, 0.0, 0.0)) @ np.array([0, 1.0, 0, 0, 0, 0])
    np.testing.assert_allclose(F_b, [0, 1, 0, 0, 0, 1], **TIGHT)


def test_adjoint_power_and_inverses():
    rng = np.random.default_rng(3)
    for _ in range(5):
        R, d = _rotation(rng), rng.standard_normal(3)
        Ad, Ads = adjoint(R, d), dual_adjoint(R, d)
        nu_i, F_i = rng.standard_normal(6), rng.standard_normal(6)
        nu_b, F_b = Ad @ nu_i, Ads @ F_i
        assert math.isclose(F_b @ nu_b, F_i @ nu_i, rel_tol=1e-12, abs_tol=1e-12)
        # inverse pose X⁻¹ = (Rᵀ, −Rᵀd)
        Ad_inv = adjoint(R.T, -R.T @ d)
        np.testing.assert_allclose(Ad_inv @ Ad, np.eye(6), atol=1e-12)
        np.testing.assert_allclose(Ad @ Ad_inv, np.eye(6), atol=1e-12)
        np.testing.assert_allclose(dual_adjoint(R.T, -R.T @ d) @ Ads, np.eye(6), atol=1e-12)
        # Ad*_X = (Ad_X⁻¹)ᵀ = G ᵀ
        np.testing.assert_allclose(Ads, np.linalg.inv(Ad).T, atol=1e-12)
        np.testing.assert_allclose(Ads, Ad_inv.T, atol=1e-12)
        # composition: Ad_{X1 X2} = Ad_X1 Ad_X2
        R2, d2 = _rotation(rng), rng.standard_normal(3)
        np.testing.assert_allclose(adjoint(R @ R2, R @ d2 + d), Ad @ adjoint(R2, d2), atol=1e-12)
        np.testing.assert_allclose(dual_adjoint(R @ R2, R @ d2 + d), Ads @ dual_adjoint(R2, d2),
                                   atol=1e-12)


def test_spatial_inertia_matches_point_masses():
    """M of eq. (22) equals Σ m_k [[I, −S(p)], [S(p), −S(p)²]] for a cloud of point masses."""
    rng = np.random.default_rng(4)
    p = rng.standard_normal((7, 3)) * 0.3 + np.array([0.1, -0.05, 0.2])
    m = rng.uniform(0.5, 2.0, 7)
    M_ref = np.zeros((6, 6))
    for mk, pk in zip(m, p, strict=True):
        S = skew(pk)
        M_ref += mk * np.block([[np.eye(3), -S], [S, -S @ S]])
    mass = m.sum()
    com = (m[:, None] * p).sum(0) / mass
    Ic = sum(mk * ((pk - com) @ (pk - com) * np.eye(3) - np.outer(pk - com, pk - com))
             for mk, pk in zip(m, p, strict=True))
    np.testing.assert_allclose(spatial_inertia(mass, com, Ic), M_ref, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- power balance
@pytest.mark.parametrize("make", list(VEHICLES.values()), ids=list(VEHICLES))
def test_power_balance(make):
    fm = make()
    rng = np.random.default_rng(5)
    for _ in range(10):
        nu, tau = rng.standard_normal(3), rng.standard_normal(fm.n_wheels)
        assert math.isclose(fm.wrench(tau) @ nu, tau @ fm.wheel_speeds(nu), rel_tol=1e-12,
                            abs_tol=1e-12)
        assert math.isclose((fm.J_b @ tau) @ nu, tau @ fm.wheel_speeds(nu), rel_tol=1e-12,
                            abs_tol=1e-12)
    # batched calls (last axis) agree with single calls
    T = rng.standard_normal((5, fm.n_wheels))
    np.testing.assert_allclose(fm.wrench(T), np.stack([fm.J_b @ t for t in T]), **TIGHT)


# ----------------------------------------------------------------------------- differential drive
def _diff_drive(caster: bool = False) -> list[Wheel]:
    wheels = [Wheel((0.0, 0.2, 0.0), 0.05, 0.0), Wheel((0.0, -0.2, 0.0), 0.05, 0.0)]
    if caster:  # a third support: an omni wheel at the back, rolling along x
        wheels.append(Wheel((-0.3, 0.0, 0.0), 0.05, math.pi / 2))
    return wheels


def _projector(E: np.ndarray) -> np.ndarray:
    return E @ np.linalg.pinv(E)


def test_differential_drive_with_caster_has_two_admissible_motions():
    fm = ForceMapping.from_wheels(_diff_drive(caster=True))
    assert fm.E.shape == (6, 2)
    assert fm.J_b.shape == (2, 3)
    P = np.zeros((6, 6))
    P[VX, VX] = P[WZ, WZ] = 1.0
    np.testing.assert_allclose(_projector(fm.E), P, atol=1e-12)  # E spans vx and wz
    # in (vx, wz): left wheel forward → +Fx, −Mz (turns right); right wheel → +Mz; caster → Fx
    Ft = fm.E @ fm.J_b  # basis-free: 6×w wrench components along the admissible twists
    np.testing.assert_allclose(Ft[[VX, WZ]], np.array([[1, 1, 1], [-0.2, 0.2, 0.0]]) / 0.05,
                               atol=1e-12)
    np.testing.assert_allclose(fm.J_b @ fm.J_b_pinv, np.eye(2), atol=1e-12)


def test_differential_drive_two_wheels_only():
    """Two fixed wheels on one axle: no sideways motion; forward and yaw admissible.

    The two contacts lie on one line, so nothing constrains pitching about the axle (the floor is a
    bilateral constraint in eq. 19): the admissible set is {vx, wy, wz}, three motions, not two.
    """
    fm = ForceMapping.from_wheels(_diff_drive())
    _, _, C, _ = operators_abc(_diff_drive())
    assert C.shape == (6, 4)  # 2 normal + 2 lateral (no-slip) constraint forces
    assert np.linalg.matrix_rank(C) == 3
    P = _projector(fm.E)
    for axis in (VX, WZ):  # forward velocity and yaw rate are admissible
        e = np.zeros(6)
        e[axis] = 1.0
        np.testing.assert_allclose(P @ e, e, atol=1e-12)
    for axis in (VY, VZ, WX):  # sideways, vertical and roll are not
        assert np.abs(P[:, axis]).max() < 1e-12
    assert fm.E.shape == (6, 3) and abs(P[WY, WY] - 1.0) < 1e-12  # pitch about the axle line
    Ft = fm.E @ fm.J_b
    np.testing.assert_allclose(Ft[[VX, WZ]], np.array([[1, 1], [-0.2, 0.2]]) / 0.05, atol=1e-12)
    assert np.abs(Ft[VY]).max() < 1e-12


# ----------------------------------------------------------------------------- one wheel
@pytest.mark.parametrize("gamma, force", [(math.pi / 4, (1.0, 1.0)), (math.pi / 2, (1.0, 0.0)),
                                          (-math.pi / 4, (1.0, -1.0))])
def test_single_wheel_force_per_torque(gamma, force):
    r = 0.05
    wheel = Wheel((0.2, 0.1, 0.0), r, gamma)
    F_w = wheel_wrench_per_torque(wheel)
    np.testing.assert_allclose(F_w[:2], np.array(force) / r, atol=1e-12)
    np.testing.assert_allclose(F_w[2:], 0.0, atol=1e-12)
    J = torque_distribution([wheel])  # base frame (heading 0), about the base origin
    np.testing.assert_allclose(J[:3, 0], np.array([*force, 0.0]) / r, atol=1e-12)
    # the moment is that of the force at the contact point (0.2, 0.1, −r)
    np.testing.assert_allclose(J[3:, 0], np.cross([0.2, 0.1, -r], J[:3, 0]), atol=1e-12)
    # the force is along the roller axis a = (sin γ, cos γ), the only direction the floor can push
    a = np.array([math.sin(gamma), math.cos(gamma)])
    assert abs(J[0, 0] * a[1] - J[1, 0] * a[0]) < 1e-12


def test_single_wheel_heading_rotates_force():
    r = 0.05
    wheel = Wheel((0.0, 0.0, 0.0), r, math.pi / 4, heading=math.pi / 2)
    J = torque_distribution([wheel])
    np.testing.assert_allclose(J[:3, 0], np.array([-1.0, 1.0, 0.0]) / r, atol=1e-12)


def test_fixed_wheel_has_no_lateral_drive():
    wheel = Wheel((0.0, 0.0, 0.0), 0.05, 0.0)
    assert wheel.is_fixed
    np.testing.assert_allclose(wheel_wrench_per_torque(wheel)[:2], [20.0, 0.0], atol=1e-12)
    _, _, C, gamma = operators_abc([wheel])
    assert C.shape == (6, 2)  # normal force and lateral no-slip force
    assert gamma[0, 0] == 0.0


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("radius", [0.0, -0.05, float("nan")])
def test_wheel_bad_radius(radius):
    with pytest.raises(ValueError, match="radius"):
        Wheel((0.0, 0.0, 0.0), radius, math.pi / 4)


def test_wheel_bad_position():
    with pytest.raises(ValueError, match="position"):
        Wheel((0.0, 0.0), 0.05, math.pi / 4)


@pytest.mark.parametrize("shape", [(3, 3), (6, 5), (36,)])
def test_force_mapping_bad_inertia_shape(shape):
    b = DEFAULT_PARAMS.base
    wheels = mecanum_wheels(b.wheel_positions, b.wheel_radius, b.roller_angles)
    with pytest.raises(ValueError, match="6"):
        ForceMapping.from_wheels(wheels, np.ones(shape))


def test_no_wheels():
    with pytest.raises(ValueError):
        operators_abc([])


def test_mecanum_wheels_length_mismatch():
    with pytest.raises(ValueError):
        mecanum_wheels([(0, 0, 0), (1, 0, 0)], 0.05, [math.pi / 4])


# ----------------------------------------------------------------------------- geometry cross-check
def test_youbot_wheel_speeds_match_roller_no_slip_by_finite_difference():
    """ω = J_bᵀ ν against the roller constraint: geometry and a finite-difference hub velocity.

    For each wheel: the rim point at the contact moves at v_hub − ω r x̂ (wheel spinning about
    +y);
    the roller rolls freely across its axis a = sin γ x̂ + cos γ ŷ but cannot slip along it, so
    (v_hub − ω r x̂)·a = 0. v_hub is differentiated numerically from the planar base motion.
    """
    b = DEFAULT_PARAMS.base
    fm = youbot_force_mapping()
    rng = np.random.default_rng(6)
    h = 1e-6
    for _ in range(5):
        nu = rng.standard_normal(3)
        vx, vy, wz = nu

        def hub(t, p, vx=vx, vy=vy, wz=wz):
            c, s = math.cos(wz * t), math.sin(wz * t)
            return np.array([vx * t + c * p[0] - s * p[1], vy * t + s * p[0] + c * p[1]])

        omega = np.empty(4)
        for i, (pos, gamma) in enumerate(zip(b.wheel_positions, b.roller_angles, strict=True)):
            v_hub = (hub(h, pos) - hub(-h, pos)) / (2 * h)
            a = np.array([math.sin(gamma), math.cos(gamma)])
            omega[i] = (v_hub @ a) / (b.wheel_radius * a[0])  # solves (v_hub − ω r x̂)·a = 0
            assert abs((v_hub - omega[i] * b.wheel_radius * np.array([1.0, 0.0])) @ a) < 1e-9
        np.testing.assert_allclose(fm.wheel_speeds(nu), omega, rtol=1e-7, atol=1e-7)
