"""omni_gym/YoubotBaseTracking-v0: the youBot's omnidirectional vehicle tracking the paper's §6 path."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import EzPickle

from omni_gym import kernels
from omni_gym._checks import check_vector
from omni_gym.envs.core import YoubotCore
from omni_gym.envs.youbot_env import YoubotEnv
from omni_gym.references import VEHICLE_WIDTH, ReferenceRows, make_reference
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams
from omni_gym.tasks import BaseTrackingTask

__all__ = ["YoubotBaseTrackingEnv", "BaseTrackingCore", "BASE_OBSERVATION_STRUCTURE"]

BASE_OBSERVATION_STRUCTURE: dict[str, int] = {
    "base_pose": 3,
    "base_velocity": 3,
    "base_twist": 3,
    "wheel_velocities": 4,
    "reference_position": 3,
    "reference_velocity": 3,
    "reference_acceleration": 3,
    "pose_error": 3,
    "velocity_error": 3,
}


class YoubotBaseTrackingEnv(YoubotEnv, EzPickle):
    r"""The vehicle alone tracks a planar reference: the experiment of the paper's §6.

    ## Description
    The KUKA youBot's mecanum-wheeled base, arm welded in a fixed pose (the paper's experiment had the
    arm mounted but not controlled), follows a reference pose x_d = (x, y, ψ) in three stages:

    1. until t = 25 s the lemniscate x_d = [2 sin(t/2), sin t, 0];
    2. then regulation to x_d = [0, 0, 0];
    3. once the base is back within ``origin_tolerance`` of the origin, the circle x_d = [cos t, sin t, 0]
       (t is the episode time, as in the paper, so the reference jumps 1 m at the switch).

    The base starts at rest at the origin (plus ``reset_noise_scale`` uniform noise on x, y, ψ); the
    reference starts moving at 1 m/s in x and y, so the first second is a catch-up transient.

    ## Action space
    ``Box(-1, 1, (3,), float32)`` in the default ``action_mode="wrench"``:

    | index | action | unit at ±1 (default limits) |
    |---|---|---|
    | 0 | body force Fx (forward) | ±421 N (4·τ_max/r) |
    | 1 | body force Fy (left) | ±421 N |
    | 2 | body moment Mz | ±162 N·m (4·τ_max·(a+b)/r) |

    The wrench goes through J_b⁺ to the four wheel torques; if one would exceed τ_max = 5 N·m, all four
    are scaled down together (``info["action_clipped"]``, ``info["torque_scale"]``). With
    ``action_mode="wheel_torque"`` the action is ``Box(-1, 1, (4,))``: wheel torques FL, FR, RL, RR, ±τ_max.

    ## Observation space
    ``Box(-1e4, 1e4, (28,), float64)``, structure in ``observation_structure``:

    | slice | name | content | unit |
    |---|---|---|---|
    | 0:3 | base_pose | x, y, ψ (world) | m, m, rad |
    | 3:6 | base_velocity | ẋ, ẏ, ψ̇ (world) | m/s, rad/s |
    | 6:9 | base_twist | vx, vy, ωz (body frame) | m/s, rad/s |
    | 9:13 | wheel_velocities | FL, FR, RL, RR | rad/s |
    | 13:16 | reference_position | x_d, y_d, ψ_d | m, rad |
    | 16:19 | reference_velocity | ẋ_d, ẏ_d, ψ̇_d | m/s, rad/s |
    | 19:22 | reference_acceleration | ẍ_d, ÿ_d, ψ̈_d | m/s², rad/s² |
    | 22:25 | pose_error | x − x_d, y − y_d, wrap(ψ − ψ_d) | m, rad |
    | 25:28 | velocity_error | ẋ − ẋ_d, ẏ − ẏ_d, ψ̇ − ψ̇_d | m/s, rad/s |
    | 28:31 | pose_error_base | with ``include_base_frame_errors``: pose_error in the base's heading frame | m, rad |
    | 31:34 | velocity_error_base | with ``include_base_frame_errors``: velocity_error in that frame | m/s, rad/s |

    ## Rewards
    reward = reward_position + reward_orientation + reward_effort + reward_divergence, with
    reward_position = −``position_weight``·‖(e_x, e_y)‖, reward_orientation = −``orientation_weight``·|e_ψ|,
    reward_effort = −``effort_weight``·mean(a²) over the (clipped) normalised action, and
    reward_divergence = −``divergence_penalty`` on the step where the simulation diverged, else 0.

    ## Episode end
    Truncated after ``episode_duration`` seconds of simulated time, or when the base leaves the square
    of ±5 km around the origin (``WORLD_HALF_WIDTH``: the edge of the world, where a world-frame
    observation would lose its precision). Terminated only if the physics diverges
    (``info["diverged"]``); the last finite observation is returned then.

    With ``obs_noise_std`` or ``encoder_counts`` the pose, velocity and wheel entries (and the errors
    built on them) are what the robot measures; rewards and ``info`` keep the true state.

    ## Info
    At reset and every step: ``generalized_force`` (Fx, Fy, Mz applied), ``wheel_torques`` (4, N·m),
    ``arm_torques`` (empty), ``clipped_action``, ``base_pose``, ``base_twist``, ``reference`` (x_d),
    ``stage``, ``position_error`` (m), ``orientation_error`` (rad), ``action_clipped``, ``torque_scale``,
    ``diverged``, ``time`` and the ``reward_*`` terms; at reset also ``scenario`` (the drawn mismatch).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | wheel_model | "rollers" | "rollers" (roller contacts) or "ideal" (F = J_b τ on planar joints) |
    | action_mode | "wrench" | "wrench" or "wheel_torque" |
    | frame_skip | 5 | physics steps per control step (control period = frame_skip·physics_dt = 10 ms); integer ≥ 1 |
    | physics_dt | 0.002 | physics step (s), 1e-5 to 0.01 |
    | episode_duration | 45.0 | s of simulated time (4500 steps by default) |
    | tracking_end | 25.0 | end of the lemniscate stage (s), finite, ≥ 0 |
    | origin_tolerance | 0.005 | distance to the origin that starts the circle stage (m), finite, > 0 |
    | arm_q | candle | zero-at-candle angles of the welded arm (rad), 5 finite numbers |
    | position_weight | 1.0 | per m of position error (finite, any sign, as every weight) |
    | orientation_weight | 0.5 | per rad of yaw error |
    | effort_weight | 0.01 | per unit mean squared normalised action |
    | tracking_reward_start | 0.0 | s; position and orientation terms count from then on |
    | divergence_penalty | 100.0 | one-off penalty when the physics diverges (finite) |
    | reset_noise_scale | 0.01 | half-width of the uniform noise on the initial x, y (m) and ψ (rad), 0 to 1 |
    | render_mode, width, height, camera_name | None, 640, 480, "track" | rendering |
    | payload_mass, floor_friction, wheel_friction, ... | nominal | model mismatch: :mod:`omni_gym.envs.mismatch` |
    | scenario | None | mismatch arguments of a shipped scenario (``omni_gym.config.scenario_names()``) or a file |
    | include_base_frame_errors | False | append the errors turned into the base's heading frame (34 entries) |
    | reference | "paper" | a built-in family (``omni_gym.reference_families``) or an object with ``at(t)``: |
    |  |  | :mod:`omni_gym.references`; ``info["stage"]`` is 0 on any reference but the paper's |

    ## Version history
    - v0: initial release (omni_gym 0.1.0). Since then: the ``scenario`` argument, and an episode is
      truncated when the base leaves ±5 km (it was flagged diverged past 10 km); the ``reference``
      argument (default ``"paper"``, as before).
    """

    core_class: type[YoubotCore]  # BaseTrackingCore, set below

    def __init__(
        self,
        wheel_model: str = "rollers",
        action_mode: str = "wrench",
        frame_skip: int = 5,
        physics_dt: float = 0.002,
        episode_duration: float = 45.0,
        tracking_end: float = 25.0,
        origin_tolerance: float = 0.005,
        arm_q: tuple[float, ...] | None = None,
        position_weight: float = 1.0,
        orientation_weight: float = 0.5,
        effort_weight: float = 0.01,
        divergence_penalty: float = 100.0,
        tracking_reward_start: float = 0.0,
        reset_noise_scale: float = 0.01,
        params: YoubotParams = DEFAULT_PARAMS,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str | None = "track",
        **mismatch: Any,
    ) -> None:
        EzPickle.__init__(
            self, wheel_model, action_mode, frame_skip, physics_dt, episode_duration, tracking_end,
            origin_tolerance, arm_q, position_weight, orientation_weight, effort_weight,
            divergence_penalty, tracking_reward_start, reset_noise_scale, params, render_mode, width, height,
            camera_name,
            **mismatch,
        )
        super().__init__(
            render_mode=render_mode, width=width, height=height, camera_name=camera_name,
            wheel_model=wheel_model, action_mode=action_mode, frame_skip=frame_skip, physics_dt=physics_dt,
            episode_duration=episode_duration, tracking_end=tracking_end, origin_tolerance=origin_tolerance,
            arm_q=arm_q, position_weight=position_weight, orientation_weight=orientation_weight,
            effort_weight=effort_weight, divergence_penalty=divergence_penalty,
            tracking_reward_start=tracking_reward_start, reset_noise_scale=reset_noise_scale, params=params,
            **mismatch,
        )


class BaseTrackingCore(YoubotCore):
    """The vehicle task over N robots: the §6 reference, the pose errors, the 28-entry observation
    (:class:`YoubotBaseTrackingEnv`'s docstring) and its reward terms."""

    env_id = "omni_gym/YoubotBaseTracking-v0"
    task_info = (("reference", 3, float), ("stage", None, int))
    step_kernel = staticmethod(kernels.base_step)
    observe_kernel = staticmethod(kernels.base_observe)
    observed_kernel = staticmethod(kernels.base_observed)

    def __init__(self, n: int = 1, *, tracking_end: float = 25.0, origin_tolerance: float = 0.005,
                 arm_q: tuple[float, ...] | None = None, params: YoubotParams = DEFAULT_PARAMS,
                 position_weight: float = 1.0, orientation_weight: float = 0.5, reference: Any = "paper",
                 include_base_frame_errors: bool = False, **kwargs: Any) -> None:
        if not isinstance(include_base_frame_errors, (bool, np.bool_)):
            raise TypeError(f"include_base_frame_errors must be True or False; got {include_base_frame_errors!r}")
        self.include_base_frame_errors = bool(include_base_frame_errors)
        # task arguments first: a bad one fails before the model is built
        self.task = BaseTrackingTask(tracking_end, origin_tolerance)
        source = make_reference(reference, self.env_id)
        self.reference_rows = None if source is None else ReferenceRows(source, int(n), VEHICLE_WIDTH)
        """One instance of a non-paper reference per row (None: the paper's, ``task``)."""
        if arm_q is not None:
            params = _with_home(params, arm_q)
        super().__init__(n, arm="fixed", params=params, position_weight=position_weight,
                         orientation_weight=orientation_weight, **kwargs)
        structure = dict(BASE_OBSERVATION_STRUCTURE)
        if self.include_base_frame_errors:  # the errors in the base's heading frame, as the robot sees them
            structure.update(pose_error_base=3, velocity_error_base=3)
        self._set_observation(structure)
        self.stage = np.ones(self.n, dtype=int)
        """Each row's stage of the reference (1 lemniscate, 2 return, 3 circle)."""
        self.reference = np.zeros((self.n, 9))
        """Each row's reference at the last observation: pose, velocity, acceleration (world frame)."""
        measured, v = self._measured, self.info.views
        self.task_buffers = kernels.BaseTaskBuffers(
            paper=self.reference_rows is None, stage=self.stage, tracking_end=float(self.task.tracking_end),
            tolerance=float(self.task.origin_tolerance), ref=self.reference, base_frame=self.include_base_frame_errors,
            sensing=self.sensing, m_planar=self._planar if measured is None else measured[0],
            m_wheels=self._wheels if measured is None else measured[3], info_ref=v["reference"], info_stage=v["stage"])

    def _reset_task(self, ids: np.ndarray) -> None:
        if self.reference_rows is None:
            self.stage[ids] = 1
        else:  # stage 0: a reference of its own, without the paper's stages
            self.stage[ids] = 0
            self.reference_rows.reset(ids, self.rngs)

    def _prepare(self, ids: np.ndarray) -> None:
        # (then base_observe: the paper's stage switch sees the measurement; rewards and info the true state)
        if self.reference_rows is not None:
            self.reference[ids] = self.reference_rows.at(ids, self.physics.time[ids])

    def marker_position(self, i: int) -> np.ndarray:
        return np.array([self.reference[i, 0], self.reference[i, 1], 0.01])


YoubotBaseTrackingEnv.core_class = BaseTrackingCore


def _with_home(params: YoubotParams, arm_q: Any) -> YoubotParams:
    import dataclasses

    q = tuple(check_vector("arm_q", arm_q, params.arm.n_joints, unit="rad").tolist())
    return dataclasses.replace(params, arm=dataclasses.replace(params.arm, home_q=q))
