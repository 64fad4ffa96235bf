"""Tests of the generated youBot MJCF model (in the style of MuJoCo Menagerie's model tests).

Every wheel model × arm mode must compile without warnings, with pinned sizes (a model change has
to show up here), the masses and inertias of omni_gym.robot.params, the arm at the candle pose at
q = 0, and a rollers plant that stands still on its rollers.
"""

from __future__ import annotations

import itertools
import math
import warnings

import mujoco
import numpy as np
import pytest

from omni_gym.plant import YoubotPlant
from omni_gym.robot.mjcf import ARM_MODES, WHEEL_MODELS, WHEEL_NAMES, build_mjcf, build_spec
from omni_gym.robot.params import DEFAULT_PARAMS
from omni_gym.validation import drive, torque_driven

P = DEFAULT_PARAMS
COMBOS = list(itertools.product(WHEEL_MODELS, ARM_MODES))
COMBO_IDS = [f"{w}-{a}" for w, a in COMBOS]

# (nq, nv, nu, nbody), read off the generated models and pinned.
#   rollers: free joint (7/6) + 4 wheels + 48 rollers; ideal: slide x, slide y, hinge yaw.
#   bodies: world, base_link, 4 wheels, (48 rollers), arm_link_0…5, gripper.
PINNED_SIZES = {
    ("rollers", "joints"): (64, 63, 9, 63),
    ("rollers", "fixed"): (59, 58, 4, 63),
    ("ideal", "joints"): (8, 8, 8, 15),
    ("ideal", "fixed"): (3, 3, 3, 15),
}


def _compile(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, list[str]]:
    """Compile the spec, and its exported XML through MuJoCo's XML loader; return the spec's model and
    every warning either raised (MjSpec.compile raises Python UserWarnings, MjModel.from_xml_string
    reports through mju_user_warning)."""
    messages: list[str] = []
    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = spec.compile()
            xml_model = mujoco.MjModel.from_xml_string(spec.to_xml())
            data = mujoco.MjData(model)
            mujoco.mj_forward(model, data)
    finally:
        mujoco.set_mju_user_warning(old)
    messages += [str(w.message) for w in caught]
    messages += [f"runtime warning {i}: {w.number}" for i, w in enumerate(data.warning) if w.number]
    assert (xml_model.nq, xml_model.nv, xml_model.nbody, xml_model.nu, xml_model.nkey) == (
        model.nq, model.nv, model.nbody, model.nu, model.nkey)
    return model, messages


@pytest.fixture(scope="module")
def models() -> dict[tuple[str, str], tuple[mujoco.MjModel, list[str]]]:
    return {combo: _compile(build_spec(P, *combo)) for combo in COMBOS}


def _pose(core) -> np.ndarray:
    """The base pose (x, y, ψ) of a torque-driven core's robot."""
    d = core.physics.data
    return core.plant.planar_states(d.qpos[None], d.qvel[None])[0, :3]


@pytest.fixture(scope="module")
def rest_run():
    """A rollers plant with the arm on joints, 1 s at rest (see test_rest_*)."""
    core = torque_driven("rollers", "joints", P)
    plant, m, d = core.plant, core.model, core.physics.data
    start = _pose(core)
    start_height = float(d.xpos[m.body("base_link").id][2])
    floor = m.geom("floor").id
    roller_bodies = {m.body(f"roller_{n}_{k}").id
                     for n in WHEEL_NAMES for k in range(P.contact.n_rollers)}
    rng = np.random.default_rng(0)
    bad_contacts: set[tuple[str, str]] = set()
    min_contacts = 10**6
    for _ in range(int(round(1.0 / plant.dt))):
        # hold the arm against gravity (qfrc_bias at rest) plus 1e-3 N·m of noise
        hold = d.qfrc_bias[plant.arm_dof] + 1e-3 * rng.standard_normal(plant.n_arm)
        drive(core, np.zeros(4), hold)
        min_contacts = min(min_contacts, d.ncon)
        for c in d.contact[: d.ncon]:
            pair = {c.geom1, c.geom2}
            other = (pair - {floor}).pop() if floor in pair else None
            if other is None or m.geom_bodyid[other] not in roller_bodies:
                bad_contacts.add((m.geom(c.geom1).name or m.body(m.geom_bodyid[c.geom1]).name,
                                  m.geom(c.geom2).name or m.body(m.geom_bodyid[c.geom2]).name))
    return dict(plant=plant, start=start, start_height=start_height, end=_pose(core),
                end_height=float(d.xpos[m.body("base_link").id][2]), bad_contacts=bad_contacts,
                min_contacts=min_contacts, warnings=[w.number for w in d.warning])


