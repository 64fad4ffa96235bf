"""The compiled hot path of an env step: numba kernels over N rows (one robot is a row of one).

Each kernel is the only implementation of what it computes; the env core (:mod:`omni_gym.envs.core`),
the plant and the tasks call them. They loop over rows with scalar arithmetic, so that a step costs a
few kernel calls instead of a hundred small NumPy operations (at N = 1 those dominated the step).

The step's kernels read and write the core's (N, ·) buffers through two records bound once, when the
core is built (numba ``StructRef`` records that hold the arrays, not copies of them): :class:`CoreBuffers`
(the action path, the step's outcome, the robot's state, the reward terms and the info) and the task's
(:class:`BaseTaskBuffers`, :class:`WholeBodyTaskBuffers`: reference, observation layout). A kernel call
then passes two objects instead of the 10 to 40 arrays it reads: unboxing arguments, about 0.1 µs
each, was most of a step's cost at N = 1; and the core calls the step's two kernels through their
compiled code bound once (:func:`compiled`), which skips the type resolution of every call. A step
is :func:`act` (the delayed action and the controls), the physics, and the task's fused kernel
(:func:`base_step`, :func:`whole_body_step`: :func:`outcome`, :func:`sense`, the task's observation,
:func:`terms`, :func:`finish`). Where Python has a part before the observation (the sensor model's
noise draws, a user's reference) the fused kernel runs as two halves around it (:func:`stepped`, then
:func:`measure` and :func:`base_observed` or :func:`whole_body_observed`); where not every row steps,
the pieces run one by one.

The batched helpers (:func:`planar_states`, :func:`quat_errors`, ...) that the plant, the tasks and the
controllers call return arrays, and share their per-row code with the step's kernels. Compiled on first
use and cached on disk (numba's ``cache=True``): the first process pays the compile once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.core.typing.typeof import Purpose, typeof
from numba.experimental import structref

__all__ = ["BaseTaskBuffers", "CoreBuffers", "SensorBuffers", "WholeBodyTaskBuffers", "act", "all_finite",
           "base_observe", "base_observed", "base_references", "base_step", "body_twists", "compiled", "finish",
           "measure", "measured_configurations", "motor_envelope", "normalised_actions", "outcome", "planar_states",
           "pose_errors", "quat_errors", "sense", "site_bias_accelerations", "stepped", "terms", "to_heading_frame",
           "vehicle_law", "whole_body_observe", "whole_body_observed", "whole_body_references", "whole_body_step",
           "whole_body_task", "whole_body_torques"]

_TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------- the step's records
def _record(name: str, fields: tuple[str, ...], doc: str) -> type:
    """A numba StructRef type and its Python proxy, constructed with the fields as keyword arguments by a
    compiled constructor ``_new_<name>`` of this module (cached on disk as the kernels are): its arrays
    are the caller's own, so that kernels and Python see the same memory."""

    class RecordType(types.StructRef):
        def preprocess_fields(self, fields):
            return tuple((k, types.unliteral(t)) for k, t in fields)

    RecordType.__name__ = RecordType.__qualname__ = f"{name}Type"
    structref.register(RecordType)

    def __new__(cls, **values):
        missing, unknown = sorted(set(fields) - set(values)), sorted(set(values) - set(fields))
        if missing or unknown:
            raise TypeError(f"{name}: missing fields {missing}, unknown fields {unknown}")
        return globals()[f"_new_{name}"](*(values[k] for k in fields))

    proxy = type(name, (structref.StructRefProxy,), {"__new__": __new__, "__doc__": doc, "fields": fields,
                                                     "__module__": __name__})
    structref.define_proxy(proxy, RecordType, list(fields))
    globals()[RecordType.__name__] = RecordType  # module-level: numba's cache finds the type again
    return proxy


CoreBuffers = _record("CoreBuffers", (
    # the action path (:func:`act`)
    "scale", "wrench", "jb_pinv", "jb", "ideal", "qpos", "qvel", "wheel_dof", "twist", "limit", "inv_no_load",
    "strength", "arm_strength", "arm_limits", "damping", "coulomb", "smoothing", "ctrl", "wheel_act", "wrench_act",
    "arm_act", "tau_out", "arm_out", "clipped", "torque_scale", "a_out", "delay", "delay_buf", "acting",
    # the step's outcome (:func:`outcome`)
    "rows", "dt", "steps", "elapsed", "warnings", "bad_before", "time", "t_before", "tolerance", "duration",
    "max_steps", "healthy", "truncated",
    # the true state (:func:`sense`)
    "base_qpos", "base_dof", "arm_qpos", "arm_dof", "planar", "wheels", "joints", "joint_rates",
    # the reward terms and the common info (:func:`terms`), the step's result (:func:`finish`)
    "pos_err", "ori_err", "w_pos", "w_ori", "w_eff", "start", "obs", "bound", "half_width", "r_pos", "r_ori",
    "r_eff", "r_div", "diverged", "reward", "force", "base_pose", "base_twist", "time_out", "in_bound", "last_obs",
    "info_f", "info_b", "info_i", "last_f", "last_b", "last_i",
), """The env core's buffers and constants that the step's kernels read and write (see the module docstring).""")

BaseTaskBuffers = _record("BaseTaskBuffers", (
    "paper", "stage", "tracking_end", "tolerance", "ref", "base_frame", "sensing", "m_planar", "m_wheels",
    "info_ref", "info_stage",
), """The vehicle task's buffers (:func:`base_observe`): the §6 reference, the measured state observed.""")

WholeBodyTaskBuffers = _record("WholeBodyTaskBuffers", (
    "site_xpos", "site_xquat", "cvel", "subtree_com", "site", "body", "root", "ee_pos", "ee_quat", "ee_vel",
    "m_ee_pos", "m_ee_quat", "m_ee_vel", "m_planar", "m_joints", "m_joint_rates", "m_wheels", "paper",
    "regulation_end", "setpoint", "setpoint_quat", "height", "tracking_quat", "ref_pos", "ref_quat", "ref_vel",
    "ref_acc", "stage", "preview", "preview_at", "ahead_pos", "ahead_quat", "base_frame", "sensing", "info_ee_pos",
    "info_ee_quat", "info_ref", "info_stage", "s_qpos", "s_qvel", "s_site_xpos", "s_site_xquat", "s_cvel",
    "s_subtree_com",
), """The whole-body task's buffers (:func:`whole_body_observe`): the physics' site and body outputs, the end
effector (true and measured), the §5 reference and its preview; with sensing the scratch simulations that
give the measured state's kinematics (``s_*``, :func:`measured_configurations`).""")

SensorBuffers = _record("SensorBuffers", (
    "encoders", "resolution", "ideal", "wheel_qpos", "qpos", "dt", "elapsed", "ideal_angles", "prev", "noise_std",
    "noise", "planar", "joints", "joint_rates", "wheels", "m_planar", "m_joints", "m_joint_rates", "m_wheels",
), """The sensor model's buffers (:func:`measure`): the encoders' resolution and last counts, the noise drawn,
the true state sensed and what the sensors report of it.""")


def compiled(kernel, *args):
    """The compiled code of ``kernel`` for the types of ``args``, as a callable that takes arguments of
    those types (numba's ``Dispatcher.compile``: loaded from the disk cache, or compiled, as a call would).

    A call of the kernel itself resolves its arguments' types first: for each record about 0.7 µs (its
    ``_numba_type_`` looked up twice and the hash of a type of up to 77 fields), against 0.2 µs for an
    array, and most of what a step's kernels cost at N = 1. The core binds its step's two kernels this
    way once (``YoubotCore._bind_step``). Only for arguments whose types are fixed, as a record's are: an
    array of another dtype raises ``TypeError``, but one of another number of dimensions or layout would
    be misread, so a caller checks those.
    """
    return kernel.compile(tuple(typeof(a, Purpose.argument) for a in args))


