"""The paper's tasks: references, tracking errors and reward terms, separate from the physics.

- :class:`BaseTrackingTask`: the vehicle experiment of §6 (three stages: lemniscate, regulation to the
  origin, circle).
- :class:`WholeBodyTask`: the mobile-manipulator simulation of §5 (end-effector setpoint, then a
  lemniscate at constant height and orientation).

A task turns the times of N robots (and, for the stage switch of §6, their positions) into references;
:func:`pose_errors` and :func:`quat_errors` turn states into errors. Every function works on N rows at
once (one robot is a batch of one). Quaternions are (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from omni_gym._checks import check_number, check_vector

__all__ = ["MAX_TARGET_DISTANCE", "BaseTrackingTask", "WholeBodyTask", "pose_errors", "quat_errors", "to_heading_frame"]


MAX_TARGET_DISTANCE = 1000.0
"""Largest |entry| of a whole-body setpoint and of the tracking height (m)."""


def pose_errors(planar: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Planar pose errors (N, 3) of states (N, ≥ 3) = (x, y, ψ, ...) against references (N, ≥ 3):
    (x − x_d, y − y_d, ψ − ψ_d), the yaw error wrapped to [−π, π]."""
    e = planar[:, :3] - ref[:, :3]
    two_pi = 2 * np.pi
    e[:, 2] = e[:, 2] - two_pi * np.round(e[:, 2] / two_pi)  # math.remainder: ties to even, as np.round
    return e


