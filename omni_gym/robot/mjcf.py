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

import mujoco
import numpy as np

from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams

__all__ = ["WHEEL_NAMES", "WHEEL_MODELS", "ARM_MODES", "build_mjcf"]

WHEEL_NAMES = ("fl", "fr", "rl", "rr")
_PAYLOAD_INERTIAL = '<inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>'
"""Payload slots (``payload_base`` on top of the chassis, ``payload_ee`` at the tool tip) are welded,
effectively massless bodies; the env core gives them a mass per episode (model mismatch)."""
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


def _v(x: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.9g}" for v in x)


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


def _wheel_xml(params: YoubotParams, i: int, wheel_model: str) -> str:
    b = params.base
    name = WHEEL_NAMES[i]
    r, w = b.wheel_radius, b.wheel_width
    lines = [f'<body name="wheel_{name}" pos="{_v(b.wheel_positions[i])}">']
    if wheel_model == "rollers":
        c = params.contact
        hub_mass = b.wheel_mass - c.n_rollers * c.roller_mass
        hub = hub_inertia(params, i)
        full = (hub[0, 0], hub[1, 1], hub[2, 2], hub[0, 1], hub[0, 2], hub[1, 2])
        lines.append(f'  <joint name="wheel_{name}" type="hinge" axis="0 1 0" damping="{b.wheel_damping:.9g}"/>')
        lines.append(f'  <inertial pos="0 0 0" mass="{hub_mass:.9g}" fullinertia="{_v(full)}"/>')
        lines.append(f'  <geom class="visual" type="cylinder" size="0.025 {w / 2:.6g}" '
                     f'quat="{_v(_quat_axis_angle((1, 0, 0), math.pi / 2))}" rgba="0.2 0.2 0.2 1"/>')
        ri = _roller_inertia(params)
        for k, (pos, rot) in enumerate(_roller_frames(params, i)):
            lines.append(f'  <body name="roller_{name}_{k}" pos="{_v(pos)}" quat="{_v(_quat_from_matrix(rot))}">')
            lines.append(f'    <joint name="roller_{name}_{k}" class="roller"/>')
            lines.append(f'    <inertial pos="0 0 0" mass="{c.roller_mass:.9g}" diaginertia="{_v(ri)}"/>')
            lines.append(f'    <geom class="roller" size="{_v(c.roller_semi_axes)}"/>')
            lines.append("  </body>")
    else:
        lines.append(f'  <inertial pos="0 0 0" mass="{b.wheel_mass:.9g}" '
                     f'diaginertia="{_v(np.diag(wheel_inertia(params)))}"/>')
        lines.append(f'  <geom class="visual" type="cylinder" size="{r:.6g} {w / 2:.6g}" '
                     f'quat="{_v(_quat_axis_angle((1, 0, 0), math.pi / 2))}" rgba="0.15 0.15 0.15 1"/>')
    lines.append("</body>")
    return "\n".join(lines)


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