# ----------------------------------------------------------------------------- compilation
@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_compiles_without_warnings(models, combo):
    _, messages = models[combo]
    assert messages == []


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_pinned_sizes(models, combo):
    m, _ = models[combo]
    assert (m.nq, m.nv, m.nu, m.nbody) == PINNED_SIZES[combo]


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_solver_settings(models, combo):
    """The settings the contact figures of the facts file were measured with."""
    m, _ = models[combo]
    assert m.opt.timestep == P.timestep
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON


# ----------------------------------------------------------------------------- masses, inertias
@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_total_mass(models, combo):
    m, _ = models[combo]
    expected = (P.base.chassis_mass + 4 * P.base.wheel_mass + P.arm.link0_mass
                + sum(j.mass for j in P.arm.joints) + P.arm.gripper_mass)
    assert math.isclose(expected, 31.765, rel_tol=1e-12)
    payload_slots = m.body_mass[m.body("payload_base").id] + m.body_mass[m.body("payload_ee").id]
    assert payload_slots < 1e-8  # empty payload slots (see omni_gym.robot.mjcf)
    assert abs(m.body_subtreemass[0] - payload_slots - expected) < 1e-9
    for n in WHEEL_NAMES:  # hub plus rollers
        assert abs(m.body_subtreemass[m.body(f"wheel_{n}").id] - P.base.wheel_mass) < 1e-9


@pytest.mark.parametrize("arm", ARM_MODES)
def test_rollers_wheel_spin_inertia(models, arm):
    """Mass-matrix diagonal at a wheel dof = hub + rigidly attached rollers about the axle."""
    m, _ = models[("rollers", arm)]
    d = mujoco.MjData(m)
    M = np.zeros((m.nv, m.nv))
    for roller_angles in (0.0, 0.7):  # the rollers are symmetric about their own axis
        for n in WHEEL_NAMES:
            for k in range(P.contact.n_rollers):
                d.qpos[m.joint(f"roller_{n}_{k}").qposadr[0]] = roller_angles * (k + 1)
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        for n in WHEEL_NAMES:
            j = m.joint(f"wheel_{n}")
            assert m.dof_armature[j.dofadr[0]] == 0.0
            np.testing.assert_allclose(j.axis, [0, 1, 0])
            inertia = M[j.dofadr[0], j.dofadr[0]]
            assert math.isclose(inertia, P.base.wheel_spin_inertia, rel_tol=1e-9), (n, inertia)


def test_ideal_base_armature():
    """Wheel spin inertia seen by the base: 4·I_w/r² in x, y and 4·I_w·(a+b)²/r² in yaw."""
    plant = YoubotPlant(P, wheel_model="ideal", arm="fixed")
    m = plant.model
    I_w, r = P.base.wheel_spin_inertia, P.base.wheel_radius
    a, b = abs(P.base.wheel_positions[0][0]), abs(P.base.wheel_positions[0][1])
    expected = [4 * I_w / r**2, 4 * I_w / r**2, 4 * I_w * (a + b) ** 2 / r**2]
    got = [m.dof_armature[m.joint(n).dofadr[0]] for n in ("base_x", "base_y", "base_yaw")]
    np.testing.assert_allclose(got, expected, rtol=1e-8)
    # the facts file's +2.8 kg, +0.417 kg·m²
    np.testing.assert_allclose(got, [2.8, 2.8, 0.4172], rtol=1e-4)


