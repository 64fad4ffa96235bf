"""Model mismatch and sensing: where the nominal model (and so the baseline) is wrong.

Every environment takes these keyword arguments; their defaults change nothing. A numeric argument
takes a value or a ``[low, high]`` range, drawn uniformly per episode from the env's seeded generator
(``motor_strength`` draws one value per motor, or takes a list of one fixed value per motor: the four
wheels FL, FR, RL, RR, then the arm's joints on the whole-body env; an identified robot is such a list).

| argument | default | unit | effect |
|---|---|---|---|
| payload_mass | 0 | kg | point mass on the chassis top or the tool tip |
| payload_location | "base" | – | "base" or "ee" |
| payload_offset | (0, 0, 0) | m | payload centre of mass in that body's frame |
| floor_friction | params (1.0) | – | roller–floor sliding friction (rollers model: lets the wheels slip) |
| wheel_friction | 0 | N·m | gearbox Coulomb friction at each wheel |
| wheel_viscous_friction | 0 | N·m·s/rad | gearbox viscous friction at each wheel |
| motor_strength | 1 | – | torque delivered / torque commanded, each wheel and arm motor (or a value per motor) |
| obs_noise_std | 0 | SI | Gaussian noise on every measured state entry (pose, velocities, joints); ≤ 1 |
| encoder_counts | None | counts/rev | quantise angles at the motor (paper: 400); rates by differencing |
| action_delay | 0 | control steps | actions act this many control steps late; whole steps, 0 to 1000 |

Bounds: ``obs_noise_std`` ≤ ``MAX_OBS_NOISE_STD`` (1 m, rad, m/s or rad/s: already far beyond any real
sensor, and it keeps the observation inside its bound); ``action_delay`` ≤ ``MAX_ACTION_DELAY`` (1000
control steps, 10 s at the default 10 ms: each delayed step holds one action in memory).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omni_gym._checks import check_number
from omni_gym.plant import PAYLOAD_LOCATIONS
from omni_gym.robot.params import DEFAULT_PARAMS

__all__ = ["MAX_ACTION_DELAY", "MAX_OBS_NOISE_STD", "MISMATCH_KEYS", "Mismatch", "PerMotor", "Range"]

MAX_OBS_NOISE_STD = 1.0
"""Largest ``obs_noise_std`` (SI units)."""

MAX_ACTION_DELAY = 1000
"""Largest ``action_delay`` (control steps)."""

MISMATCH_KEYS = (
    "payload_mass", "payload_location", "payload_offset", "floor_friction", "wheel_friction",
    "wheel_viscous_friction", "motor_strength", "obs_noise_std", "encoder_counts", "action_delay",
)


@dataclass(frozen=True)
class Range:
    """A value or a [low, high] range to draw from."""

    low: float
    high: float

    @classmethod
    def parse(cls, name: str, value: Any, minimum: float = 0.0, maximum: float = math.inf) -> Range:
        try:
            if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
                low = high = float(value)
            elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
                if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                           for v in value):  # no strings or booleans: "0.3" or True is a mistake
                    raise ValueError(f"{name} must be a number or [low, high] of numbers; got {value!r}")
                low, high = float(value[0]), float(value[1])
            else:
                raise ValueError(f"{name} must be a number or [low, high]; got {value!r}")
        except OverflowError:  # a Python int beyond the float range
            raise ValueError(f"{name} must be finite; got an integer beyond the float range") from None
        if not (math.isfinite(low) and math.isfinite(high)):
            raise ValueError(f"{name} must be finite; got {value!r}")
        if low > high:
            raise ValueError(f"{name}: low {low} > high {high}")
        if low < minimum:
            raise ValueError(f"{name} must be ≥ {minimum}; got {value!r}")
        if high > maximum:
            raise ValueError(f"{name} must be ≤ {maximum:g}; got {value!r}")
        return cls(low, high)

    def draw(self, rng: np.random.Generator, size: int | None = None) -> Any:
        """One value (or ``size`` values) drawn uniformly from the range."""
        if self.low == self.high:
            return self.low if size is None else np.full(size, self.low)
        return rng.uniform(self.low, self.high, size)


@dataclass(frozen=True)
class PerMotor:
    """One fixed value per motor (``motor_strength``): the four wheels FL, FR, RL, RR, then the arm's
    joints. Draws nothing from the generator."""

    values: tuple[float, ...]

    @classmethod
    def parse(cls, name: str, value: Sequence[Any], n_motors: int) -> PerMotor:
        if len(value) != n_motors:
            raise ValueError(f"{name} takes a value, [low, high], or one value per motor ({n_motors}: the 4 wheels"
                             f"{' then the arm joints' if n_motors > 4 else ''}); got {len(value)} values")
        for v in value:
            Range.parse(f"{name} (each motor)", v)  # a finite number ≥ 0, by the same rules
        return cls(tuple(float(v) for v in value))

    def draw(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        if size != len(self.values):
            raise ValueError(f"motor_strength has {len(self.values)} values, the robot {size} motors")
        return np.array(self.values)



@dataclass
class Mismatch:
    """Parsed mismatch settings of one environment; :meth:`draw` and :meth:`apply` per episode."""

    payload_mass: Range = field(default_factory=lambda: Range(0.0, 0.0))
    payload_location: str = "base"
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    floor_friction: Range | None = None
    wheel_friction: Range = field(default_factory=lambda: Range(0.0, 0.0))
    wheel_viscous_friction: Range = field(default_factory=lambda: Range(0.0, 0.0))
    motor_strength: Range | PerMotor = field(default_factory=lambda: Range(1.0, 1.0))
    obs_noise_std: float = 0.0
    encoder_counts: int | None = None
    action_delay: tuple[int, int] = (0, 0)

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any], has_arm: bool, n_arm: int | None = None) -> Mismatch:
        """Parse the mismatch arguments of an env with (``has_arm``) or without the arm on joints;
        ``n_arm`` (default: the youBot's five) is what a per-motor ``motor_strength`` list is checked against."""
        unknown = sorted(set(kwargs) - set(MISMATCH_KEYS))
        if unknown:
            raise TypeError(f"unknown environment argument(s) {unknown}; mismatch arguments are "
                            f"{', '.join(MISMATCH_KEYS)}")
        out = cls()
        if "payload_mass" in kwargs:
            out.payload_mass = Range.parse("payload_mass", kwargs["payload_mass"])
        if "payload_location" in kwargs:
            loc = kwargs["payload_location"]
            if loc not in PAYLOAD_LOCATIONS:
                raise ValueError(f"unknown payload_location {loc!r}; valid: {', '.join(PAYLOAD_LOCATIONS)}")
            if loc == "ee" and not has_arm:
                raise ValueError("payload_location='ee' needs the arm on joints (the whole-body env)")
            out.payload_location = loc
        if "payload_offset" in kwargs:
            try:
                off = np.asarray(kwargs["payload_offset"], dtype=float)
            except (TypeError, ValueError):
                off = np.full(1, np.nan)
            if off.shape != (3,) or not np.isfinite(off).all():
                raise ValueError(f"payload_offset must be 3 finite numbers; got {kwargs['payload_offset']!r}")
            out.payload_offset = tuple(off.tolist())
        if kwargs.get("floor_friction") is not None:
            out.floor_friction = Range.parse("floor_friction", kwargs["floor_friction"])
        for key in ("wheel_friction", "wheel_viscous_friction", "motor_strength"):
            value = kwargs.get(key)
            if (key == "motor_strength" and isinstance(value, Sequence) and not isinstance(value, str)
                    and len(value) > 2):
                n_motors = 4 + ((DEFAULT_PARAMS.arm.n_joints if n_arm is None else n_arm) if has_arm else 0)
                out.motor_strength = PerMotor.parse(key, value, n_motors)
            elif key in kwargs:
                setattr(out, key, Range.parse(key, value))
        if "obs_noise_std" in kwargs:
            out.obs_noise_std = check_number("obs_noise_std", kwargs["obs_noise_std"], low=0.0,
                                             high=MAX_OBS_NOISE_STD, unit="(SI)")
        if kwargs.get("encoder_counts") is not None:
            n = kwargs["encoder_counts"]
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"encoder_counts must be a positive integer or None; got {n!r}")
            out.encoder_counts = int(n)
        if "action_delay" in kwargs:
            r = Range.parse("action_delay", kwargs["action_delay"], maximum=MAX_ACTION_DELAY)
            if r.low != int(r.low) or r.high != int(r.high):
                raise ValueError(f"action_delay must be whole control steps; got {kwargs['action_delay']!r}")
            out.action_delay = (int(r.low), int(r.high))
        return out

    @property
    def active(self) -> bool:
        """True if anything differs from the nominal robot."""
        return self != Mismatch(payload_location=self.payload_location, payload_offset=self.payload_offset)

    def draw(self, rng: np.random.Generator, n_arm: int) -> dict[str, Any]:
        """The values of one episode."""
        lo, hi = self.action_delay
        return {
            "payload_mass": float(self.payload_mass.draw(rng)),
            "floor_friction": None if self.floor_friction is None else float(self.floor_friction.draw(rng)),
            "wheel_friction": float(self.wheel_friction.draw(rng)),
            "wheel_viscous_friction": float(self.wheel_viscous_friction.draw(rng)),
            "motor_strength": np.asarray(self.motor_strength.draw(rng, 4 + n_arm), dtype=float),
            "action_delay": int(rng.integers(lo, hi + 1)) if hi > lo else lo,
        }
