"""The compiled hot path of an env step: numba kernels over N rows (one robot is a row of one).

Each kernel is the only implementation of what it computes; the env core (:mod:`omni_gym.envs.core`),
the plant and the tasks call them. They loop over rows with scalar arithmetic, so that a step costs a
few kernel calls instead of a hundred small NumPy operations (at N = 1 those dominated the step). Compiled
on first use and cached on disk (numba's ``cache=True``): the first process pays the compile once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["action_path", "base_observation", "base_references", "body_twists", "ee_states", "motor_envelope",
           "planar_states", "pose_errors", "quat_errors", "reward_terms", "step_outcome", "to_heading_frame",
           "whole_body_observation", "whole_body_references", "within"]

_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _remainder(x: float, y: float) -> float:
    """x − y·round(x / y), ties to even (Python's math.remainder, NumPy's np.round)."""
    return x - y * np.round(x / y)


@njit(cache=True)
def planar_states(qpos: np.ndarray, qvel: np.ndarray, a: int, b: int, ideal: bool) -> np.ndarray:
    """(x, y, ψ, ẋ, ẏ, ψ̇) of the base (N, 6), world frame, ψ in [−π, π], from qpos (N, nq), qvel (N, nv):
    planar joints at qpos[a:a+3] (ideal plant) or the free joint at qpos[a:a+7], qvel[b:b+6] (rollers)."""
    n = qpos.shape[0]
    out = np.empty((n, 6))
    for i in range(n):
        if ideal:
            yaw = qpos[i, a + 2]
            if abs(yaw) > math.pi:
                yaw = _remainder(yaw, _TWO_PI)
            out[i, 0], out[i, 1], out[i, 2] = qpos[i, a], qpos[i, a + 1], yaw
            out[i, 3], out[i, 4], out[i, 5] = qvel[i, b], qvel[i, b + 1], qvel[i, b + 2]
        else:
            qw, qx, qy, qz = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
            wx, wy, wz = qvel[i, b + 3], qvel[i, b + 4], qvel[i, b + 5]
            out[i, 0], out[i, 1] = qpos[i, a], qpos[i, a + 1]
            out[i, 2] = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            out[i, 3], out[i, 4] = qvel[i, b], qvel[i, b + 1]
            # free joint: angular velocity in the body frame; world z component = third row of R
            out[i, 5] = 2 * (qx * qz - qw * qy) * wx + 2 * (qy * qz + qw * qx) * wy + (1 - 2 * (qx * qx + qy * qy)) * wz
    return out


@njit(cache=True)
def body_twists(planar: np.ndarray) -> np.ndarray:
    """(vx, vy, ωz) in the base's heading frame (N, 3) of planar states (N, 6)."""
    n = planar.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        c, s = math.cos(planar[i, 2]), math.sin(planar[i, 2])
        vx, vy = planar[i, 3], planar[i, 4]
        out[i, 0] = c * vx + s * vy
        out[i, 1] = c * vy - s * vx
        out[i, 2] = planar[i, 5]
    return out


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
def action_path(action: np.ndarray, scale: np.ndarray, wrench: bool, jb_pinv: np.ndarray, speeds: np.ndarray,
                limit: float, inv_no_load: float, strength: np.ndarray, arm_strength: np.ndarray,
                arm_limits: np.ndarray, ideal: bool, damping: np.ndarray, coulomb: np.ndarray, smoothing: float,
                jb: np.ndarray, ctrl: np.ndarray, wheel_act: np.ndarray, wrench_act: np.ndarray,
                arm_act: np.ndarray, rows: np.ndarray):
    """Normalised actions (N, n) → the controls of rows ``rows`` (the module docstring of the env core):
    clip to [−1, 1], scale, J_b⁺ (eq. 34) in wrench mode with the uniform scaling into the motor envelope,
    motor strength, the envelope per wheel; on the ideal plant the wrench J_b (τ − D ω − C tanh(ω/0.01)).

    Returns (wheel torques (N, 4), arm torques (N, n_arm), clipped (N,), torque scale (N,), the clipped
    action (N, n)); rows not in ``rows`` are left zero (and their controls untouched).
    """
    n, n_act = action.shape
    n_arm = arm_limits.shape[0]
    first_arm = 3 if wrench else 4
    tau_out = np.zeros((n, 4))
    arm_out = np.zeros((n, n_arm))
    clipped = np.zeros(n, dtype=np.bool_)
    torque_scale = np.ones(n)
    a_out = np.zeros((n, n_act))
    tau = np.empty(4)
    for i in rows:
        cut = False
        for k in range(n_act):
            v = action[i, k]
            c = min(max(v, -1.0), 1.0)
            cut |= c != v
            a_out[i, k] = c
        lo = np.empty(4)
        hi = np.empty(4)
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
            drive = np.empty(4)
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
    return tau_out, arm_out, clipped, torque_scale, a_out


