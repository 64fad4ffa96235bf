"""Generate the youBot MJCF model from one parameter set (:mod:`omni_gym.robot.params`).

Nothing is read from disk and nothing is downloaded: the model is built from primitives, so every
number in it comes from :class:`~omni_gym.robot.params.YoubotParams`.

Two wheel models (``wheel_model``):

``"rollers"``
    The base on a free joint; each mecanum wheel is a hinge carrying ``n_rollers`` passive ellipsoid
    rollers on frictionless hinges. Only rollers touch the floor, so the base moves through roller–floor
    contact alone. Contact settings as measured to deliver the commanded force (``omni_gym/robot/params.py``, [F]).
``"ideal"``
    The paper's model: the base on planar joints (slide x, slide y, hinge yaw) at base_link, with three
    site actuators that apply the body wrench (Fx, Fy, Mz) in the base frame. The wheels are rigid
    visuals; their spin inertia enters as ``base_armature`` (computed by the plant from J_b, since the
    wheel speeds are J_bᵀ·ν, see :mod:`omni_gym.plant`).

The arm is either on hinges (``arm="joints"``, five motors) or welded at a fixed pose
(``arm="fixed"``, the vehicle-only task).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["WHEEL_NAMES", "WHEEL_MODELS", "ARM_MODES", "build_mjcf", "build_spec"]

WHEEL_NAMES = ("fl", "fr", "rl", "rr")
_GEOM, _TRN = mujoco.mjtGeom, mujoco.mjtTrn
_HINGE, _SLIDE = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
_ORIGIN = (0.0, 0.0, 0.0)  # an inertial frame at the body frame (MjSpec's default NaN means "none given")
WHEEL_MODELS = ("rollers", "ideal")
ARM_MODES = ("joints", "fixed")


# ----------------------------------------------------------------------------- rotation helpers (MuJoCo's)
def _quat_axis_angle(axis: Sequence[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, a / np.linalg.norm(a), float(angle))
    return q


def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q of quaternions (w, x, y, z)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    return out


def _quat_rpy(rpy: Sequence[float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    r, p, y = rpy
    return _quat_mul(_quat_mul(_quat_axis_angle((0, 0, 1), y), _quat_axis_angle((0, 1, 0), p)),
                     _quat_axis_angle((1, 0, 0), r))


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """The quaternion of a rotation matrix, w ≥ 0, its rounding residue (< 1e-15) zeroed for the file."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    q[np.abs(q) < 1e-15] = 0.0
    return -q if q[0] < 0 else q


def _box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = size
    return (mass * (y**2 + z**2) / 12, mass * (x**2 + z**2) / 12, mass * (x**2 + y**2) / 12)


