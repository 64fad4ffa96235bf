"""Three user references for omni_gym's tracking envs (``reference=`` or ``baselines.evaluate --reference``).

    PYTHONPATH=docs/examples python -m baselines.evaluate --env omni_gym/YoubotBaseTracking-v0 \\
        --policies baseline --reference user_references:VehicleCircle

None is like the built-in families: the vehicle drives a circle while turning its heading with the
tangent, or slaloms forward without stopping, far past the families' 2 m, its heading swinging; the end
effector draws a vertical circle in front of the robot with the tool level.
"""

import numpy as np


class VehicleCircle:
    """A circle of radius ``radius`` through the origin, the heading along the tangent, ``period`` s a lap."""

    def __init__(self, radius: float = 1.0, period: float = 20.0) -> None:
        self.r, self.w = radius, 2 * np.pi / period

    def at(self, t):
        a, r, w = self.w * np.asarray(t), self.r, self.w
        zero = np.zeros_like(a)
        return np.stack([r * np.sin(a), r * (1 - np.cos(a)), a,                    # pose x, y, ψ
                         r * w * np.cos(a), r * w * np.sin(a), zero + w,           # velocity
                         -r * w**2 * np.sin(a), r * w**2 * np.cos(a), zero], axis=1)  # acceleration


class VehicleSlalom:
    """Forward at ``speed`` m/s while weaving ``width`` m to each side and swinging the heading ±``swing``
    rad, ``period`` s a weave; each episode draws the weave's phase."""

    def __init__(self, speed: float = 0.5, width: float = 0.4, swing: float = 0.5, period: float = 6.0) -> None:
        self.v, self.a, self.b, self.w, self.phase = speed, width, swing, 2 * np.pi / period, 0.0

    def reset(self, rng):
        self.phase = rng.uniform(0, 2 * np.pi)

    def at(self, t):
        t = np.asarray(t)
        s, c, w = np.sin(self.w * t + self.phase), np.cos(self.w * t + self.phase), self.w
        s0, c0 = np.sin(self.phase), np.cos(self.phase)
        zero = np.zeros_like(t)
        return np.stack([self.v * t, self.a * (s - s0), self.b * (c - c0),                 # pose, from the origin
                         self.v + zero, self.a * w * c, -self.b * w * s,                   # velocity
                         zero, -self.a * w**2 * s, -self.b * w**2 * c], axis=1)            # acceleration


class EndEffectorCircle:
    """The tool tip on a vertical circle (radius 0.15 m, centre 0.6 m ahead at 0.45 m height), the tool
    pointing forward (90° about y), ``period`` s a lap; each episode draws the circle's phase."""

    def __init__(self, period: float = 12.0) -> None:
        self.w, self.phase = 2 * np.pi / period, 0.0

    def reset(self, rng):
        self.phase = rng.uniform(0, 2 * np.pi)

    def at(self, t):
        a, w, r = self.w * np.asarray(t) + self.phase, self.w, 0.15
        zero, one = np.zeros_like(a), np.ones_like(a)
        quat = np.stack([one * np.sqrt(0.5), zero, one * np.sqrt(0.5), zero], axis=1)
        pos = np.stack([0.6 + zero, r * np.cos(a), 0.45 + r * np.sin(a)], axis=1)
        vel = np.stack([zero, -r * w * np.sin(a), r * w * np.cos(a)], axis=1)
        acc = np.stack([zero, -r * w**2 * np.cos(a), -r * w**2 * np.sin(a)], axis=1)
        return np.concatenate([pos, quat, vel, np.zeros_like(pos), acc, np.zeros_like(pos)], axis=1)