@njit(cache=True)
def base_references(t: np.ndarray, stage: np.ndarray, position: np.ndarray, tracking_end: float,
                    tolerance: float) -> np.ndarray:
    """The §6 reference (N, 9: pose, velocity, acceleration) at times t (N,) in each row's ``stage``,
    which the switches update in place (1 → 2 at ``tracking_end``; 2 → 3 within ``tolerance`` of the
    origin): the lemniscate [2 sin(t/2), sin t, 0], the origin, the circle [cos t, sin t, 0]."""
    n = t.shape[0]
    out = np.zeros((n, 9))
    for i in range(n):
        if stage[i] == 1 and t[i] >= tracking_end:
            stage[i] = 2
        if stage[i] == 2 and math.hypot(position[i, 0], position[i, 1]) < tolerance:
            stage[i] = 3
        ti = t[i]
        if stage[i] == 1:
            s2, s = math.sin(ti / 2), math.sin(ti)
            out[i, 0], out[i, 1], out[i, 3], out[i, 4] = 2 * s2, s, math.cos(ti / 2), math.cos(ti)
            out[i, 6], out[i, 7] = -s2 / 2, -s
        elif stage[i] == 3:
            c, s = math.cos(ti), math.sin(ti)
            out[i, 0], out[i, 1], out[i, 3], out[i, 4], out[i, 6], out[i, 7] = c, s, -s, c, -c, -s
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
def quat_errors(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """log(q ⊗ q_d⁻¹) (N, 3) of unit quaternions (N, 4) (w, x, y, z), the shorter way round."""
    n = q.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        w1, x1, y1, z1 = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        w2, x2, y2, z2 = q_d[i, 0], q_d[i, 1], q_d[i, 2], q_d[i, 3]
        w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
        x = -w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2
        y = -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2
        z = -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        s = math.sqrt(x * x + y * y + z * z)
        k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
        out[i, 0], out[i, 1], out[i, 2] = k * x, k * y, k * z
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
def ee_states(rows: np.ndarray, site_xpos: np.ndarray, site_xquat: np.ndarray, cvel: np.ndarray,
              subtree_com: np.ndarray, site: int, body: int, root: int):
    """End-effector position (N, 3), quaternion (w ≥ 0) and velocity (N, 6: linear, angular; world frame)
    of simulations ``rows`` from MuJoCo's site pose and com-based body velocity (v_p = v_O + ω × (p − O))."""
    n = rows.shape[0]
    pos, quat, vel = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 6))
    for r in range(n):
        i = rows[r]
        sign = -1.0 if site_xquat[i, site, 0] < 0 else 1.0
        for k in range(4):
            quat[r, k] = sign * site_xquat[i, site, k]
        wx, wy, wz = cvel[i, body, 0], cvel[i, body, 1], cvel[i, body, 2]
        px, py, pz = site_xpos[i, site, 0], site_xpos[i, site, 1], site_xpos[i, site, 2]
        rx, ry, rz = px - subtree_com[i, root, 0], py - subtree_com[i, root, 1], pz - subtree_com[i, root, 2]
        pos[r, 0], pos[r, 1], pos[r, 2] = px, py, pz
        vel[r, 0] = cvel[i, body, 3] + (wy * rz - wz * ry)
        vel[r, 1] = cvel[i, body, 4] + (wz * rx - wx * rz)
        vel[r, 2] = cvel[i, body, 5] + (wx * ry - wy * rx)
        vel[r, 3], vel[r, 4], vel[r, 5] = wx, wy, wz
    return pos, quat, vel


