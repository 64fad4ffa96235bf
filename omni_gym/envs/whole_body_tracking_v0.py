"""omni_gym/YoubotWholeBodyTracking-v0: the youBot's end effector driven by base and arm (paper §5)."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from omni_gym._checks import check_number
from omni_gym.envs.youbot_env import YoubotEnv, reward_weights
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams
from omni_gym.tasks import WholeBodyTask, quat_error, to_heading_frame

__all__ = [
    "YoubotWholeBodyTrackingEnv", "WHOLE_BODY_OBSERVATION_STRUCTURE", "BASE_FRAME_ERROR_STRUCTURE",
    "PREVIEW_ERROR_STRUCTURE", "PREVIEW_BASE_FRAME_ERROR_STRUCTURE", "whole_body_observation_structure",
]

#: The longest ``reference_preview`` (s).
MAX_REFERENCE_PREVIEW = 10.0

WHOLE_BODY_OBSERVATION_STRUCTURE: dict[str, int] = {
    "q": 8,
    "qdot": 8,
    "base_twist": 3,
    "wheel_velocities": 4,
    "ee_position": 3,
    "ee_quat": 4,
    "ee_velocity": 6,
    "reference_position": 3,
    "reference_quat": 4,
    "reference_velocity": 6,
    "reference_acceleration": 6,
    "position_error": 3,
    "orientation_error": 3,
    "velocity_error": 6,
}

#: Appended to the observation with ``include_base_frame_errors=True``: the three error entries
#: rotated into the base's heading frame (by −ψ about z; x forward, y left, z up).
BASE_FRAME_ERROR_STRUCTURE: dict[str, int] = {
    "position_error_base": 3,
    "orientation_error_base": 3,
    "velocity_error_base": 6,
}

#: Appended with ``reference_preview=h > 0``: the pose errors against the reference h s ahead, world frame.
PREVIEW_ERROR_STRUCTURE: dict[str, int] = {
    "preview_position_error": 3,
    "preview_orientation_error": 3,
}

#: Appended after those when ``include_base_frame_errors`` is on too: the same turned by −ψ about z.
PREVIEW_BASE_FRAME_ERROR_STRUCTURE: dict[str, int] = {
    "preview_position_error_base": 3,
    "preview_orientation_error_base": 3,
}


def whole_body_observation_structure(include_base_frame_errors: bool = False,
                                     reference_preview: float = 0.0) -> dict[str, int]:
    """The observation's entries, in order, for the two optional blocks (67, 73, 79 or 91 entries)."""
    structure = dict(WHOLE_BODY_OBSERVATION_STRUCTURE)
    if include_base_frame_errors:
        structure.update(BASE_FRAME_ERROR_STRUCTURE)
    if reference_preview > 0:
        structure.update(PREVIEW_ERROR_STRUCTURE)
        if include_base_frame_errors:
            structure.update(PREVIEW_BASE_FRAME_ERROR_STRUCTURE)
    return structure


