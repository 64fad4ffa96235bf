"""How much of a learned residual may act: an authority g ∈ [0, 1] per robot, from what the robot measures.

A residual trained under model mismatch helps inside the conditions it was trained on and can do harm
outside them: on a floor more slippery than any it saw, the shipped vehicle residual's larger effective
gains spin the wheels during the catch-up transient and it loses the path, where the paper's
controller alone recovers. :class:`ResidualAuthority` scales the residual, a = clip(b + α·g·r, −1, 1),
so that the robot falls back to the baseline b when the residual is not doing its job. It reads only
the tracking error and the reference's speed, which a real robot has too, and it is written over
N ≥ 1 robots (a single env is a batch of one).

The rule, per robot and control step (each part optional):

1. **Error ramp** (``error_low`` < ``error_high``, m): g_e = clip((error_high − e)/(error_high − error_low),
   0, 1), e the position-error norm. The residual acts fully while the robot tracks and hands over to
   the baseline on a large excursion, where its extrapolated correction is least trustworthy.
2. **Settling** (``settle_error``, m, with ``settle_speed``, m/s): while the reference is at rest
   (‖ṗ_d‖ < settle_speed and, where the observation previews the reference, it moves less than
   ``PREVIEW_REST`` = 1 mm over the preview horizon), g_s = min(1, e/settle_error): near a setpoint the
   residual fades out and the computed-torque law, which holds the nominal robot's setpoint to a
   fraction of a millimetre, does the holding; as soon as the preview sees the reference leave, the
   residual may act again (a residual trained on the preview starts the robot early). Once the error
   has come down to ``SETTLE_LATCH`` · settle_error at rest, g_s = 0 until the reference moves: the
   latch keeps observation noise, which alone keeps e near the noise level, from re-opening the
   residual at the setpoint (with 2 mm noise and no latch, the hold median was 2.3 mm against 0.5 mm).
3. **Velocity-error ramp** (``velocity_error_low`` < ``velocity_error_high``, m/s, over
   ``velocity_filter_time`` s): the same ramp on v̄, the magnitude of the linear velocity error
   ‖ṗ − ṗ_d‖ low-pass filtered (first order, time constant ``velocity_filter_time``) from the first step
   at which the robot tracks (e ≤ ``error_low``), so that the start transient does not count. A loop slower
   than the one trained for (a longer action delay) makes the wheels chatter around the path long
   before the position error grows; a residual that raised the feedback gains then makes it worse.
4. **Slip ramp** (``slip_low`` < ``slip_high``, m/s, over ``slip_filter_time`` s; needs the wheels'
   odometry matrix): the same ramp on s̄, the magnitude of the low-pass filtered difference between
   the base's planar velocity that the wheel encoders imply, ν_w = J_b⁺ᵀ-odometry of the wheel speeds
   (ν_w = (J_bᵀ)⁺ ω, the kinematic dual of eq. 34), and the one measured (``base_twist``): the wheels
   slip on the floor. Filtering keeps the zero-mean chatter of a late loop out and the sustained slip
   of a wheel asked for more traction than the floor gives in. On a floor more slippery than any in
   training, a residual that raised the gains asks for that traction first.
5. **Slip trip** (``slip_trip``, m/s; needs the odometry): once the filtered slip s̄ reaches
   ``slip_trip``, the episode's ceiling c drops to 0: on a floor far more slippery than any in training
   the robot is the baseline's for the rest of the episode (the slip ramp's filter; without a ramp the
   filter runs for the trip alone).
6. **Trips** (``trip_factor`` ∈ [0, 1), at ``trip_error``, m, default ``error_high``): each time the
   error reaches ``trip_error`` while the residual acts (g ≥ 0.5) after the robot had tracked closely
   (e ≤ trip_error/2 since the last trip), the episode's ceiling c multiplies by ``trip_factor``: a
   residual that keeps causing excursions loses its authority for the rest of the episode.
7. **Engage ramp** (``engage_low`` < ``engage_high``, m): g_n = clip((ê − engage_low)/(engage_high −
   engage_low), 0, 1), the other way round from the error ramp: the residual acts on large errors only.
   ê is the position error e, and while the reference is at rest (as for the settling) but the preview
   sees it leave (it moves ``PREVIEW_REST`` or more over the horizon), the larger of e and the error
   against the previewed reference. This is for a residual fitted to an expert that differs from the
   paper's controller only there: a wider clamp of the position error, and aiming at the previewed
   reference before it leaves a setpoint (``make_baseline(env, anticipate=True,
   max_position_error=1.0)``). Where the expert is the paper's controller the best residual is zero, and a
   fitted one adds only its fit's error: on the whole body's smooth random paths, where the paper's
   controller tracks to a few centimetres, the shipped residual fitted on the paper's reference alone
   was up to 15× worse than the baseline without this ramp.
8. **Rise rate** (``rise_time``, s): g rises by at most dt/rise_time per step; it falls at once.

g_t = min(g_e, g_s, g_v, g_slip, g_n, c, g_{t−1} + dt/rise_time), the ceiling c lowered by trips.
``reset(rows)`` starts rows' episodes at g = 0 with the
ceiling at 1 (so the residual ramps in over ``rise_time``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["AUTHORITY_KEYS", "PREVIEW_REST", "SETTLE_LATCH", "ResidualAuthority", "authority_signals",
           "preview_signals"]

_LARGE = 1e6
"""What a non-finite reading counts as in the filters (m, m/s): it closes every ramp, and the filters
recover from it once the readings are finite again (an infinite one would stay NaN)."""

PREVIEW_REST = 1e-3
"""A previewed reference that moves less than this (m) over the preview horizon counts as at rest."""

SETTLE_LATCH = 0.25
"""Share of ``settle_error`` at which the settling latches (the residual stays off until the reference moves)."""

AUTHORITY_KEYS = ("error_low", "error_high", "settle_error", "settle_speed", "velocity_error_low",
                  "velocity_error_high", "velocity_filter_time", "slip_low", "slip_high", "slip_filter_time",
                  "slip_trip", "engage_low", "engage_high",
                  "trip_factor", "trip_error", "rise_time")
"""The options of :class:`ResidualAuthority` (a mapping of these is ``wrapper_kwargs.authority``)."""


def _starts(structure: dict[str, int]) -> dict[str, int]:
    """Where each named entry of an observation starts."""
    offsets = np.cumsum([0, *structure.values()])
    return {name: int(k) for name, k in zip(structure, offsets[:-1], strict=True)}


def slip_signals(structure: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the wheel speeds (FL, FR, RL, RR) and of the base's body twist (vx, vy, ωz)."""
    starts = _starts(structure)
    if "wheel_velocities" not in starts or "base_twist" not in starts:
        raise ValueError(f"no wheel_velocities and base_twist in the observation structure {list(structure)}: "
                         "the slip ramp needs both")
    return np.arange(starts["wheel_velocities"], starts["wheel_velocities"] + 4), \
        np.arange(starts["base_twist"], starts["base_twist"] + 3)


