"""omni_gym/YoubotBaseTracking-v0: the youBot's omnidirectional vehicle tracking the paper's §6 path."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.utils import EzPickle

from omni_gym._checks import check_vector
from omni_gym.envs.youbot_env import YoubotEnv, reward_weights
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams
from omni_gym.tasks import BaseTrackingTask

__all__ = ["YoubotBaseTrackingEnv", "BASE_OBSERVATION_STRUCTURE"]

_EMPTY = np.zeros(0)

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

    ## Rewards
    reward = reward_position + reward_orientation + reward_effort + reward_divergence, with
    reward_position = −``position_weight``·‖(e_x, e_y)‖, reward_orientation = −``orientation_weight``·|e_ψ|,
    reward_effort = −``effort_weight``·mean(a²) over the (clipped) normalised action, and
    reward_divergence = −``divergence_penalty`` on the step where the simulation diverged, else 0.

    ## Episode end
    Truncated after ``episode_duration`` seconds of simulated time. Terminated only if the physics
    diverges (``info["diverged"]``); the last finite observation is returned then.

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

    ## Version history
    - v0: initial release (omni_gym 0.1.0).
    """

    _reward_keys = ("reward_position", "reward_orientation", "reward_effort")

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
        # task and reward arguments first: a bad one fails before the model is built
        task = BaseTrackingTask(tracking_end, origin_tolerance)
        weights = reward_weights(position_weight, orientation_weight, effort_weight, tracking_reward_start)
        if arm_q is not None:
            params = _with_home(params, arm_q)
        super().__init__(
            arm="fixed", wheel_model=wheel_model, action_mode=action_mode, frame_skip=frame_skip,
            physics_dt=physics_dt, episode_duration=episode_duration,
            reset_noise_scale=reset_noise_scale, divergence_penalty=divergence_penalty, params=params,
            reference_markers=1, render_mode=render_mode, width=width, height=height,
            camera_name=camera_name, **mismatch,
        )
        self._sensing = self.mismatch.obs_noise_std > 0 or self.mismatch.encoder_counts is not None
        self.task = task
        self.position_weight, self.orientation_weight, self.effort_weight, self.tracking_reward_start = weights
        self.observation_structure = dict(BASE_OBSERVATION_STRUCTURE)
        n_obs = sum(self.observation_structure.values())
        self.observation_space = self._observation_space(n_obs)
        self._ref = None

    # ------------------------------------------------------------------ task hooks
    def _reset_task(self) -> None:
        self.task.reset()

    def _observe(self) -> np.ndarray:
        p = self.plant
        planar = p.planar_state()
        if p.ideal:  # J_bᵀ ν from the state just read, rather than reading it again
            c, s = math.cos(planar[2]), math.sin(planar[2])
            wheel_rates = p.mapping.wheel_speeds((c * planar[3] + s * planar[4], -s * planar[3] + c * planar[4],
                                                  planar[5]))
        else:
            wheel_rates = p.data.qvel[p._wheel_dof]
        true = planar
        if self._sensing:
            planar, _, _, wheel_rates = self._measure(planar, _EMPTY, _EMPTY, wheel_rates)
        x, y, yaw, vx, vy, wz = planar
        ref = self.task.reference(p.data.time, (x, y))  # the stage switch sees what the robot measures
        e, de = self.task.errors((x, y, yaw), (vx, vy, wz), ref)
        c, s = math.cos(yaw), math.sin(yaw)
        bvx, bvy = c * vx + s * vy, -s * vx + c * vy
        wheels = wheel_rates.tolist()
        # rewards and info report the true state; the observation holds the measured one
        self._ref, self._true = ref, true
        self._err = self.task.errors(true[:3], true[3:], ref)[0] if self._sensing else e
        return np.array([x, y, yaw, vx, vy, wz, bvx, bvy, wz, *wheels, *ref.position, *ref.velocity,
                         *ref.acceleration, *e, *de])

    def _task_step(self, obs: np.ndarray, applied: dict[str, Any]) -> tuple[dict[str, float], dict[str, Any]]:
        e = self._err
        pos_err = math.hypot(e[0], e[1])
        ori_err = abs(e[2])
        a = applied["clipped_action"]
        tracking = 1.0 if self.plant.data.time >= self.tracking_reward_start else 0.0
        rewards = {
            "reward_position": -self.position_weight * pos_err * tracking,
            "reward_orientation": -self.orientation_weight * ori_err * tracking,
            "reward_effort": -self.effort_weight * float(a @ a) / a.size,
        }
        x, y, yaw, vx, vy, wz = self._true
        c, s = math.cos(yaw), math.sin(yaw)
        info = {
            "base_pose": np.array([x, y, yaw]),
            "base_twist": np.array([c * vx + s * vy, -s * vx + c * vy, wz]),
            "reference": np.array(self._ref.position),
            "stage": self._ref.stage,
            "position_error": pos_err,
            "orientation_error": ori_err,
            "time": self.plant.time,
        }
        return rewards, info

    def _marker_positions(self) -> list[np.ndarray]:
        return [np.array([self._ref.position[0], self._ref.position[1], 0.01])]


def _with_home(params: YoubotParams, arm_q: Any) -> YoubotParams:
    import dataclasses

    q = tuple(check_vector("arm_q", arm_q, params.arm.n_joints, unit="rad").tolist())
    return dataclasses.replace(params, arm=dataclasses.replace(params.arm, home_q=q))