# ----------------------------------------------------------------------------- arm
def _arm_anchor(m, d, i):
    return d.xanchor[m.joint(f"arm_joint_{i}").id]


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_end_effector_at_candle(models, combo):
    """q = 0 is the candle pose: the arm straight up, the ee frame aligned with the base.

    The tool is *not* on the joint-1 axis: joint 2 sits 0.033 m out from it (and joint 5 0.002 m
    back), so at the candle the ee is 0.031 m ahead of the joint-1 axis, which is itself 0.024 m
    ahead of the arm mount ((0.167, 0) against the mount's (0.143, 0)). The link-1 frame is yawed by
    170° − 2.9496 rad ≈ 1.0°, which puts the ee 0.54 mm to the left.
    """
    m, _ = models[combo]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    base = d.xpos[m.body("base_link").id]
    ee = d.site("ee").xpos - base
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, d.site("ee").xmat)
    assert abs(abs(quat[0]) - 1.0) < 1e-9
    np.testing.assert_allclose(d.site("ee").xmat.reshape(3, 3), np.eye(3), atol=1e-6)

    mount_x = P.arm.mount_xyz[0]
    j1_x = mount_x + P.arm.joints[0].origin_xyz[0]
    shoulder = P.arm.joints[1].origin_xyz[0] + P.arm.joints[4].origin_xyz[0]  # 0.033 − 0.002
    np.testing.assert_allclose(ee[:2], [j1_x + shoulder, 0.0], atol=1e-3)
    height = (P.arm.mount_xyz[2] + sum(j.origin_xyz[2] for j in P.arm.joints) + P.arm.tool_length)
    assert abs(ee[2] - height) < 1e-3
    assert abs(height - 0.6685) < 1e-12
    if combo[1] == "joints":
        j1 = _arm_anchor(m, d, 1) - base
        np.testing.assert_allclose(j1[:2], [j1_x, 0.0], atol=1e-9)
        np.testing.assert_allclose(d.xaxis[m.joint("arm_joint_1").id], [0, 0, -1], atol=1e-9)
        # joints 2, 3, 4 lie on one vertical line, and so do joint 5 and the tool tip
        j234 = np.array([_arm_anchor(m, d, i)[:2] for i in (2, 3, 4)])
        assert np.ptp(j234, axis=0).max() < 5e-5
        np.testing.assert_allclose(ee[:2], (_arm_anchor(m, d, 5) - base)[:2], atol=5e-5)
        np.testing.assert_allclose(np.abs(d.xaxis[m.joint("arm_joint_5").id]), [0, 0, 1], atol=1e-4)
        assert math.isclose(np.hypot(*(ee[:2] - j1[:2])), shoulder, abs_tol=1e-4)


@pytest.mark.parametrize("wheel_model", WHEEL_MODELS)
def test_arm_joint_ranges_and_limits(models, wheel_model):
    m, _ = models[(wheel_model, "joints")]
    for j in P.arm.joints:
        jid = m.joint(j.name).id
        assert m.jnt_limited[jid]
        np.testing.assert_allclose(m.jnt_range[jid], j.range, rtol=0, atol=1e-8)
        np.testing.assert_allclose(m.actuator_ctrlrange[m.actuator(j.name).id],
                                   [-j.torque_limit, j.torque_limit], atol=1e-12)
        assert math.isclose(m.dof_armature[m.joint(j.name).dofadr[0]], j.armature, rel_tol=1e-8)
    np.testing.assert_allclose(np.degrees(P.arm.ranges),
                               [[-169, 169], [-65, 90], [-151, 146], [-102.5, 102.5],
                                [-167.5, 167.5]],
                               atol=1e-9)


# ----------------------------------------------------------------------------- contacts
@pytest.mark.parametrize("arm", ARM_MODES)
def test_only_rollers_can_touch_the_floor(models, arm):
    m, _ = models[("rollers", arm)]
    colliding = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    floor = m.geom("floor").id
    rollers = [g for g in colliding if g != floor]
    assert len(rollers) == 4 * P.contact.n_rollers
    for g in rollers:
        assert m.body(m.geom_bodyid[g]).name.startswith("roller_")
        # a roller collides with the floor, and not with another roller (they overlap)
        assert ((m.geom_contype[g] & m.geom_conaffinity[floor])
                or (m.geom_conaffinity[g] & m.geom_contype[floor]))
        assert not (m.geom_contype[g] & m.geom_conaffinity[g])
    for wheel_model in WHEEL_MODELS:  # the ideal model has no colliding geom but the floor
        mi, _ = models[(wheel_model, arm)]
        if wheel_model == "ideal":
            assert [g for g in range(mi.ngeom) if mi.geom_contype[g] or mi.geom_conaffinity[g]] == [
                mi.geom("floor").id]