# ----------------------------------------------------------------------------- model pieces
def _roller_frames(params: YoubotParams, wheel: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(position, rotation matrix) of each roller in the wheel frame; the roller axis is column 2.

    Roller k sits at angle φ_k about the axle (+y); its centre is ``roller_axis_radius`` out along the
    radial direction u(φ) and its spin axis is sin γ·t(φ) + cos γ·ŷ, t the rolling tangent, so that at
    the contact point (φ = 0, straight down) the axis makes the signed angle γ with the axle.
    """
    c = params.contact
    gamma = params.base.roller_angles[wheel]
    pitch = 2 * math.pi / c.n_rollers
    frames = []
    for k in range(c.n_rollers):
        phi = (k + c.roller_phase_stagger[wheel]) * pitch
        ry = np.array([[math.cos(phi), 0, math.sin(phi)], [0, 1, 0], [-math.sin(phi), 0, math.cos(phi)]])
        u = ry @ np.array([0.0, 0.0, -1.0])
        t = ry @ np.array([1.0, 0.0, 0.0])
        e3 = math.sin(gamma) * t + math.cos(gamma) * np.array([0.0, 1.0, 0.0])
        e1 = u
        e2 = np.cross(e3, e1)
        frames.append((c.roller_axis_radius * u, np.column_stack([e1, e2, e3])))
    return frames


def _roller_inertia(params: YoubotParams) -> tuple[float, float, float]:
    a, b, c = params.contact.roller_semi_axes
    m = params.contact.roller_mass
    return (m * (b**2 + c**2) / 5, m * (a**2 + c**2) / 5, m * (a**2 + b**2) / 5)


def wheel_inertia(params: YoubotParams) -> np.ndarray:
    """Inertia tensor (3×3, wheel frame, about the axle centre) of one whole wheel: a disc of the wheel
    mass, spin inertia ``wheel_spin_inertia`` about y and m(3r² + w²)/12 about x and z."""
    b = params.base
    itrans = b.wheel_mass * (3 * b.wheel_radius**2 + b.wheel_width**2) / 12
    return np.diag([itrans, b.wheel_spin_inertia, itrans])


def hub_inertia(params: YoubotParams, wheel: int) -> np.ndarray:
    """Hub inertia (3×3, about the axle centre) such that hub + rigidly attached rollers have exactly
    :func:`wheel_inertia`: both wheel models then carry the same wheel, whatever the roller layout."""
    c = params.contact
    rollers = np.zeros((3, 3))
    i_roller = np.diag(_roller_inertia(params))
    for pos, rot in _roller_frames(params, wheel):
        rollers += rot @ i_roller @ rot.T + c.roller_mass * (float(pos @ pos) * np.eye(3) - np.outer(pos, pos))
    hub = wheel_inertia(params) - rollers
    if np.min(np.linalg.eigvalsh(hub)) <= 0:
        raise ValueError("the rollers alone exceed the wheel inertia; lower roller_mass")
    return hub


def _add_wheel(spec: mujoco.MjSpec, base: mujoco.MjsBody, params: YoubotParams, i: int, wheel_model: str) -> None:
    b = params.base
    name = WHEEL_NAMES[i]
    r, w = b.wheel_radius, b.wheel_width
    visual, roller = spec.find_default("visual"), spec.find_default("roller")
    axle = _quat_axis_angle((1, 0, 0), math.pi / 2)
    wheel = base.add_body(name=f"wheel_{name}", pos=b.wheel_positions[i], explicitinertial=True, ipos=_ORIGIN)
    if wheel_model == "rollers":
        c = params.contact
        hub = hub_inertia(params, i)
        wheel.add_joint(name=f"wheel_{name}", type=_HINGE, axis=[0, 1, 0],
                       damping=[b.wheel_damping, 0, 0])  # MuJoCo 4: (linear, quadratic, cubic)
        wheel.mass = b.wheel_mass - c.n_rollers * c.roller_mass
        wheel.fullinertia = [hub[0, 0], hub[1, 1], hub[2, 2], hub[0, 1], hub[0, 2], hub[1, 2]]
        wheel.add_geom(default=visual, type=_GEOM.mjGEOM_CYLINDER, size=[0.025, w / 2, 0], quat=axle,
                       rgba=[0.2, 0.2, 0.2, 1])
        ri = _roller_inertia(params)
        for k, (pos, rot) in enumerate(_roller_frames(params, i)):
            body = wheel.add_body(name=f"roller_{name}_{k}", pos=pos, quat=_quat_from_matrix(rot),
                                  explicitinertial=True, ipos=_ORIGIN, mass=c.roller_mass, inertia=ri)
            body.add_joint(default=roller, name=f"roller_{name}_{k}")
            body.add_geom(default=roller, size=c.roller_semi_axes)
    else:
        wheel.mass = b.wheel_mass
        wheel.inertia = np.diag(wheel_inertia(params))
        wheel.add_geom(default=visual, type=_GEOM.mjGEOM_CYLINDER, size=[r, w / 2, 0], quat=axle,
                       rgba=[0.15, 0.15, 0.15, 1])


def _link5_rotation_at_candle(params: YoubotParams) -> np.ndarray:
    """Orientation of arm link 5 in the base frame at the candle pose (q = 0)."""
    rot = np.eye(3)
    for j in params.arm.joints:
        q = _quat_mul(_quat_rpy(j.origin_rpy), _quat_axis_angle(j.axis, j.candle_q_d))
        rot = rot @ _quat_to_matrix(q)
    return rot


def tool_direction(params: YoubotParams) -> np.ndarray:
    """Unit vector, in the frame of arm link 5, pointing from joint 5 to the tool tip.

    [D] gives no tool frame the facts file quotes; at the candle pose the tool must point straight up,
    so the link-5 axis that is vertical there is taken (found by composing the chain at q = 0).
    """
    up = _link5_rotation_at_candle(params).T @ np.array([0.0, 0.0, 1.0])
    axis = int(np.argmax(np.abs(up)))
    d = np.zeros(3)
    d[axis] = math.copysign(1.0, up[axis])
    return d


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _add_arm(spec: mujoco.MjSpec, base: mujoco.MjsBody, params: YoubotParams, arm: str,
             arm_q: Sequence[float]) -> None:
    a = params.arm
    visual = spec.find_default("visual")
    parent = base.add_body(name="arm_link_0", pos=a.mount_xyz, explicitinertial=True, ipos=_ORIGIN, mass=a.link0_mass,
                           inertia=_box_inertia(a.link0_mass, (0.1, 0.1, 0.1)))
    parent.add_geom(default=visual, type=_GEOM.mjGEOM_CYLINDER, size=[0.05, 0.02, 0], pos=[0, 0, 0.02],
                    rgba=[1, 0.5, 0, 1])
    n = a.n_joints
    for i, j in enumerate(a.joints):
        q_d = j.candle_q_d if arm == "joints" else j.candle_q_d + arm_q[i]
        link = parent.add_body(name=f"arm_link_{i + 1}", pos=j.origin_xyz,
                               quat=_quat_mul(_quat_rpy(j.origin_rpy), _quat_axis_angle(j.axis, q_d)),
                               explicitinertial=True, ipos=j.com, mass=j.mass, inertia=j.inertia)
        if arm == "joints":
            link.add_joint(name=j.name, type=_HINGE, axis=j.axis, range=j.range, armature=j.armature,
                           damping=[j.damping, 0, 0])
        tip = np.asarray(a.joints[i + 1].origin_xyz) if i + 1 < n else tool_direction(params) * a.tool_length * 0.5
        link.add_geom(default=visual, type=_GEOM.mjGEOM_SPHERE, size=[0.035, 0, 0], rgba=[1, 0.5, 0, 1])
        if np.linalg.norm(tip) > 1e-6:
            link.add_geom(default=visual, type=_GEOM.mjGEOM_CAPSULE, size=[0.03, 0, 0], fromto=[0, 0, 0, *tip],
                          rgba=[1, 0.55, 0.1, 1])
        parent = link
    d = tool_direction(params)
    gripper = parent.add_body(name="gripper", explicitinertial=True, ipos=d * a.gripper_com[2],
                              mass=a.gripper_mass, inertia=a.gripper_inertia)
    for side in (-1, 1):
        finger = d * a.tool_length * 0.75
        off = np.cross(d, np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0]))
        off = off / np.linalg.norm(off) * 0.015 * side
        gripper.add_geom(default=visual, type=_GEOM.mjGEOM_BOX, size=[0.006] * 3, pos=finger + off,
                         rgba=[0.3, 0.3, 0.3, 1])
    # The end-effector frame is aligned with the base frame at the candle pose, so that the paper's
    # x0 = [p, 1 0 0 0] holds there (§5): its quaternion is the inverse of link 5's at q = 0.
    gripper.add_site(name="ee", pos=d * a.tool_length, quat=_quat_from_matrix(_link5_rotation_at_candle(params).T),
                     size=[0.01, 0.005, 0.005], rgba=[0, 1, 0, 1])
    _add_payload_slot(gripper, "payload_ee", d * a.tool_length)  # mass set at run time by mismatch scenarios


def _add_payload_slot(parent: mujoco.MjsBody, name: str, pos: Sequence[float]) -> None:
    """A payload slot: a welded, effectively massless body (1e-9 kg); the env core gives it a mass per
    episode (model mismatch)."""
    parent.add_body(name=name, pos=pos, explicitinertial=True, ipos=_ORIGIN, mass=1e-9,
                    inertia=[1e-12] * 3)


def build_spec(
    params: YoubotParams = DEFAULT_PARAMS,
    wheel_model: str = "rollers",
    arm: str = "joints",
    arm_q: Sequence[float] | None = None,
    base_armature: Sequence[float] = (0.0, 0.0, 0.0),
    reference_markers: int = 0,
) -> mujoco.MjSpec:
    """The youBot on a floor as a :class:`mujoco.MjSpec`, with a ``home`` keyframe.

    Args:
        params: the robot parameter set.
        wheel_model: ``"rollers"`` or ``"ideal"`` (see the module docstring).
        arm: ``"joints"`` (five hinges with motors) or ``"fixed"`` (welded at ``arm_q``).
        arm_q: zero-at-candle joint values of the welded arm (rad); default ``params.arm.home_q``.
        base_armature: ideal model only: armature (kg, kg, kg·m²) of the planar base joints x, y, yaw,
            i.e. the wheels' spin inertia seen by the base (eq. 36's H includes it).
        reference_markers: number of mocap spheres drawn for the reference (0 for none).

    The ``home`` keyframe is the robot at the origin, the arm at ``params.arm.home_q`` and held there
    by its motors (``ctrl``: the gravity torques). On the rollers it is where the model starts, the
    rollers not yet sunk into their contacts: :class:`omni_gym.plant.YoubotPlant` settles it, and its
    ``spec`` holds the settled keyframe (``python -m omni_gym.plant --out youbot.xml`` writes that file
    for MuJoCo's viewer).

    The env compiles the spec itself. Its XML (``spec.to_xml()``, :func:`build_mjcf`) is for viewers and
    other tools: MuJoCo's writer keeps 6 significant digits, so the model it loads differs from the
    compiled spec by up to 4e-6 (relative) in its inertias and frames.
    """
    if wheel_model not in WHEEL_MODELS:
        raise ValueError(f"unknown wheel_model {wheel_model!r}; valid: {', '.join(WHEEL_MODELS)}")
    if arm not in ARM_MODES:
        raise ValueError(f"unknown arm mode {arm!r}; valid: {', '.join(ARM_MODES)}")
    arm_q = params.arm.home_q if arm_q is None else tuple(arm_q)
    if len(arm_q) != params.arm.n_joints:
        raise ValueError(f"arm_q must have {params.arm.n_joints} entries, got {len(arm_q)}")
    b, c = params.base, params.contact
    solimp = [*c.solimp, 0.5, 2.0]  # (d0, d_width, width) and MuJoCo's default midpoint and power
    spec = mujoco.MjSpec()
    spec.modelname = f"youbot_{wheel_model}_{arm}"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    o = spec.option
    o.timestep = params.timestep
    o.integrator, o.cone = mujoco.mjtIntegrator.mjINT_IMPLICITFAST, mujoco.mjtCone.mjCONE_PYRAMIDAL
    o.solver, o.iterations, o.ls_iterations = mujoco.mjtSolver.mjSOL_NEWTON, 50, 20
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.visual.quality.shadowsize = 2048

    # defaults: nothing collides but the rollers (contype 2) and the floor (conaffinity 2)
    spec.default.geom.contype = spec.default.geom.conaffinity = 0
    visual = spec.add_default("visual", spec.default)
    visual.geom.group = 1
    roller = spec.add_default("roller", spec.default)
    g = roller.geom
    g.type, g.contype, g.conaffinity, g.condim, g.group = _GEOM.mjGEOM_ELLIPSOID, 2, 1, 3, 2
    g.rgba, g.friction, g.solref, g.solimp = [0.1, 0.1, 0.1, 1], [c.friction, 0.005, 0.0001], c.solref, solimp
    j = roller.joint
    j.type, j.axis, j.damping, j.armature, j.frictionloss = _HINGE, [0, 0, 1], [0, 0, 0], 0.0, 0.0

    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.82, 0.82, 0.85], rgb2=[0.7, 0.7, 0.74], width=512, height=512)
    grid = spec.add_material(name="grid", texrepeat=[1, 1], texuniform=True, reflectance=0.05)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.4, 0.6, 0.8], rgb2=[0, 0, 0], width=512, height=512)

    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 6], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=[0.8, 0.8, 0.8])
    world.add_geom(name="floor", type=_GEOM.mjGEOM_PLANE, size=[0, 0, 0.05], material="grid", contype=1,
                   conaffinity=2, condim=3, friction=[c.friction, 0.005, 0.0001], solref=c.solref, solimp=solimp)
    base = world.add_body(name="base_link", pos=[0, 0, b.height], explicitinertial=True, ipos=_ORIGIN,
                          mass=b.chassis_mass,
                          inertia=_box_inertia(b.chassis_mass, b.chassis_size))
    if wheel_model == "rollers":
        base.add_freejoint(name="base")
    else:
        for name, kind, axis, armature in zip(("base_x", "base_y", "base_yaw"), (_SLIDE, _SLIDE, _HINGE),
                                              np.eye(3), base_armature, strict=True):
            base.add_joint(name=name, type=kind, axis=axis, armature=armature)
    base.add_geom(name="chassis", default=visual, type=_GEOM.mjGEOM_BOX, size=np.asarray(b.chassis_size) / 2,
                  rgba=[0.95, 0.6, 0.1, 1])
    base.add_site(name="base", size=[0.01, 0.005, 0.005])
    _add_payload_slot(base, "payload_base", [0, 0, b.chassis_size[2] / 2])
    camera = base.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK, pos=[-2.2, -2.2, 1.8])
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = [0.7071, -0.7071, 0, 0.35, 0.35, 0.87]
    for i in range(4):
        _add_wheel(spec, base, params, i, wheel_model)
    _add_arm(spec, base, params, arm, arm_q)
    for k in range(reference_markers):
        world.add_body(name=f"ref_{k}", mocap=True).add_geom(
            default=visual, type=_GEOM.mjGEOM_SPHERE, size=[0.02, 0, 0], rgba=[0.1, 0.8, 0.1, 0.6])

    def motor(name: str, target: str, transmission: mujoco.mjtTrn, gear: Sequence[float], limit: float | None) -> None:
        act = spec.add_actuator(name=name, target=target, trntype=transmission, gear=[*gear, 0, 0, 0, 0, 0][:6])
        act.set_to_motor()
        if limit is not None:
            act.ctrlrange = [-limit, limit]

    if wheel_model == "rollers":
        for n in WHEEL_NAMES:
            motor(f"wheel_{n}", f"wheel_{n}", _TRN.mjTRN_JOINT, [1], b.wheel_torque_limit)
    else:
        for i, n in enumerate(("fx", "fy", "mz")):
            motor(f"base_{n}", "base", _TRN.mjTRN_SITE, np.eye(6)[(0, 1, 5)[i]], None)
    if arm == "joints":
        for jnt in params.arm.joints:
            motor(jnt.name, jnt.name, _TRN.mjTRN_JOINT, [1], jnt.torque_limit)

    # the home keyframe: the model's qpos0 (the base where it was put) with the arm at home, its motors
    # holding it against gravity (ctrl = the bias torques there), so that it stands still in a viewer
    model = spec.compile()
    data = mujoco.MjData(model)
    ctrl = np.zeros(model.nu)
    if arm == "joints":
        names = [jnt.name for jnt in params.arm.joints]
        data.qpos[[model.joint(n).qposadr[0] for n in names]] = params.arm.home_q
        mujoco.mj_forward(model, data)
        ctrl[[model.actuator(n).id for n in names]] = data.qfrc_bias[[model.joint(n).dofadr[0] for n in names]]
    mocap = model.body_mocapid >= 0
    spec.add_key(name="home", qpos=data.qpos, ctrl=ctrl, mpos=model.body_pos[mocap].ravel(),
                 mquat=model.body_quat[mocap].ravel())
    return spec


def build_mjcf(*args: Any, **kwargs: Any) -> str:
    """The MJCF XML of :func:`build_spec` (the same arguments), for MuJoCo's viewer and other tools: MuJoCo's
    writer keeps 6 significant digits, so the model it loads differs from the compiled spec by up to 4e-6."""
    return build_spec(*args, **kwargs).to_xml()
