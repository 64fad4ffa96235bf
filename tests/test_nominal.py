"""The nominal model (eqs. 36–39) against independent computations.

Everything :class:`omni_gym.control.nominal.NominalModel` returns is checked against a computation
that does not go through the function under test:

- H(q): the *plant*'s forward dynamics (``YoubotPlant(wheel_model="ideal")``, a separately built
  model): H⁻¹ = ∂q̈/∂τ column by column from ``qfrc_applied``; the kinetic energy ½ q̇ᵀHq̇
  against the sum over bodies of ½ m v_com² + ½ ωᵀIω from MuJoCo's body velocities plus the
  armature terms;
- h(q, q̇) + D q̇: the plant's free acceleration q̈ = −H⁻¹(h + D q̇); its gravity part g(q) = ∂V/∂q by
  central differences of the potential V = Σ m g z_com; its velocity part
  C(q, q̇)q̇ = Ḣq̇ − ½ ∂(q̇ᵀHq̇)/∂q (Lagrange's equations) by central differences of H;
- J, J_a, J̇q̇: central differences of the end-effector pose along random directions;
- the base wrench map: rotation, power balance, and the plant's own wrench actuators.

States are random (several seeds) with the arm inside its joint ranges, away from the limits so that
no limit constraint is active in the plant.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from omni_gym.control.nominal import NominalModel, quat_rate_matrix
from omni_gym.plant import YoubotPlant, wheel_inertia_armature, youbot_force_mapping
from omni_gym.robot.params import DEFAULT_PARAMS

pytestmark = pytest.mark.filterwarnings("error")

SEEDS = (0, 1, 2, 3, 4)
RANGES = DEFAULT_PARAMS.arm.ranges
FIXED_ARM_Q = (0.4, 0.6, -0.9, 0.5, 0.3)
"""A non-trivial welded arm pose for the arm="fixed" (vehicle-only) variant."""


# ----------------------------------------------------------------------------- helpers
def random_state(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """q = (x, y, ψ[, q_arm]) and q̇; arm angles uniform in their ranges, 0.05 rad from limits."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-3.0, 3.0, 2), rng.uniform(-math.pi, math.pi, 1)])
    qd = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-1.5, 1.5, 1)])
    if n == 8:
        q = np.concatenate([q, rng.uniform(RANGES[:, 0] + 0.05, RANGES[:, 1] - 0.05)])
        qd = np.concatenate([qd, rng.uniform(-1.5, 1.5, 5)])
    return q, qd


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion (angle ≤ π)."""
    if q[0] < 0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-15:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) * q[1:] / s


def conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def assert_close(actual, expected, rtol: float, what: str = "") -> None:
    """|actual − expected| ≤ rtol · max(|expected|) entrywise (relative to the scale)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(float(np.abs(expected).max()), 1e-12)
    err = float(np.abs(actual - expected).max())
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} × scale {scale:.3g}"