class YoubotWholeBodyTrackingEnv(YoubotEnv, EzPickle):
    r"""Base and arm together place the end effector: the simulation of the paper's §5.

    ## Description
    The generalized coordinates are q = (x, y, ψ, q1 … q5): the planar base pose and the five arm joints
    (zero at the "candle" pose, arm straight up, where the end-effector frame is aligned with the
    base frame). The end effector (tool tip, site ``ee``) follows

    1. for t ≤ 15 s the setpoint p = [5, 3, 0.4] m, θ = [0.7065, 0, 0.7065, 0] (90° about y);
    2. then the lemniscate p = [4 + 2 sin(t/2), 4 + sin t, 0.4] with θ = [1, 0, 0, 0].

    The robot starts at rest at the origin in the candle pose, with ``reset_noise_scale`` uniform
    noise on the base pose and joint angles. The paper's x0 = [0.143, 0, 0.648, 1, 0, 0, 0] is the
    candle pose too, but measured from other origins: here the tool tip starts at
    (0.198, 0.001, 0.750) m in the world (0.143 + 0.024 + 0.033 − 0.002 forward of base_link, and
    base_link 0.0815 m above the floor), with the paper's orientation [1, 0, 0, 0].

    ## Action space
    ``Box(-1, 1, (8,), float32)`` in ``action_mode="wrench"``: indices 0–2 the body wrench (Fx, Fy, Mz)
    scaled as in YoubotBaseTracking-v0 (±421 N, ±421 N, ±162 N·m), mapped through J_b⁺ to the wheels;
    indices 3–7 the arm joint torques, ±(9.5, 9.5, 6, 2, 1) N·m. ``action_mode="wheel_torque"``:
    ``Box(-1, 1, (9,))``, four wheel torques (±5 N·m) then the five arm torques.

    ## Observation space
    ``Box(-1e4, 1e4, (67,), float64)``, in the order of ``observation_structure``:

    | name | size | content | unit |
    |---|---|---|---|
    | q | 8 | x, y, ψ, q1…q5 | m, rad |
    | qdot | 8 | ẋ, ẏ, ψ̇ (world), q̇1…q̇5 | m/s, rad/s |
    | base_twist | 3 | vx, vy, ωz (body frame) | m/s, rad/s |
    | wheel_velocities | 4 | FL, FR, RL, RR | rad/s |
    | ee_position | 3 | tool tip, world | m |
    | ee_quat | 4 | w, x, y, z (w ≥ 0), world | – |
    | ee_velocity | 6 | linear, angular, world | m/s, rad/s |
    | reference_position | 3 | p_d | m |
    | reference_quat | 4 | θ_d | – |
    | reference_velocity | 6 | ṗ_d, ω_d | m/s, rad/s |
    | reference_acceleration | 6 | p̈_d, ω̇_d | m/s², rad/s² |
    | position_error | 3 | p − p_d | m |
    | orientation_error | 3 | log(θ ⊗ θ_d⁻¹), world | rad |
    | velocity_error | 6 | ee_velocity − reference_velocity | m/s, rad/s |

    With ``include_base_frame_errors=True`` (``Box(-1e4, 1e4, (79,))``) three entries follow: the same
    errors in the base's heading frame, each 3-vector rotated by −ψ about z.

    | name | size | content | unit |
    |---|---|---|---|
    | position_error_base | 3 | R_z(ψ)ᵀ (p − p_d) | m |
    | orientation_error_base | 3 | R_z(ψ)ᵀ · orientation_error | rad |
    | velocity_error_base | 6 | R_z(ψ)ᵀ applied to its linear and its angular half | m/s, rad/s |

    The base turns through several radians while it tracks, so a fixed map of world-frame errors to
    the base wrench (which acts in the base frame) changes meaning along the path; these entries let a
    learner (``ResidualWrapper(observation_keys=...)``) see the errors as the base does. ψ is the
    measured yaw when the sensors are noisy, as every other entry.

    With ``reference_preview=h`` (0 < h ≤ 10 s) the pose errors against the reference h s ahead follow
    (``Box(-1e4, 1e4, (73,))``; 91 with the base-frame entries too, which then come last):

    | name | size | content | unit |
    |---|---|---|---|
    | preview_position_error | 3 | p − p_d(t + h) | m |
    | preview_orientation_error | 3 | log(θ ⊗ θ_d(t + h)⁻¹), world | rad |
    | preview_position_error_base | 3 | R_z(ψ)ᵀ (p − p_d(t + h)), with ``include_base_frame_errors`` | m |
    | preview_orientation_error_base | 3 | R_z(ψ)ᵀ · preview_orientation_error, likewise | rad |

    The reference is a known function of time, so this is a preview of it, as in preview control: the
    observation otherwise holds neither the time nor what comes next, so no policy can see the switch
    at ``regulation_end`` coming (with the defaults the reference jumps 1.87 m there). The baseline does
    not read these entries.

    With ``obs_noise_std`` or ``encoder_counts`` the end-effector entries (and the errors built on
    them) come from forward kinematics of the measured joints, not from the simulator; rewards and
    ``info`` keep the true state.

    ## Rewards
    reward = reward_position + reward_orientation + reward_effort + reward_divergence:
    −``position_weight``·‖p − p_d‖, −``orientation_weight``·angle(θ, θ_d), −``effort_weight``·mean(a²),
    and −``divergence_penalty`` on the step where the simulation diverged.

    ## Episode end
    Truncated after ``episode_duration`` s (3000 steps by default: 15 s setpoint, 15 s tracking).
    Terminated only if the physics diverges (``info["diverged"]``).

    ## Info
    As YoubotBaseTracking-v0, plus ``ee_position``, ``ee_quat``, ``arm_torques``; ``reference`` is
    p_d and ``generalized_force`` has 8 entries (Fx, Fy, Mz, τ_q).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | wheel_model | "rollers" | "rollers" or "ideal" |
    | action_mode | "wrench" | "wrench" or "wheel_torque" |
    | frame_skip | 5 | physics steps per control step (10 ms); integer ≥ 1 |
    | physics_dt | 0.002 | physics step (s), 1e-5 to 0.01 |
    | episode_duration | 30.0 | s of simulated time |
    | regulation_end | 15.0 | end of the setpoint stage (s), finite |
    | setpoint, setpoint_quat | (5, 3, 0.4), (0.7065, 0, 0.7065, 0) | stage-1 target (m, each ±1000 at most) |
    | tracking_height, tracking_quat | 0.4, (1, 0, 0, 0) | stage-2 height (m, within ±1000) and orientation |
    | position_weight | 1.0 | per m (finite, any sign, as every weight) |
    | orientation_weight | 0.2 | per rad |
    | effort_weight | 0.01 | per unit mean squared normalised action |
    | tracking_reward_start | 0.0 | s; position and orientation terms count from then on |
    | divergence_penalty | 100.0 | one-off penalty (finite) |
    | reset_noise_scale | 0.01 | uniform noise on initial base pose (m, rad) and joints (rad), 0 to 1 |
    | include_base_frame_errors | False | append the errors in the base frame to the observation (bool) |
    | reference_preview | 0.0 | s, 0 to 10: append the pose errors against the reference that far ahead (0: off) |
    | render_mode, width, height, camera_name | None, 640, 480, "track" | rendering |
    | payload_mass, payload_location, floor_friction, ... | nominal | model mismatch: :mod:`omni_gym.envs.mismatch` |

    ## Version history
    - v0: initial release (omni_gym 0.1.0). Since then: the ``include_base_frame_errors`` and
      ``reference_preview`` kwargs (default off, which leaves the observation as it was).
    """

    _reward_keys = ("reward_position", "reward_orientation", "reward_effort")

    def __init__(
        self,
        wheel_model: str = "rollers",
        action_mode: str = "wrench",
        frame_skip: int = 5,
        physics_dt: float = 0.002,
        episode_duration: float = 30.0,
        regulation_end: float = 15.0,
        setpoint: tuple[float, float, float] = (5.0, 3.0, 0.4),
        setpoint_quat: tuple[float, float, float, float] = (0.7065, 0.0, 0.7065, 0.0),
        tracking_height: float = 0.4,
        tracking_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        position_weight: float = 1.0,
        orientation_weight: float = 0.2,
        effort_weight: float = 0.01,
        divergence_penalty: float = 100.0,
        tracking_reward_start: float = 0.0,
        reset_noise_scale: float = 0.01,
        include_base_frame_errors: bool = False,
        reference_preview: float = 0.0,
        params: YoubotParams = DEFAULT_PARAMS,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str | None = "track",
        **mismatch: Any,
    ) -> None:
        EzPickle.__init__(
            self, wheel_model, action_mode, frame_skip, physics_dt, episode_duration, regulation_end,
            setpoint, setpoint_quat, tracking_height, tracking_quat, position_weight,
            orientation_weight, effort_weight, divergence_penalty, tracking_reward_start, reset_noise_scale,
            include_base_frame_errors, reference_preview, params, render_mode, width, height, camera_name, **mismatch,
        )
        # task and reward arguments first: a bad one fails before the model is built
        task = WholeBodyTask(setpoint, setpoint_quat, regulation_end, tracking_height, tracking_quat)
        weights = reward_weights(position_weight, orientation_weight, effort_weight, tracking_reward_start)
        if not isinstance(include_base_frame_errors, (bool, np.bool_)):
            raise TypeError(f"include_base_frame_errors must be True or False; got {include_base_frame_errors!r}")
        reference_preview = check_number("reference_preview", reference_preview, low=0.0,
                                         high=MAX_REFERENCE_PREVIEW, unit="s")
        super().__init__(
            arm="joints", wheel_model=wheel_model, action_mode=action_mode, frame_skip=frame_skip,
            physics_dt=physics_dt, episode_duration=episode_duration,
            reset_noise_scale=reset_noise_scale, divergence_penalty=divergence_penalty, params=params,
            reference_markers=1, render_mode=render_mode, width=width, height=height,
            camera_name=camera_name, **mismatch,
        )
        self._sensing = self.mismatch.obs_noise_std > 0 or self.mismatch.encoder_counts is not None
        self._scratch = mujoco.MjData(self.model) if self._sensing else None
        self.task = task
        self.position_weight, self.orientation_weight, self.effort_weight, self.tracking_reward_start = weights
        self.include_base_frame_errors = bool(include_base_frame_errors)
        self.reference_preview = float(reference_preview)
        self.observation_structure = whole_body_observation_structure(self.include_base_frame_errors,
                                                                      self.reference_preview)
        n_obs = sum(self.observation_structure.values())
        names = list(self.observation_structure)
        #: index of the preview block in the observation (the batched env writes it there too); None: off
        self._preview_at = (sum(self.observation_structure[k] for k in names[:names.index("preview_position_error")])
                            if self.reference_preview > 0 else None)
        self.observation_space = self._observation_space(n_obs)
        self._obs = np.zeros(n_obs)

    # ------------------------------------------------------------------ task hooks
    def _reset_task(self) -> None:
        self.task.reset()

    def _observe(self) -> np.ndarray:
        p = self.plant
        planar = p.planar_state()
        joints, joint_rates = p.data.qpos[p._arm_qpos], p.data.qvel[p._arm_dof]
        wheel_rates = p.wheel_speeds()
        if self._sensing:
            planar, joints, joint_rates, wheel_rates = self._measure(planar, joints, joint_rates, wheel_rates)
        pose, vel = np.array(planar[:3]), np.array(planar[3:])
        true_pose = np.array(p.planar_state()[:3]) if self._sensing else pose
        true_ee = p.ee_pose()
        if self._sensing:
            # what the robot can know: the end effector by forward kinematics of the measured joints
            ee_pos, ee_quat, ee_vel = self._measured_ee(planar, joints, joint_rates)
        else:
            ee_pos, ee_quat = true_ee
            ee_vel = p.ee_velocity()
        if ee_quat[0] < 0:
            ee_quat = -ee_quat
        ref = self.task.reference(p.time)
        e_pos = ee_pos - ref.position
        e_ori = quat_error(ee_quat, ref.quat)
        o = self._obs
        o[0:3] = pose
        o[3:8] = joints
        o[8:11] = vel
        o[11:16] = joint_rates
        c, s = np.cos(pose[2]), np.sin(pose[2])
        o[16] = c * vel[0] + s * vel[1]
        o[17] = -s * vel[0] + c * vel[1]
        o[18] = vel[2]
        o[19:23] = wheel_rates
        o[23:26] = ee_pos
        o[26:30] = ee_quat
        o[30:36] = ee_vel
        o[36:39] = ref.position
        o[39:43] = ref.quat
        o[43:49] = ref.velocity
        o[49:55] = ref.acceleration
        o[55:58] = e_pos
        o[58:61] = e_ori
        o[61:67] = ee_vel - ref.velocity
        if self.include_base_frame_errors:  # the four error 3-vectors, turned by −ψ
            o[67:79] = to_heading_frame(o[55:67].reshape(4, 3), pose[2]).ravel()
        if self._preview_at is not None:  # the pose errors against the reference h s ahead
            k = self._preview_at
            ahead = self.task.reference(p.time + self.reference_preview)
            o[k: k + 3] = ee_pos - ahead.position
            o[k + 3: k + 6] = quat_error(ee_quat, ahead.quat)
            if self.include_base_frame_errors:
                o[k + 6: k + 12] = to_heading_frame(o[k: k + 6].reshape(2, 3), pose[2]).ravel()
        # rewards and info report the true state; the observation holds the measured one
        self._ref, self._pose = ref, true_pose
        if self._sensing:
            tq = true_ee[1] if true_ee[1][0] >= 0 else -true_ee[1]
            self._ee = (true_ee[0], tq)
            self._e_pos, self._e_ori = true_ee[0] - ref.position, quat_error(tq, ref.quat)
        else:
            self._ee = (ee_pos, ee_quat)
            self._e_pos, self._e_ori = e_pos, e_ori
        return o.copy()

    def _measured_ee(self, planar: tuple[float, ...], joints: np.ndarray, joint_rates: np.ndarray):
        """End-effector pose and velocity by forward kinematics of the measured state (scratch data)."""
        p, d = self.plant, self._scratch
        d.qpos[:] = p.data.qpos
        d.qvel[:] = p.data.qvel
        x, y, yaw, vx, vy, wz = planar
        a, b = p._base_qpos, p._base_dof
        if p.ideal:
            d.qpos[a: a + 3] = (x, y, yaw)
            d.qvel[b: b + 3] = (vx, vy, wz)
        else:
            d.qpos[a: a + 2] = (x, y)
            d.qpos[a + 3: a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            d.qvel[b: b + 2] = (vx, vy)
            d.qvel[b + 3: b + 6] = (0.0, 0.0, wz)
        d.qpos[p._arm_qpos] = joints
        d.qvel[p._arm_dof] = joint_rates
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        site = p._ee_site
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[site])
        jac = np.zeros((6, self.model.nv))
        mujoco.mj_jacSite(self.model, d, jac[:3], jac[3:], site)
        return d.site_xpos[site].copy(), quat, jac @ d.qvel

    def _task_step(self, obs: np.ndarray, applied: dict[str, Any]) -> tuple[dict[str, float], dict[str, Any]]:
        ex, ey, ez = self._e_pos.tolist()
        ox, oy, oz = self._e_ori.tolist()
        pos_err = math.sqrt(ex * ex + ey * ey + ez * ez)
        ori_err = math.sqrt(ox * ox + oy * oy + oz * oz)
        a = applied["clipped_action"]
        tracking = 1.0 if self.plant.data.time >= self.tracking_reward_start else 0.0
        rewards = {
            "reward_position": -self.position_weight * pos_err * tracking,
            "reward_orientation": -self.orientation_weight * ori_err * tracking,
            "reward_effort": -self.effort_weight * float(a @ a) / a.size,
        }
        info = {
            "base_pose": self._pose,
            "base_twist": self.plant.base_twist() if self._sensing else obs[16:19].copy(),
            "ee_position": self._ee[0],
            "ee_quat": self._ee[1],
            "reference": self._ref.position,
            "stage": self._ref.stage,
            "position_error": pos_err,
            "orientation_error": ori_err,
            "time": self.plant.time,
        }
        return rewards, info

    def _marker_positions(self) -> list[np.ndarray]:
        return [self._ref.position]