def _arm_xml(params: YoubotParams, arm: str, arm_q: Sequence[float]) -> str:
    a = params.arm
    lines = [f'<body name="arm_link_0" pos="{_v(a.mount_xyz)}">',
             f'<inertial pos="0 0 0" mass="{a.link0_mass:.9g}" '
             f'diaginertia="{_v(_box_inertia(a.link0_mass, (0.1, 0.1, 0.1)))}"/>',
             '<geom class="visual" type="cylinder" size="0.05 0.02" pos="0 0 0.02" rgba="1 0.5 0 1"/>']
    depth = 1
    n = a.n_joints
    for i, j in enumerate(a.joints):
        if arm == "joints":
            q = _quat_mul(_quat_rpy(j.origin_rpy), _quat_axis_angle(j.axis, j.candle_q_d))
        else:
            q = _quat_mul(_quat_rpy(j.origin_rpy), _quat_axis_angle(j.axis, j.candle_q_d + arm_q[i]))
        lines.append(f'<body name="arm_link_{i + 1}" pos="{_v(j.origin_xyz)}" quat="{_v(q)}">')
        if arm == "joints":
            lines.append(f'  <joint name="{j.name}" type="hinge" axis="{_v(j.axis)}" '
                         f'range="{_v(j.range)}" armature="{j.armature:.9g}" damping="{j.damping:.9g}"/>')
        lines.append(f'  <inertial pos="{_v(j.com)}" mass="{j.mass:.9g}" diaginertia="{_v(j.inertia)}"/>')
        if i + 1 < n:
            tip = np.asarray(a.joints[i + 1].origin_xyz)
        else:
            tip = tool_direction(params) * a.tool_length * 0.5
        lines.append('  <geom class="visual" type="sphere" size="0.035" rgba="1 0.5 0 1"/>')
        if np.linalg.norm(tip) > 1e-6:
            lines.append(f'  <geom class="visual" type="capsule" size="0.03" fromto="0 0 0 {_v(tip)}" '
                         'rgba="1 0.55 0.1 1"/>')
        depth += 1
    d = tool_direction(params)
    lines.append('<body name="gripper" pos="0 0 0">')
    lines.append(f'  <inertial pos="{_v(d * a.gripper_com[2])}" mass="{a.gripper_mass:.9g}" '
                 f'diaginertia="{_v(a.gripper_inertia)}"/>')
    for side in (-1, 1):
        finger = d * a.tool_length * 0.75
        off = np.cross(d, np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0]))
        off = off / np.linalg.norm(off) * 0.015 * side
        lines.append(f'  <geom class="visual" type="box" size="0.006 0.006 0.006" pos="{_v(finger + off)}" '
                     'rgba="0.3 0.3 0.3 1"/>')
    # The end-effector frame is aligned with the base frame at the candle pose, so that the paper's
    # x0 = [p, 1 0 0 0] holds there (§5): its quaternion is the inverse of link 5's at q = 0.
    ee_quat = _quat_from_matrix(_link5_rotation_at_candle(params).T)
    lines.append(f'  <site name="ee" pos="{_v(d * a.tool_length)}" quat="{_v(ee_quat)}" size="0.01" rgba="0 1 0 1"/>')
    # an empty payload slot at the tool tip (mass set at run time by mismatch scenarios)
    lines.append(f'  <body name="payload_ee" pos="{_v(d * a.tool_length)}">{_PAYLOAD_INERTIAL}</body>')
    lines.append("</body>")
    lines.extend(["</body>"] * depth)
    return "\n".join(lines)