def preview_signals(structure: dict[str, int]) -> tuple[np.ndarray, np.ndarray] | None:
    """Indices of the position error now and against the previewed reference (the whole body's
    ``position_error`` and ``preview_position_error``), or None without a preview."""
    starts = _starts(structure)
    if "preview_position_error" not in starts or "position_error" not in starts:
        return None
    return np.arange(starts["position_error"], starts["position_error"] + 3), \
        np.arange(starts["preview_position_error"], starts["preview_position_error"] + 3)


def authority_signals(structure: dict[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the position error, the reference's linear velocity and the linear velocity error in an
    omni_gym observation: the x, y parts of the vehicle's ``pose_error``, ``reference_velocity`` and
    ``velocity_error``; the linear parts of the whole body's ``position_error``, ``reference_velocity``
    and ``velocity_error``."""
    starts = _starts(structure)
    n = 3 if "position_error" in starts else 2  # whole body: p − p_d (3); vehicle: (x, y) of (x, y, ψ)
    err = "position_error" if n == 3 else "pose_error"
    if err in starts and "reference_velocity" in starts and "velocity_error" in starts:
        return tuple(np.arange(starts[key], starts[key] + n) for key in (err, "reference_velocity", "velocity_error"))
    raise ValueError(f"no position error in the observation structure {list(structure)}: authority needs "
                     "an omni_gym tracking env")


def _positive(name: str, value: Any, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"authority.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"authority.{name} must be a finite number {'≥' if allow_zero else '>'} 0, got {value!r}")
    return v


def _ramp(name: str, low: Any, high: Any) -> tuple[float | None, float | None]:
    """A ramp's ``{name}_low`` ≥ 0 and ``{name}_high`` > it, both or neither (None, None), or ValueError
    naming the option."""
    if (low is None) != (high is None):
        raise ValueError(f"authority: {name}_low and {name}_high go together (the {name.replace('_', ' ')} ramp)")
    if low is None:
        return None, None
    lo, hi = _positive(f"{name}_low", low, allow_zero=True), _positive(f"{name}_high", high)
    if not lo < hi:
        raise ValueError(f"authority: {name}_low ({low}) must be below {name}_high ({high})")
    return lo, hi


class ResidualAuthority:
    """The residual's authority g ∈ [0, 1] for N robots (module docstring: the rule and its parts).

    Args:
        n: number of robots.
        dt: control period (s).
        structure: the env's ``observation_structure`` (where the error and reference speed are).
        error_low, error_high: the error ramp (m); both or neither.
        settle_error: error (m) below which the residual fades while the reference is at rest.
        settle_speed: reference speed (m/s) below which it counts as at rest (default 1e-6).
        velocity_error_low, velocity_error_high: the velocity-error ramp (m/s); both or neither. Its filter
            starts at the first step with e ≤ error_low (at once without the error ramp).
        velocity_filter_time: its low-pass time constant (s, default 0.5).
        slip_low, slip_high: the slip ramp (m/s); both or neither; needs ``odometry``.
        slip_filter_time: its low-pass time constant (s, default 0.3).
        slip_trip: filtered slip (m/s) at which the residual is off for the rest of the episode; needs
            ``odometry``.
        odometry: (4, 3) matrix taking wheel speeds (rad/s) to the base twist (vx, vy, ωz): the env's
            ``plant.mapping.J_b_pinv`` (ν = ω·J_b⁺, the transpose of eq. 34's map).
        trip_factor: ceiling factor per trip (needs the error ramp).
        trip_error: the error (m) of a trip (default ``error_high``).
        rise_time: shortest time (s) for g to rise from 0 to 1 (default 0: at once).
        engage_low, engage_high: the engage ramp (m); both or neither.
    """

    def __init__(self, n: int, dt: float, structure: dict[str, int], error_low: float | None = None,
                 error_high: float | None = None, settle_error: float | None = None,
                 settle_speed: float = 1e-6, velocity_error_low: float | None = None,
                 velocity_error_high: float | None = None, velocity_filter_time: float = 0.5,
                 slip_low: float | None = None, slip_high: float | None = None, slip_filter_time: float = 0.3,
                 odometry: np.ndarray | None = None, trip_factor: float | None = None, trip_error: float | None = None,
                 rise_time: float = 0.0, slip_trip: float | None = None, engage_low: float | None = None,
                 engage_high: float | None = None) -> None:
        self.n, self.dt = int(n), float(dt)
        self._err, self._vel, self._verr = authority_signals(structure)
        self._preview = preview_signals(structure)
        self.velocity_error_low, self.velocity_error_high = _ramp("velocity_error", velocity_error_low,
                                                                 velocity_error_high)
        self.velocity_filter_time = _positive("velocity_filter_time", velocity_filter_time)
        self.velocity_error = np.zeros(self.n)
        self.slip_low, self.slip_high = _ramp("slip", slip_low, slip_high)
        self.slip_trip = None if slip_trip is None else _positive("slip_trip", slip_trip)
        self._slipping = self.slip_low is not None or self.slip_trip is not None
        if self._slipping:
            if odometry is None or np.shape(odometry) != (4, 3):
                raise ValueError("authority: the slip ramp and trip need the wheels' odometry matrix (4, 3)")
            self._wheels, self._twist = slip_signals(structure)
            self._odometry = np.asarray(odometry, dtype=float)
        self.slip_filter_time = _positive("slip_filter_time", slip_filter_time)
        self._slip = np.zeros((self.n, 2))
        self._filtering = np.zeros(self.n, dtype=bool)
        self.error_low, self.error_high = _ramp("error", error_low, error_high)
        self.engage_low, self.engage_high = _ramp("engage", engage_low, engage_high)
        self.settle_error = None if settle_error is None else _positive("settle_error", settle_error)
        self.settle_speed = _positive("settle_speed", settle_speed)
        if trip_factor is not None:
            trip_factor = _positive("trip_factor", trip_factor, allow_zero=True)
            if trip_factor >= 1:
                raise ValueError(f"authority.trip_factor must be below 1, got {trip_factor}")
            if self.error_high is None:
                raise ValueError("authority.trip_factor needs the error ramp (error_low, error_high)")
        self.trip_factor = trip_factor
        if trip_error is not None and trip_factor is None:
            raise ValueError("authority.trip_error needs trip_factor")
        self.trip_error = (self.error_high if trip_error is None else _positive("trip_error", trip_error)) \
            if trip_factor is not None else None
        self._armed = np.zeros(self.n, dtype=bool)
        self.rise_time = _positive("rise_time", rise_time, allow_zero=True)
        self.g = np.zeros(self.n)
        self.ceiling = np.ones(self.n)
        self.trips = np.zeros(self.n, dtype=int)
        self._tracked = np.zeros(self.n, dtype=bool)
        self._settled = np.zeros(self.n, dtype=bool)

    @property
    def slip(self) -> np.ndarray:
        """The filtered slip speed s̄ (N,), m/s."""
        return np.linalg.norm(self._slip, axis=1)

    @classmethod
    def from_options(cls, options: dict[str, Any] | None, n: int, dt: float, structure: dict[str, int],
                     odometry: np.ndarray | None = None) -> ResidualAuthority | None:
        """``wrapper_kwargs.authority`` as an authority (None: none), with errors that name the option."""
        if options is None:
            return None
        if not isinstance(options, dict):
            raise ValueError(f"authority must be a mapping of {', '.join(AUTHORITY_KEYS)}; got {options!r}")
        bad = sorted(set(options) - set(AUTHORITY_KEYS))
        if bad:
            raise ValueError(f"unknown authority option(s) {bad}; valid: {', '.join(AUTHORITY_KEYS)}")
        return cls(n, dt, structure, odometry=odometry, **options)

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        """New episodes in ``rows``: authority 0 (it ramps in), ceiling 1, no trips."""
        self.g[rows], self.ceiling[rows], self.trips[rows], self._tracked[rows] = 0.0, 1.0, 0, False
        self._armed[rows] = False
        self.velocity_error[rows], self._filtering[rows] = 0.0, False
        self._slip[rows], self._settled[rows] = 0.0, False

    _STATE = ("g", "ceiling", "trips", "_tracked", "_armed", "velocity_error", "_filtering", "_slip", "_settled")

    def state(self) -> dict[str, np.ndarray]:
        """A copy of the per-robot state (for :meth:`set_state`)."""
        return {k: getattr(self, k).copy() for k in self._STATE}

    def set_state(self, state: dict[str, np.ndarray], rows: np.ndarray | slice = slice(None)) -> None:
        """Put back ``rows`` of a :meth:`state` (a partial reset leaves the other robots as they were)."""
        for k in self._STATE:
            getattr(self, k)[rows] = state[k][rows]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The authority (N,) for observations (N, n_obs); advances the state by one control step."""
        obs = np.atleast_2d(obs)
        e = np.linalg.norm(np.nan_to_num(obs[:, self._err], nan=np.inf), axis=1)
        g = np.minimum(self.ceiling, self.g + (self.dt / self.rise_time if self.rise_time > 0 else 1.0))
        if self.error_high is not None:
            ramp = np.clip((self.error_high - e) / (self.error_high - self.error_low), 0.0, 1.0)
            if self.trip_factor is not None:
                trip = (e >= self.trip_error) & (self.g >= 0.5) & self._armed
                self.ceiling[trip] *= self.trip_factor
                self.trips += trip
                self._armed = (self._armed & ~trip) | (e <= 0.5 * self.trip_error)
                g = np.minimum(g, self.ceiling)
            g = np.minimum(g, ramp)
        self._tracked |= e <= (self.error_low if self.error_low is not None else np.inf)
        if self.velocity_error_high is not None:
            v = np.linalg.norm(np.nan_to_num(obs[:, self._verr], nan=_LARGE, posinf=_LARGE, neginf=-_LARGE), axis=1)
            first = self._tracked & ~self._filtering  # the filter starts once the robot tracks
            self.velocity_error[first] = v[first]
            self._filtering |= self._tracked
            k = min(1.0, self.dt / self.velocity_filter_time)
            self.velocity_error = np.where(self._filtering, self.velocity_error + k * (v - self.velocity_error), 0.0)
            g = np.minimum(g, np.clip((self.velocity_error_high - self.velocity_error)
                                      / (self.velocity_error_high - self.velocity_error_low), 0.0, 1.0))
        if self._slipping:
            d = np.nan_to_num(obs[:, self._wheels] @ self._odometry - obs[:, self._twist], nan=_LARGE,
                              posinf=_LARGE, neginf=-_LARGE)[:, :2]
            self._slip += min(1.0, self.dt / self.slip_filter_time) * (d - self._slip)
            slip = self.slip
            if self.slip_high is not None:
                g = np.minimum(g, np.clip((self.slip_high - slip) / (self.slip_high - self.slip_low), 0.0, 1.0))
            if self.slip_trip is not None:
                tripped = slip >= self.slip_trip
                self.ceiling[tripped] = 0.0
                g = np.minimum(g, self.ceiling)
        if self.settle_error is not None or self.engage_high is not None:
            at_rest = np.linalg.norm(obs[:, self._vel], axis=1) < self.settle_speed
            leaving = np.zeros(self.n, dtype=bool)
            if self._preview is not None:  # p_d(t + h) − p_d(t) = (p − p_d(t)) − (p − p_d(t + h))
                now, ahead = self._preview
                leaving = at_rest & ~(np.linalg.norm(obs[:, now] - obs[:, ahead], axis=1) < PREVIEW_REST)
                at_rest &= ~leaving
        if self.engage_high is not None:
            ahead_error = np.linalg.norm(np.nan_to_num(obs[:, self._preview[1]], nan=np.inf), axis=1) \
                if self._preview is not None else e
            e_hat = np.where(leaving, np.maximum(e, ahead_error), e)
            engage = np.clip((e_hat - self.engage_low) / (self.engage_high - self.engage_low), 0.0, 1.0)
            g = np.minimum(g, np.where(np.isfinite(e_hat), engage, 0.0))  # a non-finite error: no residual
        if self.settle_error is not None:
            self._settled = at_rest & (self._settled | (e <= SETTLE_LATCH * self.settle_error))
            g = np.where(at_rest, np.minimum(g, np.where(self._settled, 0.0, e / self.settle_error)), g)
        self.g = np.nan_to_num(np.clip(g, 0.0, 1.0), nan=0.0)  # a non-finite reading: no residual
        return self.g.copy()
