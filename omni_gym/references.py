"""References of the two tracking tasks: the paper's, built-in random families, and your own.

Both envs take ``reference=``: the name of a built-in family (:func:`reference_families`) or an object
with a method ``at(t)``, ``t`` a 1-D array of times (s, from the episode's start), returning

- vehicle: an array (len(t), 9): the planar pose (x, y, ψ), its velocity and its acceleration (world frame);
- whole body: an array (len(t), 19): the end-effector position (3), quaternion (w, x, y, z) (4), linear
  velocity (3), angular velocity (3), linear acceleration (3), angular acceleration (3) (world frame);

and optionally ``reset(rng)`` (a ``numpy.random.Generator``), called at every episode reset to draw a new
instance from the episode's seed. Each robot of a batch gets its own copy. What ``at`` returns is checked
(shape, finite, unit quaternion, inside the world) and a problem raises ``ValueError`` naming it.

``"paper"`` (the default) is the paper's reference, with its position-dependent stage switch (the env's
task); the random families draw smooth paths and setpoints the robot can follow:

- vehicle: ``lissajous`` (sums of sines in x, y and the yaw, speeds and accelerations within limits the
  wheels deliver), ``waypoints`` (minimum-jerk segments through random poses, stopping at each), and
  ``setpoints`` (poses held a few seconds each);
- whole body: ``setpoints`` (end-effector poses held a few seconds each) and ``paths`` (minimum-jerk
  segments between such poses, orientation included). Every pose is the forward kinematics of a base
  pose and arm joints inside the joint limits (the nominal model), so it is reachable (with ``payload=``,
  also holdable with that mass at the tool: :class:`ReachablePoses`);
- both: ``mixed``, each episode one of the env's families (:class:`Mixture`), for training on all of them;
  the vehicle's ``smooth`` is ``lissajous`` or ``waypoints`` (no setpoint jumps, whose errors of half a metre
  would dominate a tracking return); the whole body's ``paper_mixed`` is, each episode, the paper's
  reference (:class:`WholeBodyPaper`, half the episodes), ``setpoints`` or ``paths``: a training distribution
  that keeps the paper's task beside the random ones.

The limits of the vehicle families (``max_speed`` 0.8 m/s, ``max_accel`` 1 m/s², ``max_yaw_rate`` 1 rad/s)
are well inside what J_b⁺ and the motor envelope give: the paper's lemniscate peaks at 1.41 m/s, and the
wheels deliver 421 N along one axis (13 m/s² for the 31.8 kg vehicle).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from omni_gym.tasks import WholeBodyTask

__all__ = ["VEHICLE_WIDTH", "WHOLE_BODY_WIDTH", "Lissajous", "Mixture", "Paths", "PoseSetpoints", "ReachablePoses",
           "ReferenceRows", "Waypoints", "WholeBodyPaper", "WholeBodySetpoints", "make_reference",
           "reference_families"]

VEHICLE_WIDTH = 9
WHOLE_BODY_WIDTH = 19
_WORLD = 5.0e3  # the envs truncate an episode beyond ±5 km (omni_gym.envs.core.WORLD_HALF_WIDTH)


# ------------------------------------------------------------------------------ minimum jerk
def _min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ), s'(τ), s''(τ) of the minimum-jerk profile 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped)."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


def _segment_time(distance: float, max_speed: float, max_accel: float) -> float:
    """The shortest minimum-jerk duration over ``distance`` within the limits: the profile peaks at
    1.875 d/T in speed and 5.774 d/T² in acceleration."""
    return max(1.875 * distance / max_speed, math.sqrt(5.774 * distance / max_accel))


def _wrap(a: np.ndarray | float) -> np.ndarray:
    return np.remainder(np.asarray(a) + np.pi, 2 * np.pi) - np.pi


# ------------------------------------------------------------------------------- the vehicle
class Lissajous:
    """x, y and ψ each a sine of a random amplitude, period and phase, shifted to start at the origin;
    each axis's frequency is lowered until its peak speed and acceleration are within the limits."""

    def __init__(self, amplitude: tuple[float, float] = (0.5, 2.0), period: tuple[float, float] = (8.0, 30.0),
                 yaw_amplitude: tuple[float, float] = (0.0, math.pi / 2), max_speed: float = 0.8,
                 max_accel: float = 1.0, max_yaw_rate: float = 1.0) -> None:
        self.amplitude, self.period, self.yaw_amplitude = amplitude, period, yaw_amplitude
        self.max_speed, self.max_accel, self.max_yaw_rate = max_speed, max_accel, max_yaw_rate
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        a = np.r_[rng.uniform(*self.amplitude, size=2), rng.uniform(*self.yaw_amplitude)]
        w = 2 * np.pi / rng.uniform(*self.period, size=3)
        speed = np.array([self.max_speed / math.sqrt(2), self.max_speed / math.sqrt(2), self.max_yaw_rate])
        accel = np.array([self.max_accel / math.sqrt(2), self.max_accel / math.sqrt(2), self.max_yaw_rate])
        with np.errstate(divide="ignore"):
            w = np.minimum(w, np.minimum(speed / np.maximum(a, 1e-12), np.sqrt(accel / np.maximum(a, 1e-12))))
        self.a, self.w, self.phase = a, w, rng.uniform(0.0, 2 * np.pi, size=3)

    def at(self, t: np.ndarray) -> np.ndarray:
        arg = np.outer(t, self.w) + self.phase
        pose = self.a * (np.sin(arg) - np.sin(self.phase))
        return np.concatenate([pose, self.a * self.w * np.cos(arg), -self.a * self.w**2 * np.sin(arg)], axis=1)


