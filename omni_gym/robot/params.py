"""The youBot parameter set: every number the MJCF model and the controllers use, in one place.

Sources:

- [D] mas-group/youbot_description ``urdf/`` (base, arm and limits xacro files)
- [K] youbot/youbot_driver ``config/youbot-base.cfg``, ``youbot-manipulator.cfg``
- [R] uzh-rpg/rpg_youbot_torque_control ``youbot_arm_model``
- [P] the paper, Obregon-Flores & Morales-Díaz, §6
- [F] contact settings measured in MuJoCo 4.0.1 for this model: the force the rollers deliver against the
  commanded one (``tests/test_model.py``, ``baselines.validate_mapping``)
- [A] an assumption made here, where no published number exists

Units are SI throughout. Base frame: x forward, y left, z up, origin at ``base_link``. Wheel order
FL, FR, RL, RR.

The arm is re-parametrised so that ``q = 0`` is the "candle" pose (arm straight up): the joint values
of [D] are ``q_D = q + candle_q_d``. Joint ranges are [R]'s zero-at-candle limits (±169°,
−65…+90°, −151…+146°, ±102.5°, ±167.5°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ArmJoint", "ArmParams", "BaseParams", "ContactParams", "YoubotParams", "DEFAULT_PARAMS"]


def _deg(x: float) -> float:
    return math.radians(x)


@dataclass(frozen=True)
class ContactParams:
    """Roller–floor contact and solver settings, from [F] (12 ellipsoid rollers, dt 2 ms row)."""

    solref: tuple[float, float] = (0.004, 1.0)
    """Stiff contact, time constant 2·dt [F]; MuJoCo's default (0.02, 1) loses 17–35 % of the force."""
    solimp: tuple[float, float, float] = (0.9, 0.99, 0.001)
    friction: float = 1.0
    """Sliding friction coefficient roller–floor [A]; rubber on a hard floor."""
    n_rollers: int = 12
    roller_semi_axes: tuple[float, float, float] = (0.0175, 0.0175, 0.0375)
    """Ellipsoid semi-axes (m): the third one along the roller's spin axis [F]."""
    roller_axis_radius: float = 0.030
    """Distance of each roller's centre from the wheel axle (m) [F]; 0.030 + 0.0175 = wheel radius."""
    roller_mass: float = 0.01
    """Rollers nearly massless (≤ 0.01 kg) on frictionless hinges [F]."""
    roller_phase_stagger: tuple[float, float, float, float] = (0.0, 0.25, 0.5, 0.75)
    """Starting roller phase of each wheel, in roller pitches [F]: in-phase wheels triple the bumps."""


@dataclass(frozen=True)
class BaseParams:
    """The omnidirectional vehicle."""

    chassis_size: tuple[float, float, float] = (0.570, 0.360, 0.100)
    """Collision box of [D] (m); the paper gives 0.58 × 0.38 × 0.14 overall [P]."""
    chassis_mass: float = 20.0
    """[P] "Weight: 20 kg", taken as the chassis without the wheels [A]. [D] has 22 kg."""
    wheel_positions: tuple[tuple[float, float, float], ...] = (
        (0.228, 0.158, -0.034),
        (0.228, -0.158, -0.034),
        (-0.228, 0.158, -0.034),
        (-0.228, -0.158, -0.034),
    )
    """Wheel axle centres from base_link (m), order FL, FR, RL, RR [D]; all axles along +y."""
    wheel_radius: float = 0.0475
    """[P], [K]."""
    roller_angles: tuple[float, float, float, float] = (
        _deg(-45.0),
        _deg(45.0),
        _deg(45.0),
        _deg(-45.0),
    )
    """Signed angle γ (rad) between the wheel axle (+y) and the ground-contact roller axis
    a = (sin γ, cos γ, 0) in the wheel frame (γ > 0 turns the axle towards +x, clockwise from above).

    FL and RR rollers at the contact lie along (1, −1)/√2, FR and RL along (1, 1)/√2 [F]: seen from
    above, the rollers on top form an "X".
    """
    wheel_mass: float = 1.4
    """[D], hub plus rollers."""
    wheel_width: float = 0.05
    """Visual only [A]."""
    wheel_torque_limit: float = 5.0
    """Peak wheel torque (N·m) [A]: not published. 5 N·m is ~5.8 A at the 0.866 N·m/A of [K]."""
    wheel_no_load_speed: float = 60.0
    """Wheel speed (rad/s) at which the motor's back-EMF leaves no driving torque [A] (2.85 m/s of
    rim speed, ~3.5× the youBot's 0.8 m/s top speed [P]). The torque-controlled motor delivers its
    command up to τ_max·(1 − |ω|/ω₀) in the driving direction; braking keeps the full τ_max. Without
    this limit a slipping or airborne wheel (1.6e-3 kg·m²) spins up to thousands of rad/s."""
    wheel_damping: float = 0.0
    """Viscous friction on the wheel hinge (N·m·s/rad) [A]; mismatch scenarios change it."""
    wheel_gear_ratio: float = 9405 / 364
    """Wheel gearbox, 25.84:1 [K]."""

    @property
    def height(self) -> float:
        """Height of base_link above the floor: axle offset + wheel radius (m) [D]."""
        return -self.wheel_positions[0][2] + self.wheel_radius

    @property
    def wheel_spin_inertia(self) -> float:
        """Inertia of one whole wheel (hub and rollers) about its axle, ½·m·r² of a disc (kg·m²) [A].

        [D]'s ~0.012 kg·m² is ~8× a solid disc and not physical. The MJCF hub inertia is chosen so
        that hub plus rigidly attached rollers add up to exactly this value.
        """
        return 0.5 * self.wheel_mass * self.wheel_radius**2