class PlantProbe:
    """The ideal plant as an independent oracle, addressed by the nominal model's joint names."""

    def __init__(self, nominal: NominalModel, arm: str, arm_q=None) -> None:
        self.plant = YoubotPlant(nominal.params, wheel_model="ideal", arm=arm, arm_q=arm_q)
        self.m, self.d = self.plant.model, self.plant.data
        nm = nominal.model
        names = [nm.joint(nm.dof_jntid[i]).name for i in range(nm.nv)]
        assert self.m.nv == nm.nv, "plant and nominal model have different numbers of DOF"
        self.qadr = np.array([self.m.joint(n).qposadr[0] for n in names])
        self.dadr = np.array([self.m.joint(n).dofadr[0] for n in names])
        self.m.opt.gravity[:] = (0.0, 0.0, -9.81)

    def load(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray | None = None) -> None:
        d = self.d
        mujoco.mj_resetData(self.m, d)
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        d.ctrl[:] = 0.0
        if tau is not None:
            d.qfrc_applied[self.dadr] = tau

    def qacc(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray | None = None) -> np.ndarray:
        self.load(q, qd, tau)
        mujoco.mj_forward(self.m, self.d)
        assert self.d.nefc == 0, "a constraint (joint limit or contact) is active in the plant"
        return self.d.qacc[self.dadr].copy()

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Σ_b ½ m_b |v_com|² + ½ ω_bᵀ I_b ω_b (principal frame) + Σ_j ½ armature_j q̇_j²."""
        m, d = self.m, self.d
        self.load(q, qd)
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        T = 0.0
        res = np.zeros(6)
        for b in range(1, m.nbody):
            mujoco.mj_objectVelocity(
                m, d, mujoco.mjtObj.mjOBJ_BODY, b, res, 1
            )  # (ω, v) at the COM, local
            w, v = res[:3], res[3:]
            T += 0.5 * m.body_mass[b] * float(v @ v) + 0.5 * float(w @ (m.body_inertia[b] * w))
        T += 0.5 * float(m.dof_armature @ (d.qvel**2))
        return T

    def potential(self, q: np.ndarray) -> float:
        """V = −Σ_b m_b gravity·x_com,b."""
        m, d = self.m, self.d
        self.load(q, np.zeros(len(q)))
        mujoco.mj_kinematics(m, d)
        return -float(np.sum(m.body_mass * (d.xipos @ m.opt.gravity)))


VARIANTS = {
    "joints": dict(arm="joints", arm_q=None),
    "fixed-home": dict(arm="fixed", arm_q=None),
    "fixed-bent": dict(arm="fixed", arm_q=FIXED_ARM_Q),
}


@pytest.fixture(scope="module", params=list(VARIANTS))
def pair(request):
    """(nominal model with the wheels' spin inertia, plant oracle of the same configuration)."""
    v = VARIANTS[request.param]
    nominal = NominalModel(
        DEFAULT_PARAMS, arm=v["arm"], arm_q=v["arm_q"], include_wheel_inertia=True
    )
    return nominal, PlantProbe(nominal, v["arm"], v["arm_q"])


@pytest.fixture(scope="module")
def arm_model():
    return NominalModel(DEFAULT_PARAMS, arm="joints")


# ----------------------------------------------------------------------------- H(q)
@pytest.mark.parametrize("seed", SEEDS)
def test_inertia_matches_plant_forward_dynamics(pair, seed):
    """H⁻¹ = ∂q̈/∂τ of the plant (affine in τ: central differences with a unit step are exact)."""
    nominal, probe = pair
    n = nominal.nv
    q, qd = random_state(seed, n)
    Hinv = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        Hinv[:, i] = (probe.qacc(q, qd, e) - probe.qacc(q, qd, -e)) / 2.0
    H = nominal.inertia(q)
    assert_close(np.linalg.inv(Hinv), H, 1e-9, "H vs (∂q̈/∂τ)⁻¹")
    assert_close(Hinv, np.linalg.inv(H), 1e-9, "H⁻¹ vs ∂q̈/∂τ")
    np.testing.assert_array_equal(nominal.dynamics(q, qd).H, H)


@pytest.mark.parametrize("seed", SEEDS)
def test_inertia_symmetric_positive_definite(pair, seed):
    nominal, _ = pair
    q, _ = random_state(seed, nominal.nv)
    H = nominal.inertia(q)
    assert_close(H, H.T, 1e-14, "H symmetric")
    eig = np.linalg.eigvalsh(0.5 * (H + H.T))
    assert eig.min() > 1e-4, f"H not positive definite: eigenvalues {eig}"


@pytest.mark.parametrize("seed", SEEDS)
def test_kinetic_energy_from_body_velocities(pair, seed):
    """½ q̇ᵀHq̇ = Σ ½ m v_com² + ½ ωᵀIω + ½ Σ armature q̇² (MuJoCo's body velocities, not its CRB)."""
    nominal, probe = pair
    q, qd = random_state(seed, nominal.nv)
    T_nominal = 0.5 * qd @ nominal.inertia(q) @ qd
    T_bodies = probe.kinetic_energy(q, qd)
    assert T_bodies > 0
    assert math.isclose(T_nominal, T_bodies, rel_tol=1e-10), (T_nominal, T_bodies)


def test_wheel_inertia_is_exactly_the_armature():
    """include_wheel_inertia=False: H's base block is smaller by exactly I_w·diag(J_b J_bᵀ)."""
    armature = wheel_inertia_armature(
        youbot_force_mapping(DEFAULT_PARAMS), DEFAULT_PARAMS.base.wheel_spin_inertia
    )
    # independently: ½ I_w Σ ω_i² with the wheel speeds ω = J_bᵀ ν of a unit twist along each axis
    Jb = youbot_force_mapping(DEFAULT_PARAMS).J_b
    Iw = 0.5 * DEFAULT_PARAMS.base.wheel_mass * DEFAULT_PARAMS.base.wheel_radius**2
    for k in range(3):
        nu = np.zeros(3)
        nu[k] = 1.0
        assert math.isclose(armature[k], Iw * float(np.sum((Jb.T @ nu) ** 2)), rel_tol=1e-12)
    assert armature[0] > 0 and armature[2] > 0
    for arm in ("joints", "fixed"):
        with_w = NominalModel(arm=arm, include_wheel_inertia=True)
        without = NominalModel(arm=arm, include_wheel_inertia=False)
        assert with_w.include_wheel_inertia and not without.include_wheel_inertia
        for seed in SEEDS:
            q, _ = random_state(seed, with_w.nv)
            diff = with_w.inertia(q) - without.inertia(q)
            expected = np.zeros_like(diff)
            expected[0, 0], expected[1, 1], expected[2, 2] = armature
            np.testing.assert_allclose(diff, expected, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- h(q, q̇), D
@pytest.mark.parametrize("seed", SEEDS)
def test_bias_and_damping_match_plant_free_acceleration(pair, seed):
    """Zero applied force: the plant's q̈ = −H⁻¹(h + D q̇); MuJoCo's passive force is −D q̇."""
    nominal, probe = pair
    q, qd = random_state(seed, nominal.nv)
    dyn = nominal.dynamics(q, qd)
    qacc = probe.qacc(q, qd)
    assert_close(qacc, -np.linalg.solve(dyn.H, dyn.h + dyn.D * qd), 1e-9, "free q̈")
    # and the same in force units, so that a small h cannot hide in a large q̈
    assert_close(dyn.H @ qacc + dyn.D * qd, -dyn.h, 1e-9, "H q̈ + D q̇ = −h")
    np.testing.assert_allclose(
        probe.d.qfrc_passive[probe.dadr], -dyn.D * qd, rtol=1e-12, atol=1e-12
    )
    np.testing.assert_array_equal(dyn.D, probe.m.dof_damping[probe.dadr])
    if nominal.has_arm:
        assert (dyn.D[3:] > 0).all() and (dyn.D[:3] == 0).all()
    np.testing.assert_array_equal(nominal.bias(q, qd), dyn.h)


@pytest.mark.parametrize("seed", SEEDS)
def test_gravity_is_gradient_of_potential(pair, seed):
    """h(q, 0) = g(q) = ∂V/∂q, V = Σ m g z_com (central differences of the plant's COM heights)."""
    nominal, probe = pair
    n = nominal.nv
    q, _ = random_state(seed, n)
    g = nominal.bias(q, np.zeros(n))
    step = 1e-5
    grad = np.zeros(n)
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        grad[i] = (probe.potential(q + e) - probe.potential(q - e)) / (2 * step)
    assert np.allclose(g[:3], 0.0, atol=1e-9), (
        f"gravity does no work on planar base motion: {g[:3]}"
    )
    if nominal.has_arm:
        assert_close(g, grad, 1e-7, "g vs ∂V/∂q")
        assert np.abs(g[3:]).max() > 0.1  # the check is not vacuous
    else:
        assert np.allclose(grad, 0.0, atol=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
def test_velocity_terms_follow_from_inertia(pair, seed):
    """Lagrange: h(q, q̇) − g(q) = C(q, q̇)q̇ = Ḣ q̇ − ½ ∂(q̇ᵀH q̇)/∂q, from central differences of H."""
    nominal, _ = pair
    n = nominal.nv
    q, qd = random_state(seed, n)
    cq = nominal.bias(q, qd) - nominal.bias(q, np.zeros(n))
    step = 1e-6
    Hdot = (nominal.inertia(q + step * qd) - nominal.inertia(q - step * qd)) / (2 * step)
    dT = np.zeros(n)
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        dT[i] = (qd @ nominal.inertia(q + e) @ qd - qd @ nominal.inertia(q - e) @ qd) / (2 * step)
    expected = Hdot @ qd - 0.5 * dT
    assert np.abs(expected).max() > 1e-2  # non-trivial centrifugal/Coriolis forces at this state
    assert_close(cq, expected, 1e-6, "C q̇")


# ----------------------------------------------------------------------------- kinematics
def test_ee_pose_at_candle(arm_model):
    """q = 0, base at the origin: identity orientation, the plant's ee site position."""
    pos, quat = arm_model.ee_pose(np.zeros(8))
    np.testing.assert_allclose(quat, [1.0, 0.0, 0.0, 0.0], atol=1e-9)
    plant = YoubotPlant(DEFAULT_PARAMS, wheel_model="ideal", arm="joints")
    plant.reset((0.0, 0.0, 0.0), np.zeros(5))
    p_pos, p_quat = plant.data.site_xpos[plant.ee_site], np.empty(4)
    mujoco.mju_mat2Quat(p_quat, plant.data.site_xmat[plant.ee_site])
    np.testing.assert_allclose(pos, p_pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(quat, p_quat * np.sign(p_quat[0]), rtol=0, atol=1e-12)
    # straight up: the tool tip is above the arm mount, at the height of the stacked links
    a = DEFAULT_PARAMS.arm
    assert pos[2] > DEFAULT_PARAMS.base.height + a.mount_xyz[2] + 0.5
    assert abs(pos[1]) < 1e-3
    # the planar base pose moves it rigidly
    q = np.zeros(8)
    q[:3] = (1.0, -2.0, 0.7)
    pos2, quat2 = arm_model.ee_pose(q)
    c, s = math.cos(0.7), math.sin(0.7)
    np.testing.assert_allclose(
        pos2, [1 + c * pos[0] - s * pos[1], -2 + s * pos[0] + c * pos[1], pos[2]], atol=1e-12
    )
    np.testing.assert_allclose(quat2, [math.cos(0.35), 0, 0, math.sin(0.35)], atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_ee_pose_is_a_unit_quaternion_with_nonnegative_w(arm_model, seed):
    q, _ = random_state(seed, 8)
    pos, quat = arm_model.ee_pose(q)
    assert math.isclose(float(np.linalg.norm(quat)), 1.0, rel_tol=1e-12) and quat[0] >= 0
    dyn = arm_model.dynamics(q, np.zeros(8))
    np.testing.assert_allclose(dyn.ee_position, pos, atol=1e-15)
    np.testing.assert_allclose(dyn.ee_quat, quat, atol=1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_geometric_jacobian_finite_differences(arm_model, seed):
    """J v = (ṗ, ω) along random directions v: ṗ central difference, ω = log(θ₊ ⊗ θ₋⁻¹)/(2δ)."""
    q, _ = random_state(seed, 8)
    J = arm_model.geometric_jacobian(q)
    assert J.shape == (6, 8)
    rng = np.random.default_rng(100 + seed)
    step = 1e-6
    for _ in range(3):
        v = rng.normal(size=8)
        p1, t1 = arm_model.ee_pose(q + step * v)
        p0, t0 = arm_model.ee_pose(q - step * v)
        lin = (p1 - p0) / (2 * step)
        ang = quat_log(quat_mul(t1, conj(t0))) / (2 * step)
        Jv = J @ v
        assert_close(Jv[:3], lin, 1e-7, "linear J v")
        assert_close(Jv[3:], ang, 1e-7, "angular J v")
    np.testing.assert_array_equal(arm_model.dynamics(q, np.zeros(8)).J, J)


@pytest.mark.parametrize("seed", SEEDS)
def test_analytic_jacobian_finite_differences(arm_model, seed):
    """J_a v = (ṗ, θ̇): central differences of the position and of the quaternion components."""
    q, _ = random_state(seed, 8)
    Ja = arm_model.analytic_jacobian(q)
    assert Ja.shape == (7, 8)
    _, theta = arm_model.ee_pose(q)
    rng = np.random.default_rng(200 + seed)
    step = 1e-6
    for _ in range(3):
        v = rng.normal(size=8)
        p1, t1 = arm_model.ee_pose(q + step * v)
        p0, t0 = arm_model.ee_pose(q - step * v)
        t1, t0 = t1 * np.sign(t1 @ theta), t0 * np.sign(t0 @ theta)  # same hemisphere as θ(q)
        fd = np.concatenate([(p1 - p0), (t1 - t0)]) / (2 * step)
        assert_close(Ja @ v, fd, 1e-7, "J_a v")
    # θ̇ stays tangent to the unit sphere: θ · θ̇ = 0
    assert np.abs(theta @ Ja[3:]).max() < 1e-12
    # consistent with the geometric Jacobian: ω = 2 E(θ)ᵀ θ̇
    J = arm_model.geometric_jacobian(q)
    np.testing.assert_allclose(2 * quat_rate_matrix(theta).T @ Ja[3:], J[3:], atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_jdot_qdot_finite_differences(arm_model, seed):
    """J̇q̇ = d/dt (J(q + t q̇) q̇) at t = 0, central differences at constant q̇."""
    q, qd = random_state(seed, 8)
    dyn = arm_model.dynamics(q, qd)
    step = 1e-6
    fd = (
        arm_model.geometric_jacobian(q + step * qd) @ qd
        - arm_model.geometric_jacobian(q - step * qd) @ qd
    ) / (2 * step)
    assert np.abs(fd).max() > 1e-2
    assert_close(dyn.Jdot_qdot, fd, 1e-7, "J̇q̇")


def test_vehicle_only_model_has_no_task_jacobian():
    nominal = NominalModel(arm="fixed")
    assert nominal.nv == 3 and not nominal.has_arm
    dyn = nominal.dynamics(np.array([0.1, 0.2, 0.3]), np.array([0.1, -0.2, 0.5]))
    assert dyn.J is None and dyn.Jdot_qdot is None and dyn.ee_position is None  # no end effector to control
    assert dyn.H.shape == (3, 3) and dyn.h.shape == (3,) and dyn.D.shape == (3,)


# ----------------------------------------------------------------------------- base wrench map
@pytest.mark.parametrize("seed", SEEDS)
def test_base_force_to_body_wrench(seed):
    rng = np.random.default_rng(300 + seed)
    Q = rng.normal(size=3) * (100.0, 100.0, 30.0)
    yaw = rng.uniform(-math.pi, math.pi)
    F = NominalModel.base_force_to_body_wrench(Q, yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])  # body → world
    np.testing.assert_allclose(
        R @ F[:2], Q[:2], atol=1e-12
    )  # the world force, seen in the body frame
    assert F[2] == Q[2]
    # power: Q · (ẋ, ẏ, ψ̇) = F · (vx, vy, ωz) for any velocity
    qd = rng.normal(size=3)
    twist = np.concatenate([R.T @ qd[:2], qd[2:]])
    assert math.isclose(float(Q @ qd), float(F @ twist), rel_tol=1e-12, abs_tol=1e-12)


def test_base_force_to_body_wrench_quarter_turn():
    np.testing.assert_allclose(
        NominalModel.base_force_to_body_wrench(np.array([1.0, 0.0, 2.0]), math.pi / 2),
        [0.0, -1.0, 2.0],
        atol=1e-15,
    )
    np.testing.assert_allclose(
        NominalModel.base_force_to_body_wrench(np.array([0.0, 3.0, 0.0]), math.pi),
        [0.0, -3.0, 0.0],
        atol=1e-15,
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_body_wrench_reproduces_generalized_force_in_plant(seed):
    """The plant's body-frame wrench actuators, fed F = base_force_to_body_wrench(Q, ψ), apply Q."""
    plant = YoubotPlant(DEFAULT_PARAMS, wheel_model="ideal", arm="fixed")
    m, d = plant.model, plant.data
    rng = np.random.default_rng(400 + seed)
    q, qd = random_state(seed, 3)
    Q = rng.normal(size=3) * (50.0, 50.0, 10.0)
    d.qpos[:3], d.qvel[:3] = q, qd
    act = [m.actuator(f"base_{n}").id for n in ("fx", "fy", "mz")]
    d.ctrl[act] = NominalModel.base_force_to_body_wrench(Q, q[2])
    mujoco.mj_forward(m, d)
    dof = [m.joint(n).dofadr[0] for n in ("base_x", "base_y", "base_yaw")]
    np.testing.assert_allclose(d.qfrc_actuator[dof], Q, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("arm", ["joints", "fixed"])
def test_dynamics_equals_mujocos_per_state_calls(arm):
    """mujoco.batch's H, h, J, the cdof_dot-based J̇q̇ and the site pose agree with MuJoCo's per-state
    functions (mj_fullM, mj_rne, mj_jacSite, mj_jacDot, the site frame) to rounding."""
    model = NominalModel(arm=arm)
    m, d = model.model, mujoco.MjData(model.model)
    site = m.site("ee").id
    rng = np.random.default_rng(1)
    q = rng.uniform(-1.5, 1.5, (7, model.nv))
    qd = rng.uniform(-3.0, 3.0, (7, model.nv))
    batch = model.dynamics(q, qd)
    for i in range(7):
        d.qpos[:], d.qvel[:] = q[i], qd[i]
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        H, h = np.zeros((m.nv, m.nv)), np.zeros(m.nv)
        mujoco.mj_fullM(m, d, H)
        mujoco.mj_rne(m, d, 0, h)
        np.testing.assert_allclose(batch.H[i], H, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.h[i], h, rtol=0, atol=1e-12)
        if arm == "joints":
            J, Jdot = np.zeros((6, m.nv)), np.zeros((6, m.nv))
            mujoco.mj_jacSite(m, d, J[:3], J[3:], site)
            mujoco.mj_jacDot(m, d, Jdot[:3], Jdot[3:], d.site_xpos[site], m.site_bodyid[site])
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, d.site_xmat[site])
            np.testing.assert_allclose(batch.J[i], J, rtol=0, atol=1e-12)
            np.testing.assert_allclose(batch.Jdot_qdot[i], Jdot @ qd[i], rtol=0, atol=1e-11)
            np.testing.assert_allclose(batch.ee_position[i], d.site_xpos[site], rtol=0, atol=1e-12)
            np.testing.assert_allclose(batch.ee_quat[i], quat * np.sign(quat[0]), rtol=0, atol=1e-12)
    one = model.dynamics(q[3], qd[3])  # one state: the same without the N axis
    assert one.H.shape == (model.nv, model.nv) and one.h.shape == (model.nv,)
    np.testing.assert_array_equal(one.H, batch.H[3])
