"""omni_gym/YoubotWholeBodyTracking-v0: the youBot's end effector driven by base and arm (paper §5)."""

from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from omni_gym import kernels
from omni_gym._checks import check_number
from omni_gym.envs.core import YoubotCore
from omni_gym.envs.youbot_env import YoubotEnv
from omni_gym.physics import make_physics
from omni_gym.references import WHOLE_BODY_WIDTH, ReferenceRows, make_reference
from omni_gym.robot.params import DEFAULT_PARAMS, YoubotParams
from omni_gym.tasks import WholeBodyTask

__all__ = [
    "YoubotWholeBodyTrackingEnv", "WholeBodyCore", "WHOLE_BODY_OBSERVATION_STRUCTURE", "BASE_FRAME_ERROR_STRUCTURE",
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
    Truncated after ``episode_duration`` s (3000 steps by default: 15 s setpoint, 15 s tracking), or when
    the base leaves the square of ±5 km around the origin (``WORLD_HALF_WIDTH``). Terminated only if the
    physics diverges (``info["diverged"]``).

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
    | scenario | None | mismatch arguments of a shipped scenario (``omni_gym.config.scenario_names()``) or a file |
    | reference | "paper" | a built-in family (``omni_gym.reference_families``) or an object with ``at(t)``: |
    |  |  | :mod:`omni_gym.references`; ``info["stage"]`` is 0 on any reference but the paper's |

    ## Version history
    - v0: initial release (omni_gym 0.1.0). Since then: the ``include_base_frame_errors`` and
      ``reference_preview`` kwargs (default off, which leaves the observation as it was); the ``scenario``
      argument; an episode is truncated when the base leaves ±5 km (it was flagged diverged past 10 km);
      the ``reference`` argument (default ``"paper"``, as before).
    """

    core_class: type[YoubotCore]  # WholeBodyCore, set below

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
        super().__init__(
            render_mode=render_mode, width=width, height=height, camera_name=camera_name,
            wheel_model=wheel_model, action_mode=action_mode, frame_skip=frame_skip, physics_dt=physics_dt,
            episode_duration=episode_duration, regulation_end=regulation_end, setpoint=setpoint,
            setpoint_quat=setpoint_quat, tracking_height=tracking_height, tracking_quat=tracking_quat,
            position_weight=position_weight, orientation_weight=orientation_weight, effort_weight=effort_weight,
            divergence_penalty=divergence_penalty, tracking_reward_start=tracking_reward_start,
            reset_noise_scale=reset_noise_scale, include_base_frame_errors=include_base_frame_errors,
            reference_preview=reference_preview, params=params, **mismatch,
        )


class WholeBodyCore(YoubotCore):
    """The whole-body task over N robots: the §5 reference of the end effector, its pose errors, the
    observation (:class:`YoubotWholeBodyTrackingEnv`'s docstring) and its reward terms."""

    env_id = "omni_gym/YoubotWholeBodyTracking-v0"
    task_info = (("ee_position", 3, float), ("ee_quat", 4, float), ("reference", 3, float), ("stage", None, int))

    kinematics = True  # site poses and body velocities of the new state after each step
    step_kernel = staticmethod(kernels.whole_body_step)
    observe_kernel = staticmethod(kernels.whole_body_observe)
    observed_kernel = staticmethod(kernels.whole_body_observed)

    def __init__(self, n: int = 1, *, regulation_end: float = 15.0, setpoint=(5.0, 3.0, 0.4),
                 setpoint_quat=(0.7065, 0.0, 0.7065, 0.0), tracking_height: float = 0.4,
                 tracking_quat=(1.0, 0.0, 0.0, 0.0), orientation_weight: float = 0.2,
                 include_base_frame_errors: bool = False, reference_preview: float = 0.0, reference: Any = "paper",
                 **kwargs: Any) -> None:
        # task arguments first: a bad one fails before the model is built
        self.task = WholeBodyTask(setpoint, setpoint_quat, regulation_end, tracking_height, tracking_quat)
        source = make_reference(reference, self.env_id)
        self.reference_rows = None if source is None else ReferenceRows(source, int(n), WHOLE_BODY_WIDTH)
        """One instance of a non-paper reference per row (None: the paper's, ``task``)."""
        if not isinstance(include_base_frame_errors, (bool, np.bool_)):
            raise TypeError(f"include_base_frame_errors must be True or False; got {include_base_frame_errors!r}")
        self.reference_preview = check_number("reference_preview", reference_preview, low=0.0,
                                              high=MAX_REFERENCE_PREVIEW, unit="s")
        self.include_base_frame_errors = bool(include_base_frame_errors)
        super().__init__(n, arm="joints", orientation_weight=orientation_weight, **kwargs)
        structure = whole_body_observation_structure(self.include_base_frame_errors, self.reference_preview)
        self._set_observation(structure)
        names = list(structure)
        self.preview_at = (sum(structure[k] for k in names[:names.index("preview_position_error")])
                           if self.reference_preview > 0 else None)
        """Index of the preview block in the observation; None: no preview."""
        ph, m = self.physics, self.model
        self._site_xpos, self._site_xquat = ph.output("site_xpos"), ph.output("site_xquat")
        self._cvel, self._subtree_com = ph.output("cvel"), ph.output("subtree_com")
        self._site = self.plant.ee_site
        self._site_body = int(m.site_bodyid[self._site])
        self._site_root = int(m.body_rootid[self._site_body])
        n = self.n
        self._ee_true = (np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 6)))
        """The end effector's position, quaternion and velocity at each row's last observation."""
        self._ee_measured = (np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 6)))
        self.reference_position = np.zeros((n, 3))
        """Each row's end-effector reference at the last observation (world frame, m)."""
        # and all of it: position, quaternion, velocity, acceleration
        self._ref = (self.reference_position, np.zeros((n, 4)), np.zeros((n, 6)), np.zeros((n, 6)))
        self._ahead = (np.zeros((n, 3)), np.zeros((n, 4)))  # and previewed (position, quaternion)
        self._stage = np.full(n, 1 if self.reference_rows is None else 0, dtype=np.int64)  # 0: a reference of its own
        self._n_obs = self.observation_space.shape[0]
        t, v = self.task, self.info.views
        measured = self._measured or (self._planar, self._joints, self._joint_rates, self._wheels)
        ee = self._ee_measured if self.sensing else self._ee_true
        scratch = ph  # (without sensing, never read)
        if self.sensing:
            # forward kinematics of the measured state, on a copy of the model without contacts
            scratch_model = copy.copy(m)
            scratch_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
            scratch = self._scratch = make_physics(scratch_model, self.n, "batch" if self.n > 1 else "data",
                                                   ph.nthread)
        self.task_buffers = kernels.WholeBodyTaskBuffers(
            site_xpos=self._site_xpos, site_xquat=self._site_xquat, cvel=self._cvel, subtree_com=self._subtree_com,
            site=int(self._site), body=self._site_body, root=self._site_root, ee_pos=self._ee_true[0],
            ee_quat=self._ee_true[1], ee_vel=self._ee_true[2], m_ee_pos=ee[0], m_ee_quat=ee[1], m_ee_vel=ee[2],
            m_planar=measured[0], m_joints=measured[1], m_joint_rates=measured[2], m_wheels=measured[3],
            paper=self.reference_rows is None, regulation_end=float(t.regulation_end),
            setpoint=np.asarray(t.setpoint, dtype=float), setpoint_quat=np.asarray(t.setpoint_quat, dtype=float),
            height=float(t.tracking_height), tracking_quat=np.asarray(t.tracking_quat, dtype=float),
            ref_pos=self._ref[0], ref_quat=self._ref[1], ref_vel=self._ref[2], ref_acc=self._ref[3], stage=self._stage,
            preview=float(self.reference_preview), preview_at=-1 if self.preview_at is None else int(self.preview_at),
            ahead_pos=self._ahead[0], ahead_quat=self._ahead[1], base_frame=self.include_base_frame_errors,
            sensing=self.sensing, info_ee_pos=v["ee_position"], info_ee_quat=v["ee_quat"], info_ref=v["reference"],
            info_stage=v["stage"], s_qpos=scratch.qpos, s_qvel=scratch.qvel, s_site_xpos=scratch.output("site_xpos"),
            s_site_xquat=scratch.output("site_xquat"), s_cvel=scratch.output("cvel"),
            s_subtree_com=scratch.output("subtree_com"))

    def _reset_task(self, ids: np.ndarray) -> None:
        """The paper's reference is a function of time alone; another draws its instance."""
        if self.reference_rows is not None:
            self.reference_rows.reset(ids, self.rngs)

    def _prepare(self, ids: np.ndarray) -> None:
        if self.sensing:  # what the robot can know of its end effector: the kinematics of the measured state
            kernels.measured_configurations(self.buffers, self.task_buffers, ids)
            self._scratch.forward(ids, kinematics_only=True)  # (its pose and velocity then read in the kernel)
        if self.reference_rows is not None:  # the rows' own references (and h s ahead), stage 0
            time, ref = self.physics.time, self._ref
            r = self.reference_rows.at(ids, time[ids])
            ref[0][ids], ref[1][ids], ref[2][ids], ref[3][ids] = r[:, :3], r[:, 3:7], r[:, 7:13], r[:, 13:19]
            if self.preview_at is not None:
                r = self.reference_rows.at(ids, time[ids] + self.reference_preview)
                self._ahead[0][ids], self._ahead[1][ids] = r[:, :3], r[:, 3:7]

    def marker_position(self, i: int) -> np.ndarray:
        return self.reference_position[i].copy()


YoubotWholeBodyTrackingEnv.core_class = WholeBodyCore