def test_contact_roller_axis_matches_mapping():
    """The roller on the floor spins about a = (sin γ, cos γ), the axis omni_gym.mapping uses."""
    plant = YoubotPlant(P, wheel_model="rollers", arm="fixed")
    m, d = plant.model, plant.data
    for i, n in enumerate(WHEEL_NAMES):
        ids = [m.body(f"roller_{n}_{k}").id for k in range(P.contact.n_rollers)]
        low = min(ids, key=lambda b: d.xpos[b][2])
        axis = d.xmat[low].reshape(3, 3)[:, 2]  # ellipsoid's long (spin) axis
        jaxis = d.xaxis[m.jnt_bodyid.tolist().index(low)]
        np.testing.assert_allclose(np.abs(axis @ jaxis), 1.0, atol=1e-9)
        g = P.base.roller_angles[i]
        a = np.array([math.sin(g), math.cos(g)])
        cos = abs(axis[:2] @ a) / np.linalg.norm(axis[:2])
        assert cos > math.cos(math.radians(1.0)), (n, axis)


# ----------------------------------------------------------------------------- at rest, rollers
def test_rest_no_warnings_height_and_contacts(rest_run):
    assert rest_run["warnings"] == [0] * mujoco.mjtWarning.mjNWARNING
    h = P.base.height
    assert abs(rest_run["start_height"] - h) < 5e-4
    assert abs(rest_run["end_height"] - h) < 5e-4
    assert rest_run["bad_contacts"] == set()
    assert rest_run["min_contacts"] >= 4  # every wheel stands on at least one roller


def test_rest_free_wheels_drift_is_small(rest_run):
    """1 s with zero wheel torques and the arm held.

    The hinges are frictionless and every planar motion of the base is free rolling, so the base
    stands as on an air table: wheels whose contact roller is off its lowest point (the staggered
    phases ¼ and ¾) roll downhill on the 0.03 mm envelope ripple, and the base drifts a few mm in
    the first second. A real gearbox's friction would hold it; a controller holds it here.
    """
    moved = rest_run["end"] - rest_run["start"]
    assert np.hypot(moved[0], moved[1]) < 6e-3, f"base drifted {moved[:2] * 1e3} mm"
    assert abs(moved[2]) < 6e-3, f"base yawed {moved[2] * 1e3} mrad"


@pytest.mark.parametrize("arm", ["fixed", "joints"])
def test_rest_base_does_not_creep_with_wheels_held(arm):
    """With the wheel motors holding their angles the roller contacts must not creep (1 mm, 1 mrad)."""
    core = torque_driven("rollers", arm, P)
    plant, d = core.plant, core.physics.data
    start = _pose(core)
    theta0 = d.qpos[plant.wheel_qpos].copy()
    for _ in range(int(round(1.0 / plant.dt))):
        hold = -2.0 * (d.qpos[plant.wheel_qpos] - theta0) - 0.05 * d.qvel[plant.wheel_dof]
        arm_hold = d.qfrc_bias[plant.arm_dof] if plant.n_arm else None
        drive(core, hold, arm_hold)
    moved = _pose(core) - start
    assert np.hypot(moved[0], moved[1]) < 1e-3, f"base crept {moved[:2] * 1e3} mm"
    assert abs(moved[2]) < 1e-3, f"base yawed {moved[2] * 1e3} mrad"


@pytest.mark.parametrize("wrench, axis", [((20.0, 0.0, 0.0), 0), ((0.0, 20.0, 0.0), 1),
                                          ((0.0, 0.0, 5.0), 2)])
def test_rollers_follow_ideal_model(wrench, axis):
    """τ = J_b⁺F on the rollers moves the base like F applied directly (facts: 0.96–0.99)."""
    poses = {}
    for wheel_model in WHEEL_MODELS:
        core = torque_driven(wheel_model, "fixed", P)
        for _ in range(200):  # 0.4 s
            drive(core, core.plant.mapping.wheel_torques(np.array(wrench)))
        poses[wheel_model] = _pose(core)
    ratio = poses["rollers"][axis] / poses["ideal"][axis]
    assert 0.92 < ratio < 1.02, poses
    off = [k for k in range(2) if k != axis]
    np.testing.assert_allclose(poses["rollers"][off], poses["ideal"][off], atol=2e-3)