@dataclass(frozen=True)
class ArmJoint:
    """One revolute arm joint of [D] and the link it carries."""

    name: str
    origin_xyz: tuple[float, float, float]
    origin_rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    candle_q_d: float
    """[D] joint value at the candle pose (rad)."""
    range: tuple[float, float]
    """Joint range in the zero-at-candle convention (rad) [R]."""
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]
    torque_limit: float
    """[D] effort limit (N·m); [R] measured peaks 17, 17, 8, 2.7, 1.0 N·m."""
    gear: float
    """Gear ratio [K]."""
    rotor_inertia: float
    """Motor rotor inertia (kg·m²) [A]: not published; armature = gear² · rotor_inertia."""
    damping: float
    """Viscous joint friction (N·m·s/rad) [D]: eq. (36)'s D."""

    @property
    def armature(self) -> float:
        """Reflected rotor inertia gear²·J_rotor (kg·m²)."""
        return self.gear**2 * self.rotor_inertia


def _default_arm_joints() -> tuple[ArmJoint, ...]:
    candle = (2.9496, 1.1344, -2.5481, 1.7889, 2.9234)  # [D], facts file
    return (
        ArmJoint("arm_joint_1", (0.024, 0.0, 0.096), (0.0, 0.0, _deg(170.0)), (0.0, 0.0, -1.0),
                 candle[0], (_deg(-169.0), _deg(169.0)), 1.390, (0.01489, 0.00213, 0.00213),
                 (0.0029525, 0.0060091, 0.0058821), 9.5, 156.0, 1.0e-5, 1.0),
        ArmJoint("arm_joint_2", (0.033, 0.0, 0.019), (0.0, _deg(-65.0), 0.0), (0.0, 1.0, 0.0),
                 candle[1], (_deg(-65.0), _deg(90.0)), 1.318, (0.01053, -0.0307, 0.08597),
                 (0.0031145, 0.0005843, 0.0031631), 9.5, 156.0, 1.0e-5, 1.0),
        ArmJoint("arm_joint_3", (0.0, 0.0, 0.155), (0.0, _deg(146.0), 0.0), (0.0, 1.0, 0.0),
                 candle[2], (_deg(-151.0), _deg(146.0)), 0.821, (0.0001, 0.0207, 0.07107),
                 (0.00172767, 0.00041967, 0.0018468), 6.0, 100.0, 1.0e-5, 1.0),
        ArmJoint("arm_joint_4", (0.0, 0.0, 0.135), (0.0, _deg(-102.5), 0.0), (0.0, 1.0, 0.0),
                 candle[3], (_deg(-102.5), _deg(102.5)), 0.769, (0.00011, -0.0200, 0.05019),
                 (0.0006764, 0.0010573, 0.0006610), 2.0, 71.0, 3.5e-6, 1.0),
        ArmJoint("arm_joint_5", (-0.002, 0.0, 0.130), (0.0, 0.0, _deg(167.5)), (0.0, 0.0, -1.0),
                 candle[4], (_deg(-167.5), _deg(167.5)), 0.687, (0.0, 0.00115, -0.01683),
                 (0.0001934, 0.0001602, 0.0000689), 1.0, 71.0, 3.5e-6, 0.5),
    )


@dataclass(frozen=True)
class ArmParams:
    """The 5-DOF arm and its fixed gripper."""

    mount_xyz: tuple[float, float, float] = (0.143, 0.0, 0.046)
    """arm_link_0 in base_link [D]."""
    link0_mass: float = 0.961
    """[D]; its inertia is a placeholder there: a 0.1 m cube of that mass is used here [A]."""
    joints: tuple[ArmJoint, ...] = field(default_factory=_default_arm_joints)
    gripper_mass: float = 0.219
    """[R]; fingers fixed in this version."""
    gripper_com: tuple[float, float, float] = (0.0, 0.0, 0.0289)
    gripper_inertia: tuple[float, float, float] = (0.0002324, 0.0003629, 0.0002067)
    tool_length: float = 0.0875
    """Joint 5 to tool tip (m): 0.2175 from joint 4 minus the 0.130 joint 4→5 offset [D]."""
    home_q: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Zero-at-candle joint values of the default pose (the paper's x0 is the candle pose)."""

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def torque_limits(self) -> np.ndarray:
        return np.array([j.torque_limit for j in self.joints])

    @property
    def ranges(self) -> np.ndarray:
        return np.array([j.range for j in self.joints])


@dataclass(frozen=True)
class YoubotParams:
    """All parameters of the youBot model (base, arm, contacts, simulation step)."""

    base: BaseParams = field(default_factory=BaseParams)
    arm: ArmParams = field(default_factory=ArmParams)
    contact: ContactParams = field(default_factory=ContactParams)
    timestep: float = 0.002
    """Physics step (s): 2 ms is what the stiff roller contact of [F] was measured at."""


DEFAULT_PARAMS = YoubotParams()