def quat_errors(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """Orientation errors as rotation vectors in the world frame: log(q ⊗ q_d⁻¹) (rad), of pairs (N, 4),
    (N, 4) → (N, 3).

    Its norm is the angle between the two orientations (≤ π, sign of q irrelevant). This replaces the
    paper's e = x − x_d on quaternion components (eq. 40), which is not an orientation error: it
    depends on the quaternion's sign and its components are not angles. (MuJoCo's ``mju_subQuat`` is
    the same logarithm for one pair, in q_d's frame; this one is batched and in the world frame.)
    """
    w1, x1, y1, z1 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    w2, x2, y2, z2 = q_d[:, 0], q_d[:, 1], q_d[:, 2], q_d[:, 3]
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    v = np.empty((q.shape[0], 3))
    v[:, 0] = -w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2
    v[:, 1] = -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2
    v[:, 2] = -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2
    negative = w < 0.0
    if negative.any():
        sign = np.where(negative, -1.0, 1.0)
        w, v = w * sign, v * sign[:, None]
    s = np.sqrt((v * v).sum(axis=1))
    small = s < 1e-12
    k = np.where(small, 2.0, 2.0 * np.arctan2(s, w) / np.where(small, 1.0, s))
    return v * k[:, None]


def to_heading_frame(v: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """World-frame 3-vectors ``v`` (..., 3) in the base's heading frame: R_z(yaw)ᵀ v.

    x and y turn by −yaw, z is kept; ``yaw`` broadcasts against ``v[..., 0]``.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty(np.shape(v))
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = c * v[..., 1] - s * v[..., 0]
    out[..., 2] = v[..., 2]
    return out


# ----------------------------------------------------------------------------- vehicle task (§6)
class BaseTrackingTask:
    """The vehicle experiment of §6, three stages.

    1. t < ``tracking_end`` (25 s): x_d = [2 sin(t/2), sin t, 0], ẋ_d = [cos(t/2), cos t, 0],
       ẍ_d = [−sin(t/2)/2, −sin t, 0].
    2. Regulation to x_d = [0, 0, 0] until the base is back at the origin (within
       ``origin_tolerance`` m).
    3. The circle x_d = [cos t, sin t, 0] (t the episode time, as in the paper: the reference jumps
       1 m when this stage starts).
    """

    def __init__(self, tracking_end: float = 25.0, origin_tolerance: float = 0.005) -> None:
        self.tracking_end = check_number("tracking_end", tracking_end, low=0.0, unit="s")
        self.origin_tolerance = check_number("origin_tolerance", origin_tolerance, low=0.0, low_open=True, unit="m")

    def references(self, t: np.ndarray, stage: np.ndarray, position: np.ndarray) -> np.ndarray:
        """The reference of N robots at times ``t`` (N,), each in its own ``stage`` (N,) int (1 at an
        episode's start), which the switches update in place: 1 → 2 at ``tracking_end``, 2 → 3 once the
        base ``position`` (N, 2) is within ``origin_tolerance`` of the origin.

        Returns (N, 9): position, velocity and acceleration of the reference pose (x, y, ψ).
        """
        stage[(stage == 1) & (t >= self.tracking_end)] = 2
        two = stage == 2
        if two.any():
            stage[two & (np.hypot(position[:, 0], position[:, 1]) < self.origin_tolerance)] = 3
        out = np.zeros((t.shape[0], 9))  # stage 2 (back to the origin): all zeros
        for value, curve in ((1, self._lemniscate_into), (3, self._circle_into)):
            rows = stage == value
            if rows.all():  # one stage for every robot (the usual case): no selection
                curve(out, t, slice(None))
                break
            if rows.any():
                curve(out, t, rows)
        return out

    @staticmethod
    def _lemniscate_into(out: np.ndarray, t: np.ndarray, rows: slice | np.ndarray) -> None:
        """Stage 1's reference at times ``t[rows]`` into ``out[rows]`` (columns as :meth:`references`)."""
        t = t[rows]
        s2, s = np.sin(t / 2), np.sin(t)
        out[rows, 0], out[rows, 1], out[rows, 3], out[rows, 4] = 2 * s2, s, np.cos(t / 2), np.cos(t)
        out[rows, 6], out[rows, 7] = -s2 / 2, -s

    @staticmethod
    def _circle_into(out: np.ndarray, t: np.ndarray, rows: slice | np.ndarray) -> None:
        """Stage 3's reference at times ``t[rows]`` into ``out[rows]``."""
        t = t[rows]
        c, s = np.cos(t), np.sin(t)
        out[rows, 0], out[rows, 1], out[rows, 3], out[rows, 4], out[rows, 6], out[rows, 7] = c, s, -s, c, -c, -s


class WholeBodyTask:
    """The simulation of §5.

    1. t ≤ ``regulation_end`` (15 s): setpoint p = [5, 3, 0.4] m, θ = [0.7065, 0, 0.7065, 0]
       (normalised: 90° about y, the tool pointing forward).
    2. Then the lemniscate p = [4 + 2 sin(t/2), 4 + sin t, 0.4] with θ = [1, 0, 0, 0].

    Every parameter must be finite; the setpoint's entries and the tracking height must lie within
    ±``MAX_TARGET_DISTANCE`` (1000 m), which keeps the reference and the errors in the observation far
    inside its bound. The quaternions are normalised (not all zero).
    """

    def __init__(
        self,
        setpoint: tuple[float, float, float] = (5.0, 3.0, 0.4),
        setpoint_quat: tuple[float, float, float, float] = (0.7065, 0.0, 0.7065, 0.0),
        regulation_end: float = 15.0,
        tracking_height: float = 0.4,
        tracking_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        self.setpoint = check_vector("setpoint", setpoint, 3, bound=MAX_TARGET_DISTANCE, unit="m")
        self.setpoint_quat = self._unit("setpoint_quat", setpoint_quat)
        self.regulation_end = check_number("regulation_end", regulation_end, unit="s")
        self.tracking_height = check_number("tracking_height", tracking_height, low=-MAX_TARGET_DISTANCE,
                                            high=MAX_TARGET_DISTANCE, unit="m")
        self.tracking_quat = self._unit("tracking_quat", tracking_quat)

    @staticmethod
    def _unit(name: str, q: Sequence[float]) -> np.ndarray:
        """The unit quaternion along ``q`` (4 finite entries, not all zero), or ValueError naming ``name``."""
        try:
            a = check_vector(name, q, 4)
        except ValueError:
            raise ValueError(f"{name} must be a quaternion: 4 finite numbers, not all zero; got {q!r}") from None
        scale = np.abs(a).max()
        if not scale > 0:
            raise ValueError(f"{name} must be a quaternion: 4 finite numbers, not all zero; got {q!r}")
        a = a / scale  # no overflow in the norm of huge entries
        return a / np.linalg.norm(a)

    def references(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The end-effector reference at times ``t`` (N,): the setpoint until ``regulation_end``, then the
        lemniscate. Returns position (N, 3), quat (N, 4), velocity and acceleration (N, 6; linear then
        angular, world frame) and stage (N,)."""
        n = t.shape[0]
        regulating = t <= self.regulation_end
        pos, quat = np.broadcast_to(self.setpoint, (n, 3)).copy(), np.broadcast_to(self.setpoint_quat, (n, 4)).copy()
        vel, acc, stage = np.zeros((n, 6)), np.zeros((n, 6)), np.ones(n, dtype=int)
        if regulating.all():  # one stage for every robot (the usual case): nothing to fill in
            return pos, quat, vel, acc, stage
        rows = slice(None) if not regulating.any() else ~regulating
        tt = t[rows]
        s2, s = np.sin(tt / 2), np.sin(tt)
        pos[rows, 0], pos[rows, 1], pos[rows, 2] = 4 + 2 * s2, 4 + s, self.tracking_height
        quat[rows] = self.tracking_quat
        vel[rows, 0], vel[rows, 1] = np.cos(tt / 2), np.cos(tt)
        acc[rows, 0], acc[rows, 1] = -s2 / 2, -s
        stage[rows] = 2
        return pos, quat, vel, acc, stage