@njit(cache=True)
def _new_CoreBuffers(*values):
    return CoreBuffers(*values)


@njit(cache=True)
def _new_BaseTaskBuffers(*values):
    return BaseTaskBuffers(*values)


@njit(cache=True)
def _new_WholeBodyTaskBuffers(*values):
    return WholeBodyTaskBuffers(*values)


@njit(cache=True)
def _new_SensorBuffers(*values):
    return SensorBuffers(*values)


@njit(cache=True)
def _remainder(x: float, y: float) -> float:
    """x − y·round(x / y), ties to even (Python's math.remainder, NumPy's np.round)."""
    return x - y * np.round(x / y)


# ----------------------------------------------------------------------------- the base's state
@njit(cache=True)
def _planar_state(qpos: np.ndarray, qvel: np.ndarray, i: int, a: int, b: int, ideal: bool, out: np.ndarray,
                  r: int) -> None:
    """Row r of ``out`` = (x, y, ψ, ẋ, ẏ, ψ̇) of simulation i (see :func:`planar_states`)."""
    if ideal:
        yaw = qpos[i, a + 2]
        if abs(yaw) > math.pi:
            yaw = _remainder(yaw, _TWO_PI)
        out[r, 0], out[r, 1], out[r, 2] = qpos[i, a], qpos[i, a + 1], yaw
        out[r, 3], out[r, 4], out[r, 5] = qvel[i, b], qvel[i, b + 1], qvel[i, b + 2]
    else:
        qw, qx, qy, qz = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
        wx, wy, wz = qvel[i, b + 3], qvel[i, b + 4], qvel[i, b + 5]
        out[r, 0], out[r, 1] = qpos[i, a], qpos[i, a + 1]
        out[r, 2] = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        out[r, 3], out[r, 4] = qvel[i, b], qvel[i, b + 1]
        # free joint: angular velocity in the body frame; world z component = third row of R
        out[r, 5] = 2 * (qx * qz - qw * qy) * wx + 2 * (qy * qz + qw * qx) * wy + (1 - 2 * (qx * qx + qy * qy)) * wz


@njit(cache=True)
def planar_states(qpos: np.ndarray, qvel: np.ndarray, a: int, b: int, ideal: bool) -> np.ndarray:
    """(x, y, ψ, ẋ, ẏ, ψ̇) of the base (N, 6), world frame, ψ in [−π, π], from qpos (N, nq), qvel (N, nv):
    planar joints at qpos[a:a+3] (ideal plant) or the free joint at qpos[a:a+7], qvel[b:b+6] (rollers)."""
    n = qpos.shape[0]
    out = np.empty((n, 6))
    for i in range(n):
        _planar_state(qpos, qvel, i, a, b, ideal, out, i)
    return out


@njit(cache=True)
def _body_twist(planar: np.ndarray, i: int, out: np.ndarray) -> None:
    """Row i of ``out`` = (vx, vy, ωz) in the heading frame of row i of ``planar``."""
    c, s = math.cos(planar[i, 2]), math.sin(planar[i, 2])
    vx, vy = planar[i, 3], planar[i, 4]
    out[i, 0] = c * vx + s * vy
    out[i, 1] = c * vy - s * vx
    out[i, 2] = planar[i, 5]


@njit(cache=True)
def body_twists(planar: np.ndarray) -> np.ndarray:
    """(vx, vy, ωz) in the base's heading frame (N, 3) of planar states (N, 6)."""
    out = np.empty((planar.shape[0], 3))
    for i in range(planar.shape[0]):
        _body_twist(planar, i, out)
    return out


@njit(cache=True)
def _wheel_speeds(qvel: np.ndarray, twist: np.ndarray, i: int, ideal: bool, jb: np.ndarray, wheel_dof: np.ndarray,
                  out: np.ndarray) -> None:
    """Row i of ``out`` = the wheel speeds of row i: J_bᵀ ν of its body twist on the ideal plant (eq. 32),
    the hinge rates with rollers."""
    for k in range(4):
        if ideal:
            out[i, k] = twist[i, 0] * jb[0, k] + twist[i, 1] * jb[1, k] + twist[i, 2] * jb[2, k]
        else:
            out[i, k] = qvel[i, wheel_dof[k]]


@njit(cache=True)
def sense(c, rows: np.ndarray) -> None:
    """The true state of rows ``rows`` into their rows of :class:`CoreBuffers`' ``planar`` (N, 6),
    ``twist`` (N, 3, the body twist), ``wheels`` (N, 4, the wheel speeds), ``joints`` and ``joint_rates``
    (N, n_arm)."""
    qpos, qvel, planar, twist, wheels, joints, joint_rates = c.qpos, c.qvel, c.planar, c.twist, c.wheels, c.joints, \
        c.joint_rates
    a, b, ideal, jb, wheel_dof, arm_qpos, arm_dof = c.base_qpos, c.base_dof, c.ideal, c.jb, c.wheel_dof, c.arm_qpos, \
        c.arm_dof
    for i in rows:
        _planar_state(qpos, qvel, i, a, b, ideal, planar, i)
        _body_twist(planar, i, twist)
        _wheel_speeds(qvel, twist, i, ideal, jb, wheel_dof, wheels)
        for k in range(arm_qpos.shape[0]):
            joints[i, k] = qpos[i, arm_qpos[k]]
            joint_rates[i, k] = qvel[i, arm_dof[k]]


@njit(cache=True)
def measure(s, rows: np.ndarray) -> None:
    """What the robots' sensors report of the true state that :func:`sense` wrote, for rows ``rows``, into
    their rows of :class:`SensorBuffers`' ``m_planar`` (N, 6), ``m_joints``, ``m_joint_rates`` (N, n_arm)
    and ``m_wheels`` (N, 4).

    With ``encoders`` the wheel and joint angles are quantised at the motor, floor(θ / δ) δ with δ the
    ``resolution`` of each (4 + n_arm,), and their rates are the counts differenced over the control period
    ``dt`` (zero at an episode's first observation, ``elapsed`` 0, where the counts start); the wheel
    angles are the hinges' with rollers, and on the ideal plant, which has no wheels, the integral of the
    true wheel speeds J_bᵀ ν (from 0 at the episode's start, in ``ideal_angles``). The last counts are kept
    in ``prev``. With ``noise_std`` > 0 every entry then gets ``noise_std`` times the row's ``noise``
    (N, 6 + 2 n_arm + 4: planar state, joints, joint rates, wheel speeds), standard normal draws that the
    caller made from the row's own generator (``Generator.standard_normal``: ``Generator.normal(0, σ)`` is
    σ times the same draws)."""
    joints, joint_rates, planar, wheels, elapsed = s.joints, s.joint_rates, s.planar, s.wheels, s.elapsed
    m_planar, m_wheels, m_joints, m_joint_rates = s.m_planar, s.m_wheels, s.m_joints, s.m_joint_rates
    encoders, ideal, ideal_angles, qpos, wheel_qpos, prev = (s.encoders, s.ideal, s.ideal_angles, s.qpos,
                                                             s.wheel_qpos, s.prev)
    n_arm = joints.shape[1]
    res, dt, std, noise = s.resolution, s.dt, s.noise_std, s.noise
    for i in rows:
        start = elapsed[i] == 0
        for k in range(6):
            m_planar[i, k] = planar[i, k]
        for k in range(4):
            m_wheels[i, k] = wheels[i, k]
        for k in range(n_arm):
            m_joints[i, k] = joints[i, k]
            m_joint_rates[i, k] = joint_rates[i, k]
        if encoders:
            for k in range(4 + n_arm):
                if k >= 4:
                    angle = joints[i, k - 4]
                elif ideal:
                    angle = 0.0 if start else ideal_angles[i, k] + wheels[i, k] * dt
                    ideal_angles[i, k] = angle
                else:
                    angle = qpos[i, wheel_qpos[k]]
                count = np.floor(angle / res[k]) * res[k]
                rate = (count - (count if start else prev[i, k])) / dt
                prev[i, k] = count
                if k < 4:
                    m_wheels[i, k] = rate * 0.0 if start else rate
                else:
                    m_joints[i, k - 4] = count
                    m_joint_rates[i, k - 4] = joint_rates[i, k - 4] * 0.0 if start else rate
        if std > 0:
            for k in range(6):
                m_planar[i, k] += std * noise[i, k]
            for k in range(n_arm):
                m_joints[i, k] += std * noise[i, 6 + k]
                m_joint_rates[i, k] += std * noise[i, 6 + n_arm + k]
            for k in range(4):
                m_wheels[i, k] += std * noise[i, 6 + 2 * n_arm + k]