def build_mjcf(
    params: YoubotParams = DEFAULT_PARAMS,
    wheel_model: str = "rollers",
    arm: str = "joints",
    arm_q: Sequence[float] | None = None,
    base_armature: Sequence[float] = (0.0, 0.0, 0.0),
    reference_markers: int = 0,
) -> str:
    """Return the MJCF XML of the youBot on a floor.

    Args:
        params: the robot parameter set.
        wheel_model: ``"rollers"`` or ``"ideal"`` (see the module docstring).
        arm: ``"joints"`` (five hinges with motors) or ``"fixed"`` (welded at ``arm_q``).
        arm_q: zero-at-candle joint values of the welded arm (rad); default ``params.arm.home_q``.
        base_armature: ideal model only: armature (kg, kg, kg·m²) of the planar base joints x, y, yaw,
            i.e. the wheels' spin inertia seen by the base (eq. 36's H includes it).
        reference_markers: number of mocap spheres drawn for the reference (0 for none).
    """
    if wheel_model not in WHEEL_MODELS:
        raise ValueError(f"unknown wheel_model {wheel_model!r}; valid: {', '.join(WHEEL_MODELS)}")
    if arm not in ARM_MODES:
        raise ValueError(f"unknown arm mode {arm!r}; valid: {', '.join(ARM_MODES)}")
    arm_q = params.arm.home_q if arm_q is None else tuple(arm_q)
    if len(arm_q) != params.arm.n_joints:
        raise ValueError(f"arm_q must have {params.arm.n_joints} entries, got {len(arm_q)}")
    b, c = params.base, params.contact
    if wheel_model == "rollers":
        base_joints = '<freejoint name="base"/>'
    else:
        ax, ay, ayaw = base_armature
        base_joints = (f'<joint name="base_x" type="slide" axis="1 0 0" armature="{ax:.9g}"/>\n'
                       f'<joint name="base_y" type="slide" axis="0 1 0" armature="{ay:.9g}"/>\n'
                       f'<joint name="base_yaw" type="hinge" axis="0 0 1" armature="{ayaw:.9g}"/>')
    wheels = "\n".join(_wheel_xml(params, i, wheel_model) for i in range(4))
    arm_xml = _arm_xml(params, arm, arm_q)
    actuators = []
    if wheel_model == "rollers":
        for n in WHEEL_NAMES:
            actuators.append(f'<motor name="wheel_{n}" joint="wheel_{n}" gear="1" '
                             f'ctrlrange="{-b.wheel_torque_limit:.9g} {b.wheel_torque_limit:.9g}"/>')
    else:
        for n, g in (("fx", "1 0 0 0 0 0"), ("fy", "0 1 0 0 0 0"), ("mz", "0 0 0 0 0 1")):
            actuators.append(f'<motor name="base_{n}" site="base" gear="{g}"/>')
    if arm == "joints":
        for j in params.arm.joints:
            actuators.append(f'<motor name="{j.name}" joint="{j.name}" gear="1" '
                             f'ctrlrange="{-j.torque_limit:.9g} {j.torque_limit:.9g}"/>')
    markers = "\n".join(
        f'<body name="ref_{k}" mocap="true"><geom class="visual" type="sphere" size="0.02" '
        f'rgba="0.1 0.8 0.1 0.6"/></body>' for k in range(reference_markers))
    chassis_inertia = _box_inertia(b.chassis_mass, b.chassis_size)
    sx, sy, sz = (s / 2 for s in b.chassis_size)
    return f"""<mujoco model="youbot_{wheel_model}_{arm}">
<compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
<option timestep="{params.timestep:.9g}" integrator="implicitfast" cone="pyramidal" solver="Newton"
        iterations="50" ls_iterations="20"/>
<visual><global offwidth="1280" offheight="960"/><quality shadowsize="2048"/></visual>
<default>
  <geom contype="0" conaffinity="0"/>
  <default class="visual"><geom contype="0" conaffinity="0" group="1"/></default>
  <default class="roller">
    <geom type="ellipsoid" contype="2" conaffinity="1" condim="3" group="2" rgba="0.1 0.1 0.1 1"
          friction="{c.friction:.9g} 0.005 0.0001" solref="{_v(c.solref)}" solimp="{_v(c.solimp)}"/>
    <joint type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>
  </default>
</default>
<asset>
  <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.85" rgb2="0.7 0.7 0.74" width="512" height="512"/>
  <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.05"/>
  <texture name="sky" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
</asset>
<worldbody>
  <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" diffuse="0.8 0.8 0.8"/>
  <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2"
        condim="3" friction="{c.friction:.9g} 0.005 0.0001" solref="{_v(c.solref)}" solimp="{_v(c.solimp)}"/>
  <body name="base_link" pos="0 0 {b.height:.9g}">
    {base_joints}
    <inertial pos="0 0 0" mass="{b.chassis_mass:.9g}" diaginertia="{_v(chassis_inertia)}"/>
    <geom name="chassis" class="visual" type="box" size="{sx:.6g} {sy:.6g} {sz:.6g}" rgba="0.95 0.6 0.1 1"/>
    <site name="base" pos="0 0 0" size="0.01"/>
    <body name="payload_base" pos="0 0 {b.chassis_size[2] / 2:.9g}">{_PAYLOAD_INERTIAL}</body>
    <camera name="track" mode="track" pos="-2.2 -2.2 1.8" xyaxes="0.7071 -0.7071 0 0.35 0.35 0.87"/>
{wheels}
{arm_xml}
  </body>
{markers}
</worldbody>
<actuator>
{chr(10).join(actuators)}
</actuator>
</mujoco>
"""