# ----------------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("kwargs, valid", [
    (dict(wheel_model="cylinders"), WHEEL_MODELS),
    (dict(arm="welded"), ARM_MODES),
])
def test_bad_arguments(kwargs, valid):
    for factory in (lambda **kw: build_spec(P, **kw), lambda **kw: build_mjcf(P, **kw),
                    lambda **kw: YoubotPlant(P, **kw)):
        with pytest.raises(ValueError) as err:
            factory(**kwargs)
        message = str(err.value)
        assert next(iter(kwargs.values())) in message
        for v in valid:
            assert v in message


def test_bad_arm_q_length():
    with pytest.raises(ValueError, match="arm_q"):
        build_spec(P, "ideal", "fixed", arm_q=(0.0, 0.0))


@pytest.mark.parametrize("wheel_model", WHEEL_MODELS)
def test_planar_states_and_twists_are_mujocos_base_frame(wheel_model):
    """planar_states and body_twists against base_link's frame and its velocity in its own frame from
    MuJoCo (xmat, mj_objectVelocity), yaw past ±π."""
    plant = YoubotPlant(P, wheel_model=wheel_model, arm="fixed")
    m, d, body = plant.model, plant.data, plant.model.body("base_link").id
    rng = np.random.default_rng(0)
    for yaw in (0.3, -2.9, 3.5, -7.0):
        plant.reset(base_pose=(1.0, -2.0, yaw))
        nv = 3 if plant.ideal else 6
        d.qvel[plant.base_dof: plant.base_dof + nv] = rng.normal(size=nv)
        mujoco.mj_forward(m, d)
        planar = plant.planar_states(d.qpos[None], d.qvel[None])[0]
        R = d.xmat[body].reshape(3, 3)
        np.testing.assert_allclose(planar[:3], [*d.xpos[body][:2], math.atan2(R[1, 0], R[0, 0])], atol=1e-12)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 1)  # (angular, linear), local
        np.testing.assert_allclose(YoubotPlant.body_twists(planar[None])[0], [vel[3], vel[4], vel[2]], atol=1e-12)
        vel_world = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel_world, 0)
        np.testing.assert_allclose(planar[3:], [vel_world[3], vel_world[4], vel_world[2]], atol=1e-12)


# ----------------------------------------------------------------------------- home keyframe, exported file
@pytest.mark.parametrize("combo", COMBOS)
def test_home_keyframe_stands_still_in_the_exported_file(combo, tmp_path):
    """The plant's exported MJCF (what MuJoCo's viewer loads) has a ``home`` keyframe at the state every
    episode starts from; reset to it, the robot stands: the base on its (settled) rollers moves under
    6 mm in 1 s (free wheels roll on the envelope ripple, see above), the arm held by the keyframe's
    gravity torques under 0.02 rad."""
    wheel_model, arm = combo
    plant = YoubotPlant(P, wheel_model, arm)
    key = plant.model.key("home").id
    np.testing.assert_array_equal(plant.model.key_qpos[key], plant.initial_qpos())
    from omni_gym.plant import main

    out = tmp_path / "youbot.xml"
    main(["--wheel-model", wheel_model, "--arm", arm, "--out", str(out)])
    m = mujoco.MjModel.from_xml_path(str(out))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    np.testing.assert_allclose(d.qpos, plant.initial_qpos(), atol=1e-5)  # the file keeps 6 digits
    start = d.qpos.copy()
    mujoco.mj_step(m, d, nstep=int(round(1.0 / m.opt.timestep)))
    assert d.warning.number.sum() == 0
    b = plant.base_qpos
    assert np.hypot(*(d.qpos[b: b + 2] - start[b: b + 2])) < 6e-3
    if plant.n_arm:
        assert np.abs(d.qpos[plant.arm_qpos] - start[plant.arm_qpos]).max() < 0.02


def test_spec_model_matches_its_exported_xml():
    """The XML written from the spec loads as the same model, to the writer's 6 significant digits."""
    spec = build_spec(P, "rollers", "joints", reference_markers=1)
    m, x = spec.compile(), mujoco.MjModel.from_xml_string(spec.to_xml())
    for field in ("body_mass", "body_inertia", "body_pos", "dof_armature", "dof_damping", "geom_friction",
                  "geom_size", "jnt_range", "actuator_ctrlrange", "actuator_gear", "opt.timestep"):
        a = m.opt.timestep if field == "opt.timestep" else getattr(m, field)
        b = x.opt.timestep if field == "opt.timestep" else getattr(x, field)
        np.testing.assert_allclose(b, a, rtol=5e-6, atol=1e-9, err_msg=field)