class _PoseSequence:
    """A sequence of poses (K, d) and the times (K,) each segment starts; subclasses draw them."""

    def _segments(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each time: its segment k (from pose k to k + 1), the segment's duration, and τ ∈ [0, 1]."""
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 2)
        duration = self.starts[k + 1] - self.starts[k] - self.holds[k]
        tau = np.where(duration > 0, (t - self.starts[k] - self.holds[k]) / np.maximum(duration, 1e-12), 1.0)
        return k, np.maximum(duration, 1e-12), np.clip(tau, 0.0, 1.0)


class Waypoints(_PoseSequence):
    """Minimum-jerk segments through ``n`` random poses (x, y within ``radius`` of the origin, any heading),
    starting at the origin and stopping at each; each segment as short as the speed, acceleration and
    yaw-rate limits allow. The last pose is held."""

    def __init__(self, n: tuple[int, int] = (3, 6), radius: float = 2.0, max_speed: float = 0.8,
                 max_accel: float = 1.0, max_yaw_rate: float = 1.0, max_yaw_accel: float = 1.0) -> None:
        self.n, self.radius = n, radius
        self.max_speed, self.max_accel, self.max_yaw_rate, self.max_yaw_accel = (max_speed, max_accel, max_yaw_rate,
                                                                                  max_yaw_accel)
        self.reset(np.random.default_rng(0))

    def _poses(self, rng: np.random.Generator, k: int) -> np.ndarray:
        r = self.radius * np.sqrt(rng.uniform(size=k))
        phi = rng.uniform(0, 2 * np.pi, size=k)
        return np.stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-np.pi, np.pi, size=k)], axis=1)

    def reset(self, rng: np.random.Generator) -> None:
        k = int(rng.integers(self.n[0], self.n[1] + 1))
        poses = np.vstack([np.zeros(3), self._poses(rng, k)])
        delta = np.diff(poses, axis=0)
        delta[:, 2] = _wrap(delta[:, 2])  # the shorter way round
        poses[1:, 2] = np.cumsum(delta[:, 2])
        times = [max(_segment_time(math.hypot(dx, dy), self.max_speed, self.max_accel),
                     _segment_time(abs(dpsi), self.max_yaw_rate, self.max_yaw_accel), 1.0)
                 for dx, dy, dpsi in delta]
        self.poses, self.holds = poses, np.zeros(len(poses))
        self.starts = np.r_[0.0, np.cumsum(times)]

    def at(self, t: np.ndarray) -> np.ndarray:
        k, duration, tau = self._segments(np.asarray(t, dtype=float))
        s, ds, dds = _min_jerk(tau)
        d = self.poses[k + 1] - self.poses[k]
        return np.concatenate([self.poses[k] + s[:, None] * d, (ds / duration)[:, None] * d,
                               (dds / duration**2)[:, None] * d], axis=1)


