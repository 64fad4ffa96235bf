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

from omni_gym import kernels
from omni_gym._checks import check_number, check_vector

__all__ = ["MAX_TARGET_DISTANCE", "BaseTrackingTask", "WholeBodyTask", "pose_errors", "quat_errors", "to_heading_frame"]


MAX_TARGET_DISTANCE = 1000.0
"""Largest |entry| of a whole-body setpoint and of the tracking height (m)."""


def pose_errors(planar: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Planar pose errors (N, 3) of states (N, ≥ 3) = (x, y, ψ, ...) against references (N, ≥ 3):
    (x − x_d, y − y_d, ψ − ψ_d), the yaw error wrapped to [−π, π]."""
    return kernels.pose_errors(planar, ref)


def quat_errors(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """Orientation errors as rotation vectors in the world frame: log(q ⊗ q_d⁻¹) (rad), of pairs (N, 4),
    (N, 4) → (N, 3).

    Its norm is the angle between the two orientations (≤ π, sign of q irrelevant). This replaces the
    paper's e = x − x_d on quaternion components (eq. 40), which is not an orientation error: it
    depends on the quaternion's sign and its components are not angles. (MuJoCo's ``mju_subQuat`` is
    the same logarithm for one pair, in q_d's frame; this one is batched and in the world frame.)
    """
    return kernels.quat_errors(np.asarray(q, dtype=float), np.asarray(q_d, dtype=float))


def to_heading_frame(v: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """World-frame 3-vectors ``v`` (..., 3) in the base's heading frame: R_z(yaw)ᵀ v.

    x and y turn by −yaw, z is kept; ``yaw`` broadcasts against ``v[..., 0]``.
    """
    v = np.asarray(v, dtype=float)
    yaw = np.broadcast_to(np.asarray(yaw, dtype=float), v.shape[:-1])
    rows = kernels.to_heading_frame(np.ascontiguousarray(v).reshape(-1, 1, 3), np.ascontiguousarray(yaw).reshape(-1))
    return rows.reshape(v.shape)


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
        return kernels.base_references(np.asarray(t, dtype=float), stage, np.asarray(position, dtype=float),
                                       self.tracking_end, self.origin_tolerance)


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
        return kernels.whole_body_references(np.asarray(t, dtype=float), self.regulation_end, self.setpoint,
                                             self.setpoint_quat, self.tracking_height, self.tracking_quat)