@njit(cache=True)
def base_observation(planar: np.ndarray, twist: np.ndarray, wheel_rates: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The vehicle's observation (N, 28) (:class:`~omni_gym.envs.base_tracking_v0.YoubotBaseTrackingEnv`):
    planar state (6), body twist (3), wheel speeds (4), reference (9), pose error (3, yaw wrapped) and
    velocity error (3)."""
    n = planar.shape[0]
    o = np.empty((n, 28))
    for i in range(n):
        for k in range(6):
            o[i, k] = planar[i, k]
        for k in range(3):
            o[i, 6 + k] = twist[i, k]
        for k in range(4):
            o[i, 9 + k] = wheel_rates[i, k]
        for k in range(9):
            o[i, 13 + k] = ref[i, k]
        o[i, 22] = planar[i, 0] - ref[i, 0]
        o[i, 23] = planar[i, 1] - ref[i, 1]
        o[i, 24] = _remainder(planar[i, 2] - ref[i, 2], _TWO_PI)
        for k in range(3):
            o[i, 25 + k] = planar[i, 3 + k] - ref[i, 3 + k]
    return o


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
        ti = t[i]
        if ti <= regulation_end:
            for k in range(3):
                pos[i, k] = setpoint[k]
            for k in range(4):
                quat[i, k] = setpoint_quat[k]
        else:
            s2, s = math.sin(ti / 2), math.sin(ti)
            pos[i, 0], pos[i, 1], pos[i, 2] = 4 + 2 * s2, 4 + s, height
            for k in range(4):
                quat[i, k] = tracking_quat[k]
            vel[i, 0], vel[i, 1] = math.cos(ti / 2), math.cos(ti)
            acc[i, 0], acc[i, 1] = -s2 / 2, -s
            stage[i] = 2
    return pos, quat, vel, acc, stage


@njit(cache=True)
def _heading(o: np.ndarray, i: int, src: int, dst: int, count: int, c: float, s: float) -> None:
    for j in range(count):
        x, y = o[i, src + 3 * j], o[i, src + 3 * j + 1]
        o[i, dst + 3 * j] = c * x + s * y
        o[i, dst + 3 * j + 1] = c * y - s * x
        o[i, dst + 3 * j + 2] = o[i, src + 3 * j + 2]


@njit(cache=True)
def whole_body_observation(n_obs: int, planar: np.ndarray, joints: np.ndarray, joint_rates: np.ndarray,
                           twist: np.ndarray, wheel_rates: np.ndarray, ee_pos: np.ndarray, ee_quat: np.ndarray,
                           ee_vel: np.ndarray, ref_pos: np.ndarray, ref_quat: np.ndarray, ref_vel: np.ndarray,
                           ref_acc: np.ndarray, e_ori: np.ndarray, base_frame: bool, preview_at: int,
                           ahead_pos: np.ndarray, ahead_ori: np.ndarray) -> np.ndarray:
    """The whole body's observation (N, n_obs) (:class:`~omni_gym.envs.whole_body_tracking_v0.
    YoubotWholeBodyTrackingEnv`): with ``base_frame`` the errors turned into the heading frame too, and
    with ``preview_at`` ≥ 0 the pose errors against the previewed reference there (``ahead_pos`` the
    previewed position, ``ahead_ori`` the orientation error against it)."""
    n = planar.shape[0]
    o = np.empty((n, n_obs))
    for i in range(n):
        for k in range(3):
            o[i, k] = planar[i, k]
            o[i, 8 + k] = planar[i, 3 + k]
            o[i, 16 + k] = twist[i, k]
            o[i, 23 + k] = ee_pos[i, k]
            o[i, 36 + k] = ref_pos[i, k]
            o[i, 55 + k] = ee_pos[i, k] - ref_pos[i, k]
            o[i, 58 + k] = e_ori[i, k]
        for k in range(5):
            o[i, 3 + k] = joints[i, k]
            o[i, 11 + k] = joint_rates[i, k]
        for k in range(4):
            o[i, 19 + k] = wheel_rates[i, k]
            o[i, 26 + k] = ee_quat[i, k]
            o[i, 39 + k] = ref_quat[i, k]
        for k in range(6):
            o[i, 30 + k] = ee_vel[i, k]
            o[i, 43 + k] = ref_vel[i, k]
            o[i, 49 + k] = ref_acc[i, k]
            o[i, 61 + k] = ee_vel[i, k] - ref_vel[i, k]
        c, s = math.cos(planar[i, 2]), math.sin(planar[i, 2])
        if base_frame:
            _heading(o, i, 55, 67, 4, c, s)
        if preview_at >= 0:
            k = preview_at
            for j in range(3):
                o[i, k + j] = ee_pos[i, j] - ahead_pos[i, j]
                o[i, k + 3 + j] = ahead_ori[i, j]
            if base_frame:
                _heading(o, i, k, k + 6, 2, c, s)
    return o


@njit(cache=True)
def reward_terms(pos_err: np.ndarray, ori_err: np.ndarray, action: np.ndarray, time: np.ndarray, w_pos: float,
                 w_ori: float, w_effort: float, start: float, tau: np.ndarray, arm: np.ndarray, jb: np.ndarray):
    """The reward terms of N rows: −w_pos·e_p and −w_ori·e_o (from ``start`` s on), −w_effort·mean(a²);
    their sum; and the generalized force applied (N, 3 + n_arm): J_b τ and the arm torques."""
    n, n_act = action.shape
    n_arm = arm.shape[1]
    r_pos, r_ori, r_eff, reward = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    force = np.empty((n, 3 + n_arm))
    k_eff = -w_effort / n_act
    for i in range(n):
        gate = 1.0 if (start <= 0.0 or time[i] >= start) else 0.0
        r_pos[i] = (-w_pos * gate) * pos_err[i]
        r_ori[i] = (-w_ori * gate) * ori_err[i]
        s = 0.0
        for k in range(n_act):
            s += action[i, k] * action[i, k]
        r_eff[i] = s * k_eff
        reward[i] = (r_pos[i] + r_ori[i]) + r_eff[i]
        for j in range(3):
            force[i, j] = tau[i, 0] * jb[j, 0] + tau[i, 1] * jb[j, 1] + tau[i, 2] * jb[j, 2] + tau[i, 3] * jb[j, 3]
        for j in range(n_arm):
            force[i, 3 + j] = arm[i, j]
    return r_pos, r_ori, r_eff, reward, force


@njit(cache=True)
def step_outcome(bad_before: np.ndarray, bad_after: np.ndarray, t_end: np.ndarray, t: np.ndarray, tolerance: float,
                 elapsed: np.ndarray, duration: float, steps: np.ndarray, max_steps: int):
    """Per row, after the physics step: healthy (no bad-state warning counted and the time advanced as
    asked; MuJoCo resets a diverged simulation) and truncated (the episode's time, or ``max_steps`` > 0
    steps, is up)."""
    n = t.shape[0]
    healthy, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    for i in range(n):
        healthy[i] = bad_after[i] == bad_before[i] and abs(t[i] - t_end[i]) < tolerance
        truncated[i] = elapsed[i] >= duration - 1e-9 or (max_steps > 0 and steps[i] >= max_steps)
    return healthy, truncated


@njit(cache=True)
def within(obs: np.ndarray, bound: float) -> np.ndarray:
    """Rows (N,) whose entries all lie in [−bound, bound] (NaN does not)."""
    n = obs.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        ok = True
        for k in range(obs.shape[1]):
            if not abs(obs[i, k]) <= bound:
                ok = False
                break
        out[i] = ok
    return out