class PoseSetpoints(Waypoints):
    """``n`` random poses (as :class:`Waypoints`), each held for ``hold`` seconds: the reference jumps."""

    def __init__(self, n: tuple[int, int] = (3, 6), radius: float = 2.0,
                 hold: tuple[float, float] = (4.0, 8.0)) -> None:
        self.hold = hold
        super().__init__(n, radius)

    def reset(self, rng: np.random.Generator) -> None:
        k = int(rng.integers(self.n[0], self.n[1] + 1))
        self.poses = self._poses(rng, k)
        self.starts = np.r_[0.0, np.cumsum(rng.uniform(*self.hold, size=k))]

    def at(self, t: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.starts, np.asarray(t, dtype=float), side="right") - 1, 0, len(self.poses) - 1)
        return np.concatenate([self.poses[k], np.zeros((k.size, 6))], axis=1)


# ---------------------------------------------------------------------------- the whole body
_MAX_MISSES = 10_000
"""Rejected draws in a row after which :meth:`ReachablePoses.configurations` gives up (1 kg at the tool
keeps about one configuration in three)."""


class ReachablePoses:
    """End-effector poses drawn as the forward kinematics (the nominal model) of a base pose within
    ``radius`` of the origin and arm joints inside their limits (with ``margin``), at least ``min_height``
    above the floor: every pose is reachable by construction.

    With ``payload`` (kg), a drawn configuration is kept only if the arm can also *hold* it with that mass
    at the tool: every joint's holding torque (:meth:`holding_torques`) within ``torque_share`` of its
    limit (0.8, the weakest motor the ``all`` scenario draws). Reachable is not holdable: arm joint 4
    (2 N·m) carries everything beyond it, so its holding torque is set by the tool's orientation alone
    (joint 5 turns about the tool's axis), and with 1 kg at the tool 0.2175 m away it cannot hold the
    tool level (2.13 N·m from the payload alone, beside up to 1.5 N·m from the wrist and gripper).
    """

    def __init__(self, radius: float, min_height: float, margin: float, payload: float | None = None,
                 torque_share: float = 0.8) -> None:
        from omni_gym.control.nominal import NominalModel
        from omni_gym.robot.params import DEFAULT_PARAMS

        if payload is not None and not (math.isfinite(payload) and payload >= 0):
            raise ValueError(f"payload must be a mass ≥ 0 (kg) or None; got {payload!r}")
        if not 0 < torque_share <= 1:
            raise ValueError(f"torque_share must be in (0, 1]; got {torque_share!r}")
        self.radius, self.min_height = radius, min_height
        self.payload, self.torque_share = payload, torque_share
        self._model = NominalModel(DEFAULT_PARAMS, arm="joints")
        lo, hi = DEFAULT_PARAMS.arm.ranges.T
        self._lo, self._hi = lo + margin, hi - margin
        self._limits = np.array([j.torque_limit for j in DEFAULT_PARAMS.arm.joints])
        self._gravity = self._model.model.opt.gravity.copy()

    def holding_torques(self, q: np.ndarray, payload: float) -> np.ndarray:
        """The arm joints' torques (5,) that hold configuration ``q`` (8,) at rest with ``payload`` kg at
        the tool: eq. (36) at q̇ = q̈ = 0, g(q) − J_pᵀ m g, with J_p the tool point's linear Jacobian."""
        h = self._model.bias(q, np.zeros_like(q))
        J = self._model.geometric_jacobian(q)
        return (h - payload * J[:3].T @ self._gravity)[3:]

    def configurations(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` configurations (k, 8: base x, y, ψ, arm joints 1–5) drawn as described above."""
        return self._draw(rng, k)[0]

    def draw(self, rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``k`` end-effector poses: positions (k, 3) and quaternions (k, 4), of :meth:`configurations`."""
        return self._draw(rng, k)[1:]

    def _draw(self, rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q_out, pos, quat = np.empty((k, 8)), np.empty((k, 3)), np.empty((k, 4))
        i = misses = 0
        while i < k:
            r, phi = self.radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
            q = np.r_[r * math.cos(phi), r * math.sin(phi), rng.uniform(-np.pi, np.pi), rng.uniform(self._lo, self._hi)]
            p, o = self._model.ee_pose(q)
            if p[2] < self.min_height or (self.payload is not None and np.any(
                    np.abs(self.holding_torques(q, self.payload)) > self.torque_share * self._limits)):
                misses += 1
                if misses >= _MAX_MISSES:
                    raise ValueError(f"no configuration in {_MAX_MISSES} draws in a row keeps the tool "
                                     f"{self.min_height} m above the floor" + ("" if self.payload is None else
                                     f" and holds {self.payload} kg within {self.torque_share} of every arm "
                                     "joint's torque limit"))
                continue
            q_out[i], pos[i], quat[i] = q, p, o
            i, misses = i + 1, 0
        return q_out, pos, quat


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rotation_vector(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """The world-frame rotation vector r with q_to = exp(r) ⊗ q_from, the shorter way round."""
    d = _quat_mul(q_to, q_from * np.array([1.0, -1.0, -1.0, -1.0]))
    if d[0] < 0:
        d = -d
    s = np.linalg.norm(d[1:])
    return np.zeros(3) if s < 1e-12 else d[1:] / s * 2 * math.atan2(s, d[0])


def _exp(r: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) of rotation vectors (N, 3)."""
    angle = np.linalg.norm(r, axis=1)
    axis = np.divide(r, angle[:, None], out=np.zeros_like(r), where=angle[:, None] > 1e-12)
    return np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)


class WholeBodySetpoints:
    """``n`` reachable end-effector poses (:class:`ReachablePoses`), each held for ``hold`` seconds; with
    ``payload`` (kg) only poses the arm can hold with that mass at the tool."""

    def __init__(self, n: tuple[int, int] = (3, 5), hold: tuple[float, float] = (6.0, 10.0), radius: float = 2.0,
                 min_height: float = 0.15, margin: float = 0.2, payload: float | None = None) -> None:
        self.n, self.hold = n, hold
        self._poses = ReachablePoses(radius, min_height, margin, payload)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        k = int(rng.integers(self.n[0], self.n[1] + 1))
        self.pos, self.quat = self._poses.draw(rng, k)
        self.starts = np.r_[0.0, np.cumsum(rng.uniform(*self.hold, size=k))]

    def at(self, t: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.starts, np.asarray(t, dtype=float), side="right") - 1, 0, len(self.pos) - 1)
        return np.concatenate([self.pos[k], self.quat[k], np.zeros((k.size, 12))], axis=1)


class Paths(_PoseSequence):
    """Minimum-jerk segments between ``n`` reachable end-effector poses, the orientation turning about a
    fixed axis with the same profile, each segment as short as the limits allow, ``hold`` seconds at each
    pose before moving on. The last pose is held. With ``payload`` (kg) the poses are ones the arm can hold
    with that mass at the tool (the orientations between two of them are not checked)."""

    def __init__(self, n: tuple[int, int] = (3, 5), hold: tuple[float, float] = (1.0, 3.0), radius: float = 2.0,
                 min_height: float = 0.15, margin: float = 0.2, max_speed: float = 0.4, max_accel: float = 0.5,
                 max_rate: float = 0.8, max_angular_accel: float = 1.0, payload: float | None = None) -> None:
        self.n, self.hold = n, hold
        self.max_speed, self.max_accel, self.max_rate, self.max_angular_accel = (max_speed, max_accel, max_rate,
                                                                                 max_angular_accel)
        self._poses = ReachablePoses(radius, min_height, margin, payload)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        k = int(rng.integers(self.n[0], self.n[1] + 1))
        self.pos, self.quat = self._poses.draw(rng, k)
        self.rot = np.zeros((k - 1, 3))
        for i in range(k - 1):  # each pose's quaternion the one its segment ends at: no sign flip between them
            self.rot[i] = _rotation_vector(self.quat[i], self.quat[i + 1])
            self.quat[i + 1] = _quat_mul(_exp(self.rot[i][None])[0], self.quat[i])
        self.holds = np.r_[rng.uniform(*self.hold, size=k - 1), 0.0]
        move = [max(_segment_time(float(np.linalg.norm(self.pos[i + 1] - self.pos[i])), self.max_speed,
                                  self.max_accel),
                    _segment_time(float(np.linalg.norm(self.rot[i])), self.max_rate, self.max_angular_accel), 1.0)
                for i in range(k - 1)]
        self.starts = np.r_[0.0, np.cumsum(self.holds[:-1] + np.asarray(move))]

    def at(self, t: np.ndarray) -> np.ndarray:
        k, duration, tau = self._segments(np.asarray(t, dtype=float))
        s, ds, dds = _min_jerk(tau)
        d, r = self.pos[k + 1] - self.pos[k], self.rot[k]
        quat = np.stack([_quat_mul(e, q) for e, q in zip(_exp(s[:, None] * r), self.quat[k], strict=True)])
        v, a = (ds / duration)[:, None], (dds / duration**2)[:, None]
        return np.concatenate([self.pos[k] + s[:, None] * d, quat, v * d, v * r, a * d, a * r], axis=1)


class WholeBodyPaper:
    """The paper's §5 reference (:class:`omni_gym.tasks.WholeBodyTask`, its defaults unless ``task`` is
    given) as a reference object, so that it can be a member of a :class:`Mixture`. Its time-only stage
    switch is the same as the env's own ``reference="paper"``; as an object, the env reports
    ``info["stage"]`` 0 with it."""

    def __init__(self, task: WholeBodyTask | None = None) -> None:
        self.task = WholeBodyTask() if task is None else task

    def at(self, t: np.ndarray) -> np.ndarray:
        position, quat, velocity, acceleration, _ = self.task.references(np.asarray(t, dtype=float))
        return np.concatenate([position, quat, velocity, acceleration], axis=1)


class Mixture:
    """Each episode one of ``members`` (reference objects), drawn uniformly, then reset: a task
    distribution over several families (``"mixed"``: every built-in random family of the env)."""

    def __init__(self, members: Sequence[Any]) -> None:
        self.members = list(members)
        self.current = self.members[0]

    def reset(self, rng: np.random.Generator) -> None:
        self.current = self.members[int(rng.integers(len(self.members)))]
        if callable(getattr(self.current, "reset", None)):
            self.current.reset(rng)

    def at(self, t: np.ndarray) -> np.ndarray:
        return self.current.at(t)


# ------------------------------------------------------------------------------ by name, and rows
_FAMILIES: dict[str, dict[str, Any]] = {
    "omni_gym/YoubotBaseTracking-v0": {"lissajous": Lissajous, "waypoints": Waypoints, "setpoints": PoseSetpoints,
                                       "mixed": lambda: Mixture([Lissajous(), Waypoints(), PoseSetpoints()]),
                                       "smooth": lambda: Mixture([Lissajous(), Waypoints()])},
    "omni_gym/YoubotWholeBodyTracking-v0": {"setpoints": WholeBodySetpoints, "paths": Paths,
                                            "mixed": lambda: Mixture([WholeBodySetpoints(), Paths()]),
                                            "paper_mixed": lambda: Mixture([WholeBodyPaper(), WholeBodyPaper(),
                                                                            WholeBodySetpoints(), Paths()])},
}


def reference_families(env_id: str) -> list[str]:
    """The built-in reference names of an env: ``"paper"`` and its random families."""
    if env_id not in _FAMILIES:
        raise ValueError(f"unknown env id {env_id!r}; known: {', '.join(_FAMILIES)}")
    return ["paper", *_FAMILIES[env_id]]


def make_reference(reference: Any, env_id: str) -> Any:
    """A reference object from ``reference=``: a family's name becomes a new instance of it; an object with
    a callable ``at`` is taken as it is. ``"paper"`` returns None (the env's own task)."""
    if isinstance(reference, str):
        if reference == "paper":
            return None
        families = _FAMILIES.get(env_id, {})
        if reference not in families:
            raise ValueError(f"unknown reference {reference!r} for {env_id}; built-in: "
                             f"{', '.join(reference_families(env_id))} (or an object with an at(t) method)")
        return families[reference]()
    if not callable(getattr(reference, "at", None)):
        raise TypeError(f"reference must be a name ({', '.join(reference_families(env_id))}) or an object with "
                        f"an at(t) method; got {reference!r}")
    if hasattr(reference, "reset") and not callable(reference.reset):
        raise TypeError(f"reference.reset must be a method reset(rng); got {reference.reset!r}")
    return reference


class ReferenceRows:
    """One reference instance per robot of a batch (copies of ``reference``), reset from each row's episode
    generator, with what ``at`` returns checked."""

    def __init__(self, reference: Any, n: int, width: int) -> None:
        self.width = width
        self.name = type(reference).__name__
        resets = callable(getattr(reference, "reset", None))
        self.rows = [reference] + [copy.deepcopy(reference) if resets else reference for _ in range(n - 1)]
        self._reset = resets

    def reset(self, ids: Sequence[int], rngs: Sequence[np.random.Generator]) -> None:
        if self._reset:
            for i in ids:
                self.rows[i].reset(rngs[i])

    def at(self, ids: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The references of rows ``ids`` at their times ``t`` (len(ids), width)."""
        out = np.empty((len(ids), self.width))
        for k, i in enumerate(ids):
            out[k] = self._checked(self.rows[i].at(np.array([t[k]], dtype=float)), t[k])
        return out

    def _checked(self, value: Any, t: float) -> np.ndarray:
        where = f"reference {self.name}.at([{t:g}])"
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{where} returned {type(value).__name__}, not an array of numbers") from None
        if a.shape != (1, self.width):
            raise ValueError(f"{where} returned shape {a.shape}; expected (1, {self.width}): "
                             + ("pose, velocity, acceleration (x, y, ψ each)" if self.width == VEHICLE_WIDTH else
                                "position 3, quaternion 4, linear and angular velocity 6, acceleration 6"))
        if not np.isfinite(a).all():
            raise ValueError(f"{where} returned non-finite entries at {np.flatnonzero(~np.isfinite(a[0])).tolist()}")
        position = a[0, :2] if self.width == VEHICLE_WIDTH else a[0, :3]
        if np.abs(position).max() > _WORLD:
            raise ValueError(f"{where} is {np.abs(position).max():.3g} m from the origin, outside the world (±5 km)")
        if self.width == WHOLE_BODY_WIDTH and abs(np.linalg.norm(a[0, 3:7]) - 1.0) > 1e-6:
            raise ValueError(f"{where}: the quaternion (entries 3–6) has norm {np.linalg.norm(a[0, 3:7]):.6g}, "
                             "not 1")
        return a[0]