# ----------------------------------------------------------------------------- the action path
@njit(cache=True)
def _envelope(speed: float, limit: float, inv_no_load: float) -> tuple[float, float]:
    """(low, high) torque of one motor at ``speed``: ±τ_max, and τ_max·(1 − |ω|/ω₀) in the driving direction."""
    w = speed * inv_no_load
    return -limit * min(1.0, max(0.0, 1.0 + w)), limit * min(1.0, max(0.0, 1.0 - w))


@njit(cache=True)
def motor_envelope(speeds: np.ndarray, limit: float, inv_no_load: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) wheel torques (N, 4) at wheel speeds (N, 4): ±τ_max, and τ_max·(1 − |ω|/ω₀) in the
    driving direction (the back-EMF of a current-controlled motor)."""
    lo, hi = np.empty_like(speeds), np.empty_like(speeds)
    for i in range(speeds.shape[0]):
        for k in range(speeds.shape[1]):
            lo[i, k], hi[i, k] = _envelope(speeds[i, k], limit, inv_no_load)
    return lo, hi


@njit(cache=True)
def act(c, action: np.ndarray, rows: np.ndarray) -> None:
    """Normalised actions (N, n) → the controls of every row (the module docstring of the env core), into
    :class:`CoreBuffers`: rows ``rows`` act on their action of ``delay`` steps ago (zeros before the
    first), kept in ``delay_buf`` (N, max delay + 1, n); then clip to [−1, 1], scale, J_b⁺ (eq. 34) in
    wrench mode with the uniform scaling into the motor envelope, motor strength, the envelope per wheel;
    on the ideal plant the wrench J_b (τ − D ω − C tanh(ω/0.01)).

    The wheel speeds are the hinge rates ``qvel`` with rollers, J_bᵀ of the body ``twist`` last observed
    on the ideal plant. Writes the controls ``ctrl``, the wheel torques ``tau_out`` (N, 4), arm torques
    ``arm_out`` (N, n_arm), whether the action was clipped ``clipped`` (N,), the torque scale (N,) and
    the clipped action ``a_out`` (N, n); and the time and warning counters before the physics step
    (``t_before``, ``bad_before``), which :func:`outcome` compares with those after it.
    """
    n, n_act = action.shape
    acting, buf = c.acting, c.delay_buf
    for i in range(n):
        for k in range(n_act):
            acting[i, k] = action[i, k]
    length = buf.shape[1]
    if length > 1:
        steps, delay = c.steps, c.delay
        for i in rows:
            slot = steps[i] % length
            for k in range(n_act):
                buf[i, slot, k] = action[i, k]
            back = (steps[i] - delay[i]) % length
            late = steps[i] >= delay[i]
            for k in range(n_act):
                acting[i, k] = buf[i, back, k] if late else 0.0
    time, t_before, warnings, bad_before = c.time, c.t_before, c.warnings, c.bad_before
    for i in range(time.shape[0]):
        t_before[i] = time[i]
        for k in range(warnings.shape[1]):
            bad_before[i, k] = warnings[i, k]

    scale, jb, jb_pinv, ctrl = c.scale, c.jb, c.jb_pinv, c.ctrl
    limit, inv_no_load, wrench, ideal = c.limit, c.inv_no_load, c.wrench, c.ideal
    a_out, tau_out, arm_out, torque_scale, clipped = c.a_out, c.tau_out, c.arm_out, c.torque_scale, c.clipped
    qvel, twist, wheel_dof, strength, damping, coulomb = c.qvel, c.twist, c.wheel_dof, c.strength, c.damping, c.coulomb
    smoothing, wrench_act, wheel_act, arm_act = c.smoothing, c.wrench_act, c.wheel_act, c.arm_act
    arm_limits, arm_strength = c.arm_limits, c.arm_strength
    n_arm = arm_limits.shape[0]
    first_arm = 3 if wrench else 4
    tau = np.empty(4)
    speeds = np.empty((n, 4))
    lo = np.empty(4)
    hi = np.empty(4)
    drive = np.empty(4)
    for i in range(n):
        _wheel_speeds(qvel, twist, i, ideal, jb, wheel_dof, speeds)
        cut = False
        for k in range(n_act):
            v = acting[i, k]
            x = min(max(v, -1.0), 1.0)
            cut |= x != v
            a_out[i, k] = x
        for k in range(4):
            lo[k], hi[k] = _envelope(speeds[i, k], limit, inv_no_load)
        s = 1.0
        if wrench:
            f0, f1, f2 = a_out[i, 0] * scale[0], a_out[i, 1] * scale[1], a_out[i, 2] * scale[2]
            for k in range(4):
                tau[k] = f0 * jb_pinv[k, 0] + f1 * jb_pinv[k, 1] + f2 * jb_pinv[k, 2]
            # the largest s ≤ 1 with s·τ inside [lo, hi] (hi ≥ 0 ≥ lo)
            for k in range(4):
                if tau[k] > hi[k]:
                    s = min(s, hi[k] / tau[k])
                elif tau[k] < lo[k]:
                    s = min(s, lo[k] / tau[k])
            if s < 1.0:
                for k in range(4):
                    tau[k] = tau[k] * s
                cut = True
        else:
            for k in range(4):
                tau[k] = a_out[i, k] * scale[k]
        torque_scale[i] = s
        for k in range(4):
            d = tau[k] * strength[i, k]  # a weak motor (strength < 1) delivers s·τ
            t = min(max(d, lo[k]), hi[k])
            cut |= t != d
            tau_out[i, k] = t
        clipped[i] = cut
        if ideal:  # the wrench J_b τ on the planar joints, less the gearbox friction
            for k in range(4):
                drive[k] = tau_out[i, k] - damping[i] * speeds[i, k]
                if coulomb[i] != 0.0:
                    drive[k] -= coulomb[i] * math.tanh(speeds[i, k] / smoothing)
            for j in range(3):
                ctrl[i, wrench_act[j]] = (drive[0] * jb[j, 0] + drive[1] * jb[j, 1] + drive[2] * jb[j, 2]
                                          + drive[3] * jb[j, 3])
        else:
            for k in range(4):
                ctrl[i, wheel_act[k]] = tau_out[i, k]
        for j in range(n_arm):
            v = a_out[i, first_arm + j] * scale[first_arm + j]
            arm_out[i, j] = v
            lim = arm_limits[j]
            ctrl[i, arm_act[j]] = min(max(v * arm_strength[i, j], -lim), lim)


# ----------------------------------------------------------------------------- after the physics
@njit(cache=True)
def outcome(c, rows: np.ndarray) -> bool:
    """After the physics stepped rows ``rows`` by ``dt``: their step counts and episode times advanced,
    then per row (every row, into ``healthy`` and ``truncated`` (N,)) healthy (no bad-state warning
    counted since :func:`act`, and the time advanced as asked; MuJoCo resets a diverged simulation) and
    truncated (the episode's time, or ``max_steps`` > 0 steps, is up). Returns whether every row is
    healthy."""
    dt, t, t_before, bad_after, bad_before = c.dt, c.time, c.t_before, c.warnings, c.bad_before
    steps, elapsed, healthy, truncated = c.steps, c.elapsed, c.healthy, c.truncated
    tolerance, end, max_steps = c.tolerance, c.duration - 1e-9, c.max_steps
    for i in rows:
        steps[i] += 1
        elapsed[i] += dt
    every = True
    for i in range(t.shape[0]):
        same = True
        for k in range(bad_after.shape[1]):
            same &= bad_after[i, k] == bad_before[i, k]
        healthy[i] = same and abs(t[i] - (t_before[i] + dt)) < tolerance
        every &= healthy[i]
        truncated[i] = elapsed[i] >= end or (max_steps > 0 and steps[i] >= max_steps)
    return every


@njit(cache=True)
def terms(c, rows: np.ndarray) -> bool:
    """The reward terms and the common info of rows ``rows`` just observed, into their rows of
    :class:`CoreBuffers`: −w_pos·e_p and −w_ori·e_o (from ``start`` s on), −w_effort·mean(a²), their sum;
    the generalized force applied (J_b τ and the arm torques); the true base pose and twist; the time.
    Then the checks: ``in_bound`` (every observation entry within ±``bound``; NaN is not), and
    ``truncated`` set where the base left the square of ±``half_width`` (the edge of the world).
    Returns whether every row of ``rows`` is in bound."""
    action, tau, arm, jb, planar, obs = c.a_out, c.tau_out, c.arm_out, c.jb, c.planar, c.obs
    n_act = action.shape[1]
    n_arm = arm.shape[1]
    k_eff = -c.w_eff / n_act
    w_pos, w_ori, start, bound, half_width = c.w_pos, c.w_ori, c.start, c.bound, c.half_width
    time, pos_err, ori_err, twist = c.time, c.pos_err, c.ori_err, c.twist
    r_pos, r_ori, r_eff, r_div, diverged, reward = c.r_pos, c.r_ori, c.r_eff, c.r_div, c.diverged, c.reward
    force, base_pose, base_twist, time_out, in_bound, truncated = (c.force, c.base_pose, c.base_twist, c.time_out,
                                                                   c.in_bound, c.truncated)
    every = True
    for i in rows:
        gate = 1.0 if (start <= 0.0 or time[i] >= start) else 0.0
        r_pos[i] = (-w_pos * gate) * pos_err[i]
        r_ori[i] = (-w_ori * gate) * ori_err[i]
        s = 0.0
        for k in range(n_act):
            s += action[i, k] * action[i, k]
        r_eff[i] = s * k_eff
        r_div[i] = 0.0
        diverged[i] = False
        reward[i] = (r_pos[i] + r_ori[i]) + r_eff[i]
        for j in range(3):
            force[i, j] = tau[i, 0] * jb[j, 0] + tau[i, 1] * jb[j, 1] + tau[i, 2] * jb[j, 2] + tau[i, 3] * jb[j, 3]
        for j in range(n_arm):
            force[i, 3 + j] = arm[i, j]
        for k in range(3):
            base_pose[i, k] = planar[i, k]
            base_twist[i, k] = twist[i, k]
        time_out[i] = time[i]
        ok = True
        for k in range(obs.shape[1]):
            if not abs(obs[i, k]) <= bound:
                ok = False
                break
        in_bound[i] = ok
        every &= ok
        if max(abs(planar[i, 0]), abs(planar[i, 1])) > half_width:
            truncated[i] = True
    return every


@njit(cache=True)
def finish(c) -> None:
    """The step's result kept, after a step in which every row stepped, was observed and is in bound: the
    observation into ``last_obs`` and the info into the last finite info (``last_*``)."""
    _copy(c.obs, c.last_obs)
    _copy(c.info_f, c.last_f)
    _copy(c.info_b, c.last_b)
    _copy(c.info_i, c.last_i)


@njit(cache=True)
def _copy(src: np.ndarray, dst: np.ndarray) -> None:
    """dst[:] = src of two (N, k) arrays, as a loop (a slice assignment costs seconds of compile)."""
    for i in range(src.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[i, k]


# ----------------------------------------------------------------------------- the vehicle's task (§6)
@njit(cache=True)
def _base_reference(t: float, stage: int, x: float, y: float, tracking_end: float, tolerance: float,
                    out: np.ndarray, r: int) -> int:
    """Row r of ``out`` = the §6 reference (pose, velocity, acceleration) at time t in ``stage``, after the
    switches (1 → 2 at ``tracking_end``; 2 → 3 within ``tolerance`` of the origin); returns the stage."""
    if stage == 1 and t >= tracking_end:
        stage = 2
    if stage == 2 and math.hypot(x, y) < tolerance:
        stage = 3
    for k in range(9):
        out[r, k] = 0.0
    if stage == 1:
        s2, s = math.sin(t / 2), math.sin(t)
        out[r, 0], out[r, 1], out[r, 3], out[r, 4] = 2 * s2, s, math.cos(t / 2), math.cos(t)
        out[r, 6], out[r, 7] = -s2 / 2, -s
    elif stage == 3:
        c, s = math.cos(t), math.sin(t)
        out[r, 0], out[r, 1], out[r, 3], out[r, 4], out[r, 6], out[r, 7] = c, s, -s, c, -c, -s
    return stage


@njit(cache=True)
def base_references(t: np.ndarray, stage: np.ndarray, position: np.ndarray, tracking_end: float,
                    tolerance: float) -> np.ndarray:
    """The §6 reference (N, 9: pose, velocity, acceleration) at times t (N,) in each row's ``stage``,
    which the switches update in place (1 → 2 at ``tracking_end``; 2 → 3 within ``tolerance`` of the
    origin): the lemniscate [2 sin(t/2), sin t, 0], the origin, the circle [cos t, sin t, 0]."""
    n = t.shape[0]
    out = np.zeros((n, 9))
    for i in range(n):
        stage[i] = _base_reference(t[i], stage[i], position[i, 0], position[i, 1], tracking_end, tolerance, out, i)
    return out


@njit(cache=True)
def pose_errors(planar: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(x − x_d, y − y_d, ψ − ψ_d) (N, 3), the yaw error wrapped to [−π, π]."""
    n = planar.shape[0]
    e = np.empty((n, 3))
    for i in range(n):
        e[i, 0] = planar[i, 0] - ref[i, 0]
        e[i, 1] = planar[i, 1] - ref[i, 1]
        e[i, 2] = _remainder(planar[i, 2] - ref[i, 2], _TWO_PI)
    return e


@njit(cache=True)
def _heading(o: np.ndarray, i: int, src: int, dst: int, count: int, c: float, s: float) -> None:
    """``count`` 3-vectors of row i of ``o`` from column ``src`` on, turned by R_z(ψ)ᵀ (c, s = cos ψ, sin ψ)
    into the columns from ``dst`` on."""
    for j in range(count):
        x, y = o[i, src + 3 * j], o[i, src + 3 * j + 1]
        o[i, dst + 3 * j] = c * x + s * y
        o[i, dst + 3 * j + 1] = c * y - s * x
        o[i, dst + 3 * j + 2] = o[i, src + 3 * j + 2]


@njit(cache=True)
def base_observe(c, t, rows: np.ndarray) -> None:
    """The vehicle's observation (:class:`~omni_gym.envs.base_tracking_v0.YoubotBaseTrackingEnv`) of rows
    ``rows`` into their rows of ``obs``: planar state (6), body twist (3), wheel speeds (4), reference (9),
    pose error (3, yaw wrapped), velocity error (3), and with ``base_frame`` the two errors in the
    heading frame (6), from the measured state (:class:`BaseTaskBuffers`' ``m_planar``, ``m_wheels``).

    ``paper``: the §6 reference at ``time`` into ``ref`` (N, 9), its switch seeing the measured
    position and updating ``stage``; otherwise ``ref`` holds the rows' own references already. The
    errors the reward sees (‖e_xy‖, |e_ψ| into ``pos_err``, ``ori_err``) are those of the true state.
    """
    planar, wheels, true_planar, ref, stage, time, obs = t.m_planar, t.m_wheels, c.planar, t.ref, t.stage, c.time, c.obs
    pos_err, ori_err, info_ref, info_stage = c.pos_err, c.ori_err, t.info_ref, t.info_stage
    paper, tracking_end, tolerance, base_frame, sensing = t.paper, t.tracking_end, t.tolerance, t.base_frame, t.sensing
    for i in rows:
        if paper:
            stage[i] = _base_reference(time[i], stage[i], planar[i, 0], planar[i, 1], tracking_end, tolerance,
                                       ref, i)
        cy, sy = math.cos(planar[i, 2]), math.sin(planar[i, 2])
        for k in range(6):
            obs[i, k] = planar[i, k]
        vx, vy = planar[i, 3], planar[i, 4]
        obs[i, 6], obs[i, 7], obs[i, 8] = cy * vx + sy * vy, cy * vy - sy * vx, planar[i, 5]
        for k in range(4):
            obs[i, 9 + k] = wheels[i, k]
        for k in range(9):
            obs[i, 13 + k] = ref[i, k]
        obs[i, 22] = planar[i, 0] - ref[i, 0]
        obs[i, 23] = planar[i, 1] - ref[i, 1]
        obs[i, 24] = _remainder(planar[i, 2] - ref[i, 2], _TWO_PI)
        for k in range(3):
            obs[i, 25 + k] = planar[i, 3 + k] - ref[i, 3 + k]
        if base_frame:  # R_z(ψ)ᵀ of the world-frame errors (ψ error and rate kept)
            _heading(obs, i, 22, 28, 2, cy, sy)
        if sensing:
            ex, ey = true_planar[i, 0] - ref[i, 0], true_planar[i, 1] - ref[i, 1]
            eyaw = _remainder(true_planar[i, 2] - ref[i, 2], _TWO_PI)
        else:
            ex, ey, eyaw = obs[i, 22], obs[i, 23], obs[i, 24]
        pos_err[i] = math.hypot(ex, ey)
        ori_err[i] = abs(eyaw)
        for k in range(3):
            info_ref[i, k] = ref[i, k]
        info_stage[i] = stage[i]


@njit(cache=True)
def stepped(c) -> bool:
    """The start of a task's step, after the physics stepped every row: :func:`outcome`, then :func:`sense`
    if every row is healthy; whether it is. The first half of the fused step where Python has a part
    before the observation (the sensor model's noise, a user's reference): then the task's ``*_observed``
    kernel is the second."""
    if not outcome(c, c.rows):
        return False
    sense(c, c.rows)
    return True


@njit(cache=True)
def _observed(c) -> int:
    """The end of a task's fused step, after its observation of every row: :func:`terms`, then
    :func:`finish` if every row is in bound. Returns 0 (done) or 2 (a row left the bound)."""
    if not terms(c, c.rows):
        return 2
    finish(c)
    return 0


@njit(cache=True)
def base_step(c, t) -> int:
    """After the physics stepped every row: :func:`outcome`, :func:`sense`, :func:`base_observe`,
    :func:`terms` and :func:`finish` in one call, stopping where Python takes over. Returns 0 (done), 1
    (a row is not healthy: only the outcome done) or 2 (a row left the observation bound: not finished)."""
    if not stepped(c):
        return 1
    base_observe(c, t, c.rows)
    return _observed(c)


@njit(cache=True)
def base_observed(c, t) -> int:
    """The second half of :func:`base_step` (after :func:`stepped` and Python's part): :func:`base_observe`
    of every row, :func:`terms` and :func:`finish`. Returns 0 (done) or 2 (a row left the bound)."""
    base_observe(c, t, c.rows)
    return _observed(c)


# ----------------------------------------------------------------------------- the whole body's task (§5)
@njit(cache=True)
def _quat_error(q: np.ndarray, i: int, q_d: np.ndarray, j: int, out: np.ndarray, r: int) -> None:
    """Row r of ``out`` = log(q[i] ⊗ q_d[j]⁻¹), the shorter way round (see :func:`quat_errors`)."""
    w1, x1, y1, z1 = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    w2, x2, y2, z2 = q_d[j, 0], q_d[j, 1], q_d[j, 2], q_d[j, 3]
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    x = -w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2
    y = -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2
    z = -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    out[r, 0], out[r, 1], out[r, 2] = k * x, k * y, k * z


@njit(cache=True)
def quat_errors(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """log(q ⊗ q_d⁻¹) (N, 3) of unit quaternions (N, 4) (w, x, y, z), the shorter way round."""
    out = np.empty((q.shape[0], 3))
    for i in range(q.shape[0]):
        _quat_error(q, i, q_d, i, out, i)
    return out


@njit(cache=True)
def to_heading_frame(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """3-vectors v (N, m, 3) turned into the heading frame of yaws (N,): R_z(ψ)ᵀ v."""
    out = np.empty_like(v)
    for i in range(v.shape[0]):
        c, s = math.cos(yaw[i]), math.sin(yaw[i])
        for j in range(v.shape[1]):
            out[i, j, 0] = c * v[i, j, 0] + s * v[i, j, 1]
            out[i, j, 1] = c * v[i, j, 1] - s * v[i, j, 0]
            out[i, j, 2] = v[i, j, 2]
    return out


@njit(cache=True)
def _ee_state(site_xpos: np.ndarray, site_xquat: np.ndarray, cvel: np.ndarray, subtree_com: np.ndarray, site: int,
              body: int, root: int, pos: np.ndarray, quat: np.ndarray, vel: np.ndarray, i: int) -> None:
    """Row i of the end-effector buffers ``pos`` (N, 3), ``quat`` (N, 4; w ≥ 0) and ``vel`` (N, 6: linear,
    angular; world frame) from MuJoCo's site pose and com-based body velocity (v_p = v_O + ω × (p − O))."""
    sign = -1.0 if site_xquat[i, site, 0] < 0 else 1.0
    for k in range(4):
        quat[i, k] = sign * site_xquat[i, site, k]
    wx, wy, wz = cvel[i, body, 0], cvel[i, body, 1], cvel[i, body, 2]
    px, py, pz = site_xpos[i, site, 0], site_xpos[i, site, 1], site_xpos[i, site, 2]
    rx, ry, rz = px - subtree_com[i, root, 0], py - subtree_com[i, root, 1], pz - subtree_com[i, root, 2]
    pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
    vel[i, 0] = cvel[i, body, 3] + (wy * rz - wz * ry)
    vel[i, 1] = cvel[i, body, 4] + (wz * rx - wx * rz)
    vel[i, 2] = cvel[i, body, 5] + (wx * ry - wy * rx)
    vel[i, 3], vel[i, 4], vel[i, 5] = wx, wy, wz


@njit(cache=True)
def _whole_body_reference(t: float, regulation_end: float, setpoint: np.ndarray, setpoint_quat: np.ndarray,
                          height: float, tracking_quat: np.ndarray, pos: np.ndarray, quat: np.ndarray,
                          vel: np.ndarray, acc: np.ndarray, r: int) -> int:
    """Row r of the buffers = the §5 reference at time t (see :func:`whole_body_references`); returns its stage."""
    for k in range(6):
        vel[r, k] = 0.0
        acc[r, k] = 0.0
    if t <= regulation_end:
        for k in range(3):
            pos[r, k] = setpoint[k]
        for k in range(4):
            quat[r, k] = setpoint_quat[k]
        return 1
    s2, s = math.sin(t / 2), math.sin(t)
    pos[r, 0], pos[r, 1], pos[r, 2] = 4 + 2 * s2, 4 + s, height
    for k in range(4):
        quat[r, k] = tracking_quat[k]
    vel[r, 0], vel[r, 1] = math.cos(t / 2), math.cos(t)
    acc[r, 0], acc[r, 1] = -s2 / 2, -s
    return 2


@njit(cache=True)
def whole_body_references(t: np.ndarray, regulation_end: float, setpoint: np.ndarray, setpoint_quat: np.ndarray,
                          height: float, tracking_quat: np.ndarray):
    """The §5 reference at times t (N,): position (N, 3), quaternion (N, 4), velocity and acceleration
    (N, 6), stage (N,): the setpoint until ``regulation_end``, then the lemniscate
    [4 + 2 sin(t/2), 4 + sin t, height]."""
    n = t.shape[0]
    pos, quat = np.empty((n, 3)), np.empty((n, 4))
    vel, acc = np.zeros((n, 6)), np.zeros((n, 6))
    stage = np.ones(n, dtype=np.int64)
    for i in range(n):
        stage[i] = _whole_body_reference(t[i], regulation_end, setpoint, setpoint_quat, height, tracking_quat, pos,
                                         quat, vel, acc, i)
    return pos, quat, vel, acc, stage


@njit(cache=True)
def measured_configurations(c, t, rows: np.ndarray) -> None:
    """The configurations the whole body's sensors report, for rows ``rows``, into their rows of the scratch
    simulations' ``s_qpos`` and ``s_qvel`` (:class:`WholeBodyTaskBuffers`), whose kinematics then give the
    measured end effector (:func:`whole_body_observe`): the true state with the measured planar base pose
    and twist (``m_planar``; with rollers the base level at its true height, turned by ψ about z, its roll
    and pitch rates zero) and arm joints and rates (``m_joints``, ``m_joint_rates``)."""
    qpos, qvel, sq, sv, planar = c.qpos, c.qvel, t.s_qpos, t.s_qvel, t.m_planar
    a, b, ideal, arm_qpos, arm_dof, m_joints, m_joint_rates = (c.base_qpos, c.base_dof, c.ideal, c.arm_qpos, c.arm_dof,
                                                               t.m_joints, t.m_joint_rates)
    for i in rows:
        for k in range(qpos.shape[1]):
            sq[i, k] = qpos[i, k]
        for k in range(qvel.shape[1]):
            sv[i, k] = qvel[i, k]
        if ideal:
            for k in range(3):
                sq[i, a + k] = planar[i, k]
                sv[i, b + k] = planar[i, 3 + k]
        else:
            sq[i, a], sq[i, a + 1] = planar[i, 0], planar[i, 1]
            half = planar[i, 2] / 2
            sq[i, a + 3], sq[i, a + 4], sq[i, a + 5], sq[i, a + 6] = math.cos(half), 0.0, 0.0, math.sin(half)
            sv[i, b], sv[i, b + 1] = planar[i, 3], planar[i, 4]  # (the z velocity stays the true one)
            sv[i, b + 3], sv[i, b + 4], sv[i, b + 5] = 0.0, 0.0, planar[i, 5]
        for k in range(arm_qpos.shape[0]):
            sq[i, arm_qpos[k]] = m_joints[i, k]
            sv[i, arm_dof[k]] = m_joint_rates[i, k]


@njit(cache=True)
def whole_body_observe(c, t, rows: np.ndarray) -> None:
    """The whole body's observation (:class:`~omni_gym.envs.whole_body_tracking_v0.
    YoubotWholeBodyTrackingEnv`) of rows ``rows`` into their rows of ``obs``, from the measured base, arm
    and end-effector state (:class:`WholeBodyTaskBuffers`' ``m_*``; the true end effector, ``ee_*``, first,
    from the physics' site and body outputs); with ``base_frame`` the errors turned into the heading frame
    too, and with ``preview_at`` ≥ 0 the pose errors against the reference ``preview`` s ahead.

    ``paper``: the §5 reference (:func:`whole_body_references`'s arguments) at ``time`` (and
    ``time + preview``) into ``ref_*``, ``stage`` (and ``ahead_*``); otherwise those hold the rows' own
    references already. The errors the reward sees (‖e_p‖, ‖e_o‖ into ``pos_err``, ``ori_err``) and the
    info's end-effector pose are those of the true state (``ee_pos``, ``ee_quat``).
    """
    planar, joints, joint_rates, wheels = t.m_planar, t.m_joints, t.m_joint_rates, t.m_wheels
    ee_pos, ee_quat, ee_vel, true_pos, true_quat = t.m_ee_pos, t.m_ee_quat, t.m_ee_vel, t.ee_pos, t.ee_quat
    ref_pos, ref_quat, ref_vel, ref_acc, stage = t.ref_pos, t.ref_quat, t.ref_vel, t.ref_acc, t.stage
    ahead_pos, ahead_quat, preview_at, time, obs = t.ahead_pos, t.ahead_quat, t.preview_at, c.time, c.obs
    pos_err, ori_err = c.pos_err, c.ori_err
    info_ee_pos, info_ee_quat, info_ref, info_stage = t.info_ee_pos, t.info_ee_quat, t.info_ref, t.info_stage
    site_xpos, site_xquat, cvel, subtree_com, site, body, root, true_vel = (t.site_xpos, t.site_xquat, t.cvel,
                                                                             t.subtree_com, t.site, t.body, t.root,
                                                                             t.ee_vel)
    s_site_xpos, s_site_xquat, s_cvel, s_subtree_com = t.s_site_xpos, t.s_site_xquat, t.s_cvel, t.s_subtree_com
    sensing, paper, base_frame, preview = t.sensing, t.paper, t.base_frame, t.preview
    regulation_end, setpoint, setpoint_quat, height, tracking_quat = (t.regulation_end, t.setpoint, t.setpoint_quat,
                                                                      t.height, t.tracking_quat)
    e = np.empty((1, 3))
    unused = np.empty((obs.shape[0], 6))  # the previewed velocity and acceleration
    for i in rows:
        _ee_state(site_xpos, site_xquat, cvel, subtree_com, site, body, root, true_pos, true_quat,
                  true_vel, i)  # the true end effector, from the physics' outputs
        if sensing:  # and the measured one, from the scratch simulations' (measured_configurations)
            _ee_state(s_site_xpos, s_site_xquat, s_cvel, s_subtree_com, site, body, root, ee_pos,
                      ee_quat, ee_vel, i)
        if paper:
            stage[i] = _whole_body_reference(time[i], regulation_end, setpoint, setpoint_quat, height,
                                             tracking_quat, ref_pos, ref_quat, ref_vel, ref_acc, i)
            if preview_at >= 0:
                _whole_body_reference(time[i] + preview, regulation_end, setpoint, setpoint_quat, height,
                                      tracking_quat, ahead_pos, ahead_quat, unused, unused, i)
        cy, sy = math.cos(planar[i, 2]), math.sin(planar[i, 2])
        vx, vy = planar[i, 3], planar[i, 4]
        o = obs
        for k in range(3):
            o[i, k] = planar[i, k]
            o[i, 8 + k] = planar[i, 3 + k]
            o[i, 23 + k] = ee_pos[i, k]
            o[i, 36 + k] = ref_pos[i, k]
            o[i, 55 + k] = ee_pos[i, k] - ref_pos[i, k]
        o[i, 16], o[i, 17], o[i, 18] = cy * vx + sy * vy, cy * vy - sy * vx, planar[i, 5]
        _quat_error(ee_quat, i, ref_quat, i, e, 0)
        for k in range(3):
            o[i, 58 + k] = e[0, k]
        for k in range(5):
            o[i, 3 + k] = joints[i, k]
            o[i, 11 + k] = joint_rates[i, k]
        for k in range(4):
            o[i, 19 + k] = wheels[i, k]
            o[i, 26 + k] = ee_quat[i, k]
            o[i, 39 + k] = ref_quat[i, k]
        for k in range(6):
            o[i, 30 + k] = ee_vel[i, k]
            o[i, 43 + k] = ref_vel[i, k]
            o[i, 49 + k] = ref_acc[i, k]
            o[i, 61 + k] = ee_vel[i, k] - ref_vel[i, k]
        if base_frame:
            _heading(o, i, 55, 67, 4, cy, sy)
        if preview_at >= 0:
            k = preview_at
            _quat_error(ee_quat, i, ahead_quat, i, e, 0)
            for j in range(3):
                o[i, k + j] = ee_pos[i, j] - ahead_pos[i, j]
                o[i, k + 3 + j] = e[0, j]
            if base_frame:
                _heading(o, i, k, k + 6, 2, cy, sy)
        # the reward's errors, of the true end effector
        if sensing:
            x, y, z = true_pos[i, 0] - ref_pos[i, 0], true_pos[i, 1] - ref_pos[i, 1], true_pos[i, 2] - ref_pos[i, 2]
            _quat_error(true_quat, i, ref_quat, i, e, 0)
        else:
            x, y, z = o[i, 55], o[i, 56], o[i, 57]
            e[0, 0], e[0, 1], e[0, 2] = o[i, 58], o[i, 59], o[i, 60]
        pos_err[i] = math.sqrt(x * x + y * y + z * z)
        ori_err[i] = math.sqrt(e[0, 0] * e[0, 0] + e[0, 1] * e[0, 1] + e[0, 2] * e[0, 2])
        for k in range(3):
            info_ee_pos[i, k] = true_pos[i, k]
            info_ref[i, k] = ref_pos[i, k]
        for k in range(4):
            info_ee_quat[i, k] = true_quat[i, k]
        info_stage[i] = stage[i]


@njit(cache=True)
def whole_body_step(c, t) -> int:
    """After the physics stepped every row: :func:`outcome`, :func:`sense`, :func:`whole_body_observe`,
    :func:`terms` and :func:`finish` in one call (see :func:`base_step`)."""
    if not stepped(c):
        return 1
    whole_body_observe(c, t, c.rows)
    return _observed(c)


@njit(cache=True)
def whole_body_observed(c, t) -> int:
    """The second half of :func:`whole_body_step` (see :func:`base_observed`)."""
    whole_body_observe(c, t, c.rows)
    return _observed(c)


@njit(cache=True)
def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of ``a`` is finite (an action's check, cheaper than ``np.isfinite(a).all()``)."""
    for x in a.flat:
        if not math.isfinite(x):
            return False
    return True


# ----------------------------------------------------------------------------- the controllers' laws
@njit(cache=True)
def _body_wrench(Q: np.ndarray, i: int, yaw: float, out: np.ndarray) -> None:
    """Row i of ``out`` = the body wrench (F_x, F_y, M_z) = (R(ψ)ᵀ (Q_x, Q_y), Q_ψ) of row i's world-frame
    generalized force on the base (its first three entries), ψ = ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    out[i, 0] = c * Q[i, 0] + s * Q[i, 1]
    out[i, 1] = -s * Q[i, 0] + c * Q[i, 1]
    out[i, 2] = Q[i, 2]


@njit(cache=True)
def vehicle_law(o: np.ndarray, pose_at: int, ref_acc_at: int, pose_err_at: int, vel_err_at: int, kp: np.ndarray,
                kd: np.ndarray, H: np.ndarray, h: np.ndarray, D: np.ndarray, qd: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vehicle's computed torque (:class:`~omni_gym.control.VehicleComputedTorque`) for N finite
    observations ``o``: ë = ẍ_d − K_D ė − K_P e (eq. 44) from the observation's entries at the given
    indices, Q = H ë + h + D q̇ (eq. 36) with the nominal H (N, 3, 3), h (N, 3), D (3,) at the observed
    velocity q̇ (N, 3), and the body wrench (R(ψ)ᵀ Q_xy, Q_ψ). Returns (Q, wrench, ë), each (N, 3)."""
    n = o.shape[0]
    Q, wrench, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            acc[i, k] = (o[i, ref_acc_at + k] - kd[k] * o[i, vel_err_at + k]) - kp[k] * o[i, pose_err_at + k]
        for k in range(3):
            Q[i, k] = ((H[i, k, 0] * acc[i, 0] + H[i, k, 1] * acc[i, 1] + H[i, k, 2] * acc[i, 2]) + h[i, k]
                       + D[k] * qd[i, k])
        _body_wrench(Q, i, o[i, pose_at + 2], wrench)
    return Q, wrench, acc


@njit(cache=True)
def normalised_actions(wrench: np.ndarray, arm: np.ndarray, ok: np.ndarray, scale: np.ndarray, wheel_torque: bool,
                       jb_pinv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A controller's SI body wrenches (N, 3) and arm torques (N, n_arm) → normalised actions (N, n_act)
    of the env's action mode: the wrench itself, or the wheel torques J_b⁺ F (eq. 34) with
    ``wheel_torque``; each entry over its ``scale``, clipped to [−1, 1]. Returns the actions, whether a
    row saturated (an entry beyond ±1 before the clip), and which rows act: ``ok`` (finite observation)
    and every entry finite; the others act zero."""
    n, n_arm = wrench.shape[0], arm.shape[1]
    base = 4 if wheel_torque else 3
    a = np.zeros((n, base + n_arm))
    saturated = np.zeros(n, dtype=np.bool_)
    acting = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if wheel_torque:
            for k in range(4):
                a[i, k] = (wrench[i, 0] * jb_pinv[k, 0] + wrench[i, 1] * jb_pinv[k, 1]
                           + wrench[i, 2] * jb_pinv[k, 2]) / scale[k]
        else:
            for k in range(3):
                a[i, k] = wrench[i, k] / scale[k]
        for j in range(n_arm):
            a[i, base + j] = arm[i, j] / scale[base + j]
        big, finite, nan = 0.0, True, False
        for k in range(base + n_arm):
            finite &= math.isfinite(a[i, k])
            nan |= math.isnan(a[i, k])
            big = max(big, abs(a[i, k]))
        saturated[i] = big > 1.0 and not nan  # (as NumPy's max, which a NaN makes NaN)
        acting[i] = ok[i] and finite
        for k in range(base + n_arm):
            a[i, k] = min(max(a[i, k], -1.0), 1.0) if acting[i] else 0.0
    return a, saturated, acting


@njit(cache=True)
def site_bias_accelerations(cdof_dot: np.ndarray, qdot: np.ndarray, dofs: np.ndarray, cvel: np.ndarray,
                            pos: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """J̇q̇ (N, 6: linear, angular) of a site at positions ``pos`` (N, 3): the spatial acceleration at
    q̈ = 0, Σ_j cdof_dot_j q̇_j over ``dofs`` (MuJoCo's com-based (N, nv, 6) ``cdof_dot``: angular, then
    linear at the subtree centre of mass ``origin`` (N, 3)), shifted to the site with the body's
    velocity ``cvel`` (N, 6) there: a_p = a_O + α × r + ω × v_p, v_p = v_O + ω × r, r = p − O."""
    n = qdot.shape[0]
    out = np.empty((n, 6))
    acc = np.empty(6)
    for i in range(n):
        for k in range(6):
            acc[k] = 0.0
        for j in dofs:
            for k in range(6):
                acc[k] += cdof_dot[i, j, k] * qdot[i, j]
        r0, r1, r2 = pos[i, 0] - origin[i, 0], pos[i, 1] - origin[i, 1], pos[i, 2] - origin[i, 2]
        w0, w1, w2 = cvel[i, 0], cvel[i, 1], cvel[i, 2]
        v0 = cvel[i, 3] + (w1 * r2 - w2 * r1)
        v1 = cvel[i, 4] + (w2 * r0 - w0 * r2)
        v2 = cvel[i, 5] + (w0 * r1 - w1 * r0)
        out[i, 0] = (acc[3] + (acc[1] * r2 - acc[2] * r1)) + (w1 * v2 - w2 * v1)
        out[i, 1] = (acc[4] + (acc[2] * r0 - acc[0] * r2)) + (w2 * v0 - w0 * v2)
        out[i, 2] = (acc[5] + (acc[0] * r1 - acc[1] * r0)) + (w0 * v1 - w1 * v0)
        out[i, 3], out[i, 4], out[i, 5] = acc[0], acc[1], acc[2]
    return out


@njit(cache=True)
def whole_body_task(o: np.ndarray, q_at: int, qd_at: int, ref_pos_at: int, ref_quat_at: int, ref_vel_at: int,
                    ref_acc_at: int, preview_at: int, ee_pos: np.ndarray, ee_quat: np.ndarray, J: np.ndarray,
                    kp: np.ndarray, kd: np.ndarray, max_position_error: float, max_orientation_error: float,
                    lo: np.ndarray, hi: np.ndarray, margin: float, posture: np.ndarray, kp_posture: float,
                    kd_posture: float, kp_limit: float, h: np.ndarray, D: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The task side of the whole body's computed torque (:class:`~omni_gym.control.WholeBodyComputedTorque`)
    for N finite observations ``o``: the clamped task error e (N, 6; with ``preview_at`` ≥ 0, the preview
    error at a setpoint), ë_ref = ẍ_d − K_v ė − K_p e (eq. 44, ė = J q̇ − ẋ_d), the joint-limit-weighted
    Jacobian J·W (N, 6, 8), the bias h + D q̇ (N, 8) and the null-space acceleration acc_0 (N, 8: base
    damping, arm posture and limit repulsion). Returns (e, ë_ref, J·W, h + D q̇, acc_0)."""
    n, n_arm = o.shape[0], lo.shape[0]
    nv = 3 + n_arm
    e, acc_ref = np.empty((n, 6)), np.empty((n, 6))
    Jw, bias, acc0 = np.empty((n, 6, nv)), np.empty((n, nv)), np.empty((n, nv))
    err = np.empty((1, 3))
    for i in range(n):
        still = True
        for k in range(3):
            still &= o[i, ref_vel_at + k] == 0.0 and o[i, ref_vel_at + 3 + k] == 0.0
            still &= o[i, ref_acc_at + k] == 0.0 and o[i, ref_acc_at + 3 + k] == 0.0
        if preview_at >= 0 and still:  # a setpoint: aim at the reference h s ahead (anticipation)
            for k in range(6):
                e[i, k] = o[i, preview_at + k]
        else:
            for k in range(3):
                e[i, k] = ee_pos[i, k] - o[i, ref_pos_at + k]
            _quat_error(ee_quat, i, o[:, ref_quat_at: ref_quat_at + 4], i, err, 0)
            for k in range(3):
                e[i, 3 + k] = err[0, k]
        for start, limit in ((0, max_position_error), (3, max_orientation_error)):
            norm = math.sqrt(e[i, start] * e[i, start] + e[i, start + 1] * e[i, start + 1]
                             + e[i, start + 2] * e[i, start + 2])
            if norm > limit:
                f = limit / norm
                for k in range(3):
                    e[i, start + k] *= f
        for r in range(6):
            de = 0.0
            for j in range(nv):
                de += J[i, r, j] * o[i, qd_at + j]
            de -= o[i, ref_vel_at + r]
            acc_ref[i, r] = (o[i, ref_acc_at + r] - kd[r] * de) - kp[r] * e[i, r]
        for j in range(nv):
            w = 1.0
            if j >= 3:
                qa = o[i, q_at + j]
                closeness = min(max((margin - min(qa - lo[j - 3], hi[j - 3] - qa)) / margin, 0.0), 1.0)
                w = 1.0 - closeness
                acc0[i, j] = w * (kp_posture * (posture[j - 3] - qa)) - kd_posture * o[i, qd_at + j]
                acc0[i, j] += kp_limit * (max(lo[j - 3] + margin - qa, 0.0) - max(qa - hi[j - 3] + margin, 0.0))
            else:
                acc0[i, j] = -kd_posture * o[i, qd_at + j]
            for r in range(6):
                Jw[i, r, j] = J[i, r, j] * w
            bias[i, j] = h[i, j] + D[j] * o[i, qd_at + j]
    return e, acc_ref, Jw, bias, acc0


@njit(cache=True)
def whole_body_torques(H: np.ndarray, Hinv: np.ndarray, Jw: np.ndarray, Lam: np.ndarray, acc_ref: np.ndarray,
                       Jdot_qdot: np.ndarray, bias: np.ndarray, acc0: np.ndarray, yaw: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """τ = (J·W)ᵀ Λ (ë_ref + μ) + (I − (J·W)ᵀ J̄ᵀ)(H acc_0 + h + D q̇), μ = J·W H⁻¹ (h + D q̇) − J̇q̇
    (eqs. 42–43), J̄ = H⁻¹ (J·W)ᵀ Λ, from :func:`whole_body_task`'s outputs and H, H⁻¹, Λ (N, ·, ·); and
    the body wrench of τ's base part (R(ψ)ᵀ (Q_x, Q_y), Q_ψ). Returns (τ (N, 8), wrench (N, 3))."""
    n, nv = bias.shape
    tau, wrench = np.empty((n, nv)), np.empty((n, 3))
    JH = np.empty((6, nv))
    Jbar = np.empty((nv, 6))
    HJt = np.empty(6)
    g = np.empty(6)
    t0 = np.empty(nv)
    for i in range(n):
        for r in range(6):  # J·W H⁻¹
            for j in range(nv):
                s = 0.0
                for k in range(nv):
                    s += Jw[i, r, k] * Hinv[i, k, j]
                JH[r, j] = s
        for r in range(6):  # ë_ref + μ
            s = 0.0
            for j in range(nv):
                s += JH[r, j] * bias[i, j]
            g[r] = acc_ref[i, r] + (s - Jdot_qdot[i, r])
        for j in range(nv):  # J̄ = H⁻¹ (J·W)ᵀ Λ
            for r in range(6):
                s = 0.0
                for k in range(nv):
                    s += Hinv[i, j, k] * Jw[i, r, k]
                HJt[r] = s
            for c in range(6):
                s = 0.0
                for r in range(6):
                    s += HJt[r] * Lam[i, r, c]
                Jbar[j, c] = s
        for j in range(nv):  # the null-space torque's argument, H acc_0 + h + D q̇
            s = 0.0
            for k in range(nv):
                s += H[i, j, k] * acc0[i, k]
            t0[j] = s + bias[i, j]
        for j in range(nv):
            task = 0.0
            for r in range(6):
                lg = 0.0
                for c in range(6):
                    lg += Lam[i, r, c] * g[c]
                task += Jw[i, r, j] * lg
            null = t0[j]
            for k in range(nv):
                p = 0.0
                for r in range(6):
                    p += Jw[i, r, j] * Jbar[k, r]
                null -= p * t0[k]
            tau[i, j] = task + null
        _body_wrench(tau, i, yaw[i], wrench)
    return tau, wrench
