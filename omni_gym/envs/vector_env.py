"""Native batched vector environments on ``mujoco.batch``: N youBots stepped together, no per-env Python loop.

``gymnasium.make_vec("omni_gym/YoubotBaseTracking-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns a :class:`YoubotBaseTrackingVectorEnv` (and likewise for the whole-body env). Sub-environment i
behaves exactly like ``gymnasium.make(id, **kwargs)`` reset with seed s + i: same observations, rewards,
terminations and info (tested to 1e-9). What differs is how the work is done:

- the physics of all N simulations advances in one ``mujoco.batch.Batch.step`` call, on ``nthread``
  threads (default: one per CPU, at most N);
- the action path (clipping, J_b⁺ mapping of eq. 34, the motor envelope and uniform scaling), the sensing
  model (encoders, action delay), the references, errors, rewards and info are array operations over the
  batch;
- per-episode model mismatch (payload, floor and gearbox friction) lives in per-simulation model fields
  (``Batch.expand``; ``Batch.set_const`` after a mass change), motor strengths in arrays.

Two things stay per environment because they are per-environment by definition: the reset (each
sub-env draws its start pose and scenario from its own seeded generator, as the single env does), and,
only when ``obs_noise_std > 0``, the observation noise draw of each step (one ``Generator.normal`` call
per sub-env, so that sub-env i sees the noise the single env with seed s + i sees).

Gymnasium 1.x semantics: ``autoreset_mode`` ``"next_step"`` (default), ``"same_step"`` (``info["final_obs"]``
and ``info["final_info"]``) or ``"disabled"``; ``reset(seed=s)`` seeds sub-env i with s + i (a list of
seeds is taken as is); ``reset(options={"reset_mask": mask})`` resets only some sub-envs; ``info`` is a dict
of arrays with ``_key`` masks; ``single_observation_space`` and ``single_action_space``.
"""

from __future__ import annotations

import abc
import copy
import os
from typing import Any

import gymnasium as gym
import mujoco
import mujoco.batch
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from omni_gym._checks import as_real_array
from omni_gym.envs.base_tracking_v0 import YoubotBaseTrackingEnv
from omni_gym.envs.whole_body_tracking_v0 import YoubotWholeBodyTrackingEnv
from omni_gym.envs.youbot_env import OBS_BOUND, YoubotEnv, add_render_geoms
from omni_gym.plant import YoubotPlant
from omni_gym.tasks import quat_errors, to_heading_frame

__all__ = ["YoubotVectorEnv", "YoubotBaseTrackingVectorEnv", "YoubotWholeBodyTrackingVectorEnv"]

_BAD_WARNINGS = [int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                 int(mujoco.mjtWarning.mjWARN_BADQACC)]
# the three are consecutive: a basic slice, so that one view of the batch's warning counters serves every step
_BAD_SLICE = slice(min(_BAD_WARNINGS), max(_BAD_WARNINGS) + 1)
assert list(range(_BAD_SLICE.start, _BAD_SLICE.stop)) == sorted(_BAD_WARNINGS)
_AUTORESET = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
              "disabled": AutoresetMode.DISABLED}


def _autoreset_mode(mode: Any) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    if mode in _AUTORESET:
        return _AUTORESET[mode]
    raise ValueError(f"unknown autoreset_mode {mode!r}; valid: {', '.join(_AUTORESET)} or a gymnasium AutoresetMode")


class YoubotVectorEnv(VectorEnv, abc.ABC):
    """N sub-environments of one omni_gym env class, stepped as a batch (see the module docstring).

    Args:
        num_envs: number of sub-environments N.
        autoreset_mode: ``"next_step"`` (default), ``"same_step"``, ``"disabled"`` or an ``AutoresetMode``.
        nthread: physics threads (default: ``min(os.cpu_count(), N)``).
        **kwargs: the single environment's keyword arguments (wheel_model, action_mode, weights, model
            mismatch...), checked by building one single environment, the template.
    """

    env_class: type[YoubotEnv]

    def __init__(self, num_envs: int = 1, *, autoreset_mode: Any = "next_step", nthread: int | None = None,
                 **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer ≥ 1, got {num_envs!r}")
        if kwargs.get("render_mode") == "human":
            raise ValueError("the batched vector env renders 'rgb_array' or 'depth_array', not 'human'")
        max_steps = kwargs.pop("max_episode_steps", None)  # as gymnasium.make's TimeLimit, on top of the time
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
                                      or max_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_steps!r}")
        self._max_steps = None if max_steps is None else int(max_steps)
        if nthread is None:
            nthread = min(os.cpu_count() or 1, int(num_envs))
        if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1:
            raise ValueError(f"nthread must be an integer ≥ 1, got {nthread!r}")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.env = env = self.env_class(**kwargs)
        """The template: a single env with the same arguments, whose model, plant and task the batch shares."""
        self.num_envs = n = int(num_envs)
        self.render_mode = env.render_mode
        self.metadata = {"render_modes": ["rgb_array", "depth_array"], "render_fps": env.metadata["render_fps"],
                         "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, n)
        self.action_space = batch_space(env.action_space, n)

        p = self.plant = env.plant
        self.model = p.model
        self.batch = mujoco.batch.Batch(p.model, n, nthread=int(nthread), persistent=True)
        b = self.batch
        self._qpos, self._qvel, self._ctrl, self._time = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
        self._bad_warnings = b.warning[:, _BAD_SLICE, 1]  # a view: it sees every step's counts
        self._all_ids = np.arange(n)
        self._no_restart = np.zeros(n, dtype=bool)
        self._time_tol = 1e-6 * p.dt + 1e-12
        self.dt = env.dt
        self.n_arm = p.n_arm
        self._jb = p.mapping.J_b
        self._jb_t, self._jb_pinv_t = np.ascontiguousarray(p.mapping.J_b.T), np.ascontiguousarray(p.mapping.J_b_pinv.T)
        self._mm = mm = env.mismatch
        self._rngs: list[np.random.Generator | None] = [None] * n

        # per-simulation model fields, only where the scenario can change them
        self._payload_body = p.model.body(f"payload_{mm.payload_location}").id
        self._payload_fields = None
        if mm.payload_mass.high > 0 or any(mm.payload_offset):
            self._payload_fields = (b.expand("body_mass"), b.expand("body_ipos"), b.expand("body_inertia"))
        self._friction = b.expand("geom_friction") if (mm.floor_friction is not None and not p.ideal) else None
        self._dof_friction = None
        if not p.ideal and (mm.wheel_friction.high > 0 or mm.wheel_viscous_friction.high > 0):
            self._dof_friction = (b.expand("dof_frictionloss"), b.expand("dof_damping"))
        self._wheel_strength = np.ones((n, 4))
        self._arm_strength = np.ones((n, self.n_arm))
        self._wheel_coulomb = np.zeros(n)
        self._twist_now = np.zeros((n, 3))  # true body twist at the last observation of each sub-env
        self._any_coulomb = False
        self._wheel_damping = np.full(n, p.params.base.wheel_damping)

        # per-episode state, one row per sub-env
        self._elapsed = np.zeros(n)
        self._delay = np.zeros(n, dtype=int)
        self._steps = np.zeros(n, dtype=int)
        self._delay_len = mm.action_delay[1] + 1
        self._delay_buf = np.zeros((n, self._delay_len, env.action_space.shape[0]))
        self._encoder_prev = None
        if env._encoder_res is not None:
            self._encoder_prev = np.zeros((n, 4 + self.n_arm))
            self._ideal_wheel_angles = np.zeros((n, 4))
        self._last_obs = np.zeros((n, *env.observation_space.shape))
        self._last_info: dict[str, np.ndarray] = {}
        self._mask_names: dict[str, str] = {}
        self._autoreset = np.zeros(n, dtype=bool)
        self._needs_reset = True
        self._renderer = None
        self._render_data = None

    # ------------------------------------------------------------------ gym.vector API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all sub-envs (or those in ``options['reset_mask']``); sub-env i gets seed s + i."""
        n = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the batched env takes only 'reset_mask'")
        if mask is None:
            ids = np.arange(n)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(f"reset_mask must be a bool array of shape ({n},); got {mask.dtype} {mask.shape}")
            ids = np.flatnonzero(mask)
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"reset got {len(seeds)} seeds for {n} sub-environments")
        for i in ids:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        obs, info = self._reset_ids(ids)
        self._autoreset[ids] = False
        self._needs_reset = False
        return obs, info

    def step(self, actions: Any):
        """Step all sub-envs with a batch of actions; autoreset as ``autoreset_mode`` says."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        n = self.num_envs
        a = self._check_actions(actions)
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise gym.error.ResetNeeded(f"sub-environments {np.flatnonzero(self._autoreset).tolist()} are done: "
                                        "with autoreset_mode='disabled', reset them (options={'reset_mask': ...})")
        restart = self._autoreset if self.autoreset_mode == AutoresetMode.NEXT_STEP else self._no_restart
        any_restart = bool(restart.any())
        ids = np.flatnonzero(~restart) if any_restart else self._all_ids
        all_ids = not any_restart

        # delayed actions: sub-env i acts on the action of delay_i steps ago (zeros before that)
        if self._delay_len > 1:
            k = self._steps[ids] % self._delay_len
            self._delay_buf[ids, k] = a[ids]
            back = (self._steps[ids] - self._delay[ids]) % self._delay_len
            delayed = np.where((self._steps[ids] >= self._delay[ids])[:, None], self._delay_buf[ids, back], 0.0)
            a = a.copy()
            a[ids] = delayed
        if all_ids:
            self._steps += 1
            self._elapsed += self.dt
        else:
            self._steps[ids] += 1
            self._elapsed[ids] += self.dt

        applied = self._apply_actions(a)
        t_end = self._time + self.dt
        bad0 = self._bad_warnings.sum(axis=1)
        if ids.size:
            self.batch.step(ids=None if all_ids else ids, nstep=self.env.frame_skip, stage=self._step_stage)
        healthy = (self._bad_warnings.sum(axis=1) == bad0) & (np.abs(self._time - t_end) < self._time_tol)
        truncated = self._elapsed >= self.env.episode_duration - 1e-9

        if self._max_steps is not None:
            truncated |= self._steps >= self._max_steps
        # as the single env: a sub-env whose physics step failed is not observed (no noise drawn, no
        # task state advanced); one observed beyond the observation bound diverged too
        everyone = all_ids and bool(healthy.all())
        seen = ids if everyone else ids[healthy[ids]]
        with np.errstate(all="ignore"):
            obs = self._observe(seen)
        in_bound = np.abs(obs).max(axis=1, initial=0.0) <= OBS_BOUND
        terminated = np.zeros(n, dtype=bool)
        if everyone:
            rewards_seen, info = self._step_info(seen, obs, applied)
        else:
            rewards_seen, info = self._step_info(seen, obs, {k: v[seen] for k, v in applied.items()})
        if everyone and in_bound.all():  # the usual step: every sub-env stepped and observed
            reward, obs_all, diverged = rewards_seen, obs, seen[:0]
            self._last_obs[:] = obs
        else:
            reward = np.zeros(n)
            reward[seen] = rewards_seen
            obs_all = self._last_obs.copy()
            good = seen[in_bound]
            diverged = np.union1d(ids[~healthy[ids]], seen[~in_bound])
            obs_all[good] = obs[in_bound]
            self._last_obs[good] = obs_all[good]
        infos = self._blank_info(info, seen)
        if diverged.size:
            # keep the last finite observation and info; the episode ends here
            for key, arr in infos.items():
                if not key.startswith("_"):
                    if key in self._last_info:
                        arr[diverged] = self._last_info[key][diverged]
                    infos[f"_{key}"][diverged] = True
            for key in ("wheel_torques", "arm_torques", "action_clipped", "torque_scale", "clipped_action"):
                infos[key][diverged] = applied[key][diverged]
            infos["generalized_force"][diverged] = np.concatenate(
                [applied["wheel_torques"][diverged] @ self._jb_t, applied["arm_torques"][diverged]], axis=1)
            for key in self.env._reward_keys:
                infos[key][diverged] = 0.0
            infos["diverged"][diverged] = True
            infos["reward_divergence"][diverged] = -self.env.divergence_penalty
            infos["time"][diverged] = self._elapsed[diverged]
            reward[diverged] = -self.env.divergence_penalty
            terminated[diverged] = True
        truncated &= ~terminated
        if any_restart:
            truncated[restart] = False

        done = terminated | truncated
        if any_restart:  # next-step autoreset: these sub-envs start over instead of stepping
            r = np.flatnonzero(restart)
            self._merge_reset(r, obs_all, infos)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            d = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            for i in d:
                final_obs[i] = obs_all[i].copy()
            final_info = {k: v.copy() for k, v in infos.items() if not k.startswith("_")}
            for k in list(final_info):
                final_info[f"_{k}"] = done.copy()
            self._merge_reset(d, obs_all, infos)
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
        self._autoreset = done.copy()
        # each row is that sub-env's latest healthy (or reset) info: what a divergence next step reports
        # (a copy: the user may change the returned arrays)
        self._last_info = {k: infos[k].copy() for k in info}
        return obs_all, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per sub-environment (``render_mode`` ``"rgb_array"`` or ``"depth_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to gymnasium.make_vec")
            return None
        env = self.env
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            from omni_gym.envs.youbot_env import DEFAULT_CAMERA_CONFIG

            self._render_data = mujoco.MjData(self.model)
            self._renderer = MujocoRenderer(self.model, self._render_data, DEFAULT_CAMERA_CONFIG, env.width,
                                            env.height, camera_name=env.camera_name)
        frames = []
        for i in range(self.num_envs):
            d = self.batch.get_data(i, self._render_data)
            for mocap, pos in zip(env._mocap, [self._marker_position(i)], strict=False):
                d.mocap_pos[mocap] = pos
            mujoco.mj_kinematics(self.model, d)
            add_render_geoms(self._renderer, self.render_mode, env.render_geoms)  # e.g. the reference path
            frames.append(self._renderer.render(self.render_mode))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the renderer and the template env."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.env.close()

    # ------------------------------------------------------------------ resets
    def _merge_reset(self, r: np.ndarray, obs_all: np.ndarray, infos: dict[str, Any]) -> None:
        """Reset sub-envs ``r`` and write their reset observation and info into this step's results."""
        obs_r, info_r = self._reset_ids(r)
        obs_all[r] = obs_r[r]
        for key, arr in info_r.items():
            if key in infos and not key.startswith("_") and key != "scenario":
                infos[key][r] = arr[r]
                infos[f"_{key}"][r] = True
        infos["scenario"], infos["_scenario"] = info_r["scenario"], info_r["_scenario"]

    def _reset_ids(self, ids: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        env, p, mm, n = self.env, self.plant, self._mm, self.num_envs
        noise = env.reset_noise_scale
        scenarios: list[dict[str, Any]] = []
        qpos = np.empty((ids.size, self.model.nq))
        changed_const: list[int] = []
        for row, i in enumerate(ids):
            rng = self._rngs[i]
            pose = rng.uniform(-noise, noise, size=3)
            arm_q = None
            if self.n_arm:
                arm_q = np.asarray(env.params.arm.home_q) + rng.uniform(-noise, noise, size=self.n_arm)
            sc = mm.draw(rng, self.n_arm)
            scenarios.append(sc)
            if self._apply_scenario(i, sc):
                changed_const.append(int(i))
            qpos[row] = p.initial_qpos(pose, arm_q)
            self._delay[i] = sc["action_delay"]
        if changed_const:  # a new mass: recompute the model's constants, as mj_setConst in the single env
            self.batch.set_const(np.asarray(changed_const))
        if ids.size:
            self.batch.reset(ids=ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
            self._qpos[ids] = qpos
            self.batch.forward(ids=ids)
        self._elapsed[ids] = 0.0
        self._steps[ids] = 0
        self._delay_buf[ids] = 0.0
        self._reset_task(ids)
        with np.errstate(all="ignore"):
            obs = self._observe(ids)
        idle = {"wheel_torques": np.zeros((ids.size, 4)), "arm_torques": np.zeros((ids.size, self.n_arm)),
                "action_clipped": np.zeros(ids.size, dtype=bool), "torque_scale": np.ones(ids.size),
                "clipped_action": np.zeros((ids.size, *env.action_space.shape))}
        _, info = self._step_info(ids, obs, idle)
        obs_all = self._last_obs
        obs_all[ids] = obs
        infos = self._blank_info(info, ids)
        if ids.size == n or not self._last_info:
            self._last_info = {k: v.copy() for k, v in infos.items() if not k.startswith("_")}
        else:
            self._last_info = {k: v.copy() for k, v in self._last_info.items() if not k.startswith("_")}
            for key, arr in self._last_info.items():
                if key in infos:
                    arr[ids] = infos[key][ids]
        scenario: dict[str, Any] = {}
        for i, sc in zip(ids, scenarios, strict=True):
            scenario = self._add_info(scenario, sc, int(i))
        infos["scenario"] = scenario
        infos["_scenario"] = np.zeros(n, dtype=bool)
        infos["_scenario"][ids] = True
        return obs_all.copy(), infos

    def _apply_scenario(self, i: int, sc: dict[str, Any]) -> bool:
        """Set sub-env i's drawn mismatch on its simulation; True if its masses changed."""
        p, mm = self.plant, self._mm
        changed = False
        if self._payload_fields is not None:
            mass_f, ipos_f, inertia_f = self._payload_fields
            body = self._payload_body
            mass = max(float(sc["payload_mass"]), 1e-9)
            if not (mass_f[i, body] == mass and np.array_equal(ipos_f[i, body], mm.payload_offset)):
                mass_f[i, body] = mass
                ipos_f[i, body] = mm.payload_offset
                inertia_f[i, body] = 0.4 * mass * 0.05**2  # as YoubotPlant.set_payload
                changed = True
        if self._friction is not None:
            mu = sc["floor_friction"]
            self._friction[i, self.model.geom("floor").id, 0] = mu
            self._friction[i, p._roller_geoms, 0] = mu
        viscous = p.params.base.wheel_damping + sc["wheel_viscous_friction"]
        if self._dof_friction is not None:
            self._dof_friction[0][i, p._wheel_dof] = sc["wheel_friction"]
            self._dof_friction[1][i, p._wheel_dof] = viscous
        self._wheel_coulomb[i], self._wheel_damping[i] = sc["wheel_friction"], viscous
        self._any_coulomb = bool(self._wheel_coulomb.any())
        s = sc["motor_strength"]
        self._wheel_strength[i], self._arm_strength[i] = s[:4], s[4:]
        return changed

    # ------------------------------------------------------------------ action path (vectorised YoubotEnv)
    def _check_actions(self, actions: Any) -> np.ndarray:
        if isinstance(actions, np.ndarray) and actions.dtype in (np.float64, np.float32) \
                and actions.shape == self.action_space.shape:  # the usual input: no conversion checks needed
            a = np.asarray(actions, dtype=np.float64)
        else:
            a = as_real_array(actions, "actions", self.action_space.shape)
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a)).tolist()
            raise ValueError(f"actions have non-finite entries at (env, index) {bad}")
        return a

    def _wheel_speeds(self, qvel: np.ndarray, twist: np.ndarray | None) -> np.ndarray:
        """Wheel speeds (N, 4): J_bᵀ ν of the body twists on the ideal plant, the hinge rates with rollers."""
        if self.plant.ideal:
            return twist @ self._jb
        return qvel[:, self.plant._wheel_dof]

    def _apply_actions(self, action: np.ndarray) -> dict[str, np.ndarray]:
        env, p = self.env, self.plant
        a = np.clip(action, -1.0, 1.0)
        clipped = (a != action).any(axis=1)
        cmd = a * env.action_scale
        # the ideal plant's wheel speeds come from the body twist of the current state, which is the one
        # observed last (every sub-env is observed after each step or reset that it goes through)
        speeds = self._wheel_speeds(self._qvel, self._twist_now)
        lo, hi = p.wheel_torque_envelope(speeds)
        if env.action_mode == "wrench":
            tau = cmd[:, :3] @ self._jb_pinv_t
            # the largest s ≤ 1 with s·τ inside [lo, hi] (hi ≥ 0 ≥ lo: each ratio divides by a nonzero τ)
            ratio = np.divide(hi, tau, out=np.ones_like(tau), where=tau > hi)
            np.divide(lo, tau, out=ratio, where=tau < lo)
            scale = ratio.min(axis=1)
            cut = scale < 1.0
            if cut.any():
                tau = np.where(cut[:, None], tau * scale[:, None], tau)
                clipped |= cut
            arm = cmd[:, 3:]
        else:
            scale = np.ones(self.num_envs)
            tau = cmd[:, :4]
            arm = cmd[:, 4:]
        delivered = tau * self._wheel_strength
        tau = np.clip(delivered, lo, hi)
        clipped |= (tau != delivered).any(axis=1)
        ctrl = self._ctrl
        if p.ideal:
            drive = tau - self._wheel_damping[:, None] * speeds
            if self._any_coulomb:
                drive -= self._wheel_coulomb[:, None] * np.tanh(speeds / 0.01)
            ctrl[:, p._wrench_act] = drive @ self._jb_t
        else:
            ctrl[:, p._wheel_act] = tau
        if self.n_arm:
            lim = p.arm_torque_limits
            ctrl[:, p._arm_act] = np.minimum(np.maximum(arm * self._arm_strength, -lim), lim)
        return {"wheel_torques": tau, "arm_torques": arm, "action_clipped": clipped, "torque_scale": scale,
                "clipped_action": a}

    # ------------------------------------------------------------------ sensing (vectorised YoubotEnv._measure)
    def _measure(self, ids: np.ndarray, planar: np.ndarray, joints: np.ndarray, joint_rates: np.ndarray,
                 wheel_rates: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        env, mm = self.env, self._mm
        start = self._elapsed[ids] == 0
        if env._encoder_res is not None:
            res = env._encoder_res
            if self.plant.ideal:  # integrate J_bᵀ ν, as the single env
                angles = np.where(start[:, None], 0.0, self._ideal_wheel_angles[ids] + wheel_rates * self.dt)
                self._ideal_wheel_angles[ids] = angles
            else:
                angles = self._qpos[ids][:, self.plant._wheel_qpos]
            counts = np.floor(np.concatenate([angles, joints], axis=1) / res) * res
            prev = np.where(start[:, None], counts, self._encoder_prev[ids])
            rates = (counts - prev) / self.dt
            self._encoder_prev[ids] = counts
            wheel_rates, joints = rates[:, :4], counts[:, 4:]
            joint_rates = np.where(start[:, None], joint_rates * 0.0, rates[:, 4:])
            wheel_rates = np.where(start[:, None], wheel_rates * 0.0, wheel_rates)
        if mm.obs_noise_std > 0:
            std, k = mm.obs_noise_std, joints.shape[1]
            # the one per-env loop of the step: each sub-env's noise comes from its own generator
            draws = np.zeros((ids.size, 6 + 2 * k + 4))
            for row, i in enumerate(ids):
                draws[row] = self._rngs[i].normal(0.0, std, 6 + 2 * k + 4)
            planar = planar + draws[:, :6]
            joints = joints + draws[:, 6: 6 + k]
            joint_rates = joint_rates + draws[:, 6 + k: 6 + 2 * k]
            wheel_rates = wheel_rates + draws[:, 6 + 2 * k:]
        return planar, joints, joint_rates, wheel_rates

    def _blank_info(self, info: dict[str, np.ndarray], ids: np.ndarray) -> dict[str, Any]:
        """Info rows for ``ids`` as full (N, ...) arrays with ``_key`` masks."""
        n = self.num_envs
        out: dict[str, Any] = {}
        if ids.size == n:  # every row: the arrays as they are (fresh, owned by this step)
            masks = np.ones((len(info), n), dtype=bool)  # one allocation; each mask is a row of it
            names = self._mask_names
            for row, (key, val) in enumerate(info.items()):
                out[key] = val
                mask_key = names.get(key)
                if mask_key is None:
                    mask_key = names[key] = f"_{key}"
                out[mask_key] = masks[row]
            return out
        mask = np.zeros(n, dtype=bool)
        mask[ids] = True
        for key, val in info.items():
            arr = np.zeros((n, *val.shape[1:]), dtype=val.dtype)
            arr[ids] = val
            out[key] = arr
            out[f"_{key}"] = mask.copy()
        return out

    def _rows(self, arr: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """``arr[ids]``, or ``arr`` itself (no copy) when ``ids`` is every sub-env; read it, do not write."""
        return arr if ids is self._all_ids else arr[ids]

    # ------------------------------------------------------------------ task hooks
    _step_stage = int(mujoco.mjtStage.mjSTAGE_NONE)

    def _reset_task(self, ids: np.ndarray) -> None:
        """Reset the task state of sub-envs ``ids``."""

    @abc.abstractmethod
    def _observe(self, ids: np.ndarray) -> np.ndarray:
        """As the single env's hook, for sub-envs ``ids``."""

    @abc.abstractmethod
    def _step_info(self, ids: np.ndarray, obs: np.ndarray,
                   applied: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """As the single env's hook, for sub-envs ``ids``."""

    @abc.abstractmethod
    def _marker_position(self, i: int) -> np.ndarray:
        """As the single env's hook, for sub-envs ``ids``."""

    def _common_info(self, ids: np.ndarray, pos_err: np.ndarray, ori_err: np.ndarray, planar: np.ndarray,
                     twist: np.ndarray, applied: dict[str, np.ndarray], task_info: dict[str, np.ndarray]
                     ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The reward terms (as each env's ``_task_step``) and the info every task reports: the true base
        pose and twist, the errors, the time, divergence flags, the applied action and generalized force."""
        env, a = self.env, applied["clipped_action"]
        time = self._time[ids]  # a copy (fancy index) or, for every row, copied below
        if ids is self._all_ids:
            time = time.copy()
        w_pos, w_ori = -env.position_weight, -env.orientation_weight
        if env.tracking_reward_start > 0:
            gate = (time >= env.tracking_reward_start).astype(float)
            w_pos, w_ori = w_pos * gate, w_ori * gate
        r_pos, r_ori = w_pos * pos_err, w_ori * ori_err
        r_eff = (a * a).sum(axis=1) * (-env.effort_weight / a.shape[1])
        info = {"base_pose": planar[:, :3].copy(), "base_twist": twist, **task_info,
                "position_error": pos_err, "orientation_error": ori_err, "time": time,
                "reward_position": r_pos, "reward_orientation": r_ori, "reward_effort": r_eff,
                "reward_divergence": np.zeros(ids.size), "diverged": np.zeros(ids.size, dtype=bool)}
        info.update(applied)
        force = np.empty((ids.size, 3 + self.n_arm))
        np.matmul(applied["wheel_torques"], self._jb_t, out=force[:, :3])
        force[:, 3:] = applied["arm_torques"]
        info["generalized_force"] = force
        reward = r_pos + r_ori
        reward += r_eff
        return reward, info


class YoubotBaseTrackingVectorEnv(YoubotVectorEnv):
    """Batched :class:`~omni_gym.envs.base_tracking_v0.YoubotBaseTrackingEnv` (the vehicle, paper §6)."""

    env_class = YoubotBaseTrackingEnv

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        self._stage = np.ones(self.num_envs, dtype=int)
        self._ref = np.zeros((self.num_envs, 9))

    def _reset_task(self, ids: np.ndarray) -> None:
        self._stage[ids] = 1

    def _observe(self, ids: np.ndarray) -> np.ndarray:
        env = self.env
        qvel = self._rows(self._qvel, ids)
        true = self.plant.planar_states(self._rows(self._qpos, ids), qvel)
        twist = YoubotPlant.body_twists(true)
        wheel_rates = self._wheel_speeds(qvel, twist)
        planar, obs_twist = true, twist
        if env._sensing:
            planar, _, _, wheel_rates = self._measure(ids, true, np.zeros((ids.size, 0)), np.zeros((ids.size, 0)),
                                                      wheel_rates)
            obs_twist = YoubotPlant.body_twists(planar)
        stage = self._stage[ids]
        ref = env.task.references(self._time[ids], stage, planar[:, :2])  # the switch sees the measurement
        self._stage[ids] = stage
        self._ref[ids] = ref
        e = self._errors(planar, ref)
        obs = np.empty((ids.size, 28))
        obs[:, 0:6] = planar
        obs[:, 6:9] = obs_twist
        obs[:, 9:13] = wheel_rates
        obs[:, 13:22] = ref
        obs[:, 22:25] = e
        obs[:, 25:28] = planar[:, 3:6] - ref[:, 3:6]
        self._true, self._true_twist = true, twist
        self._twist_now[ids] = twist
        self._err = self._errors(true, ref) if env._sensing else e
        return obs

    @staticmethod
    def _errors(planar: np.ndarray, ref: np.ndarray) -> np.ndarray:
        e = planar[:, :3] - ref[:, :3]
        two_pi = 2 * np.pi
        e[:, 2] = e[:, 2] - two_pi * np.round(e[:, 2] / two_pi)  # wrap_angle (math.remainder)
        return e

    def _step_info(self, ids, obs, applied):
        e = self._err
        task_info = {"reference": self._ref[ids, :3].copy(), "stage": self._stage[ids].copy()}
        return self._common_info(ids, np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2]), self._true, self._true_twist,
                                 applied, task_info)

    def _marker_position(self, i: int) -> np.ndarray:
        return np.array([self._ref[i, 0], self._ref[i, 1], 0.01])


class YoubotWholeBodyTrackingVectorEnv(YoubotVectorEnv):
    """Batched :class:`~omni_gym.envs.whole_body_tracking_v0.YoubotWholeBodyTrackingEnv` (paper §5)."""

    env_class = YoubotWholeBodyTrackingEnv
    _step_stage = int(mujoco.mjtStage.mjSTAGE_VEL)  # site poses and body velocities of the new state

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        b, m = self.batch, self.model
        self._site_xpos, self._site_xquat = b.bind("site_xpos"), b.bind("site_xquat")
        self._cvel, self._subtree_com = b.bind("cvel"), b.bind("subtree_com")
        self._site = self.plant._ee_site
        self._site_body = int(m.site_bodyid[self._site])
        self._site_root = int(m.body_rootid[self._site_body])
        self._ref_pos = np.zeros((self.num_envs, 3))
        self._n_obs = self.single_observation_space.shape[0]
        self._scratch = None
        if self.env._sensing:
            # forward kinematics of the measured state, on a copy of the model without contacts
            scratch_model = copy.copy(m)
            scratch_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
            self._scratch_model = scratch_model
            self._scratch = mujoco.batch.Batch(scratch_model, self.num_envs, nthread=self.batch.nthread)
            self._scratch_fields = tuple(self._scratch.bind(f) for f in
                                         ("qpos", "qvel", "site_xpos", "site_xquat", "cvel", "subtree_com"))

    def _ee_state(self, ids: np.ndarray, site_xpos, site_xquat, cvel, subtree_com):
        """End-effector position, quaternion (w ≥ 0) and velocity (linear, angular; world frame)."""
        pos = site_xpos[ids, self._site]
        quat = site_xquat[ids, self._site]  # (a copy: fancy index)
        flip = quat[:, 0] < 0
        if flip.any():
            quat[flip] *= -1.0
        v = cvel[ids, self._site_body]  # (angular, linear) at the subtree centre of mass of the root
        r = pos - subtree_com[ids, self._site_root]
        vel = np.empty((ids.size, 6))
        vel[:, 3:] = v[:, :3]
        wx, wy, wz, rx, ry, rz = v[:, 0], v[:, 1], v[:, 2], r[:, 0], r[:, 1], r[:, 2]
        vel[:, 0] = wy * rz - wz * ry  # ω × r (np.cross costs ~10× these six lines on small batches)
        vel[:, 1] = wz * rx - wx * rz
        vel[:, 2] = wx * ry - wy * rx
        vel[:, :3] += v[:, 3:]
        return pos, quat, vel

    def _measured_ee(self, ids: np.ndarray, planar: np.ndarray, joints: np.ndarray, joint_rates: np.ndarray):
        p = self.plant
        qpos_f, qvel_f, xpos_f, xquat_f, cvel_f, com_f = self._scratch_fields
        qpos, qvel = self._qpos[ids].copy(), self._qvel[ids].copy()
        a, b = p._base_qpos, p._base_dof
        if p.ideal:
            qpos[:, a: a + 3] = planar[:, :3]
            qvel[:, b: b + 3] = planar[:, 3:6]
        else:
            qpos[:, a: a + 2] = planar[:, :2]
            qpos[:, a + 3: a + 7] = np.stack([np.cos(planar[:, 2] / 2), np.zeros(ids.size), np.zeros(ids.size),
                                              np.sin(planar[:, 2] / 2)], axis=1)
            qvel[:, b: b + 2] = planar[:, 3:5]  # (z velocity stays the true one, as the single env)
            qvel[:, b + 3: b + 5] = 0.0
            qvel[:, b + 5] = planar[:, 5]
        qpos[:, p._arm_qpos] = joints
        qvel[:, p._arm_dof] = joint_rates
        qpos_f[ids], qvel_f[ids] = qpos, qvel
        self._scratch.forward(ids=ids, stage=int(mujoco.mjtStage.mjSTAGE_VEL))
        return self._ee_state(ids, xpos_f, xquat_f, cvel_f, com_f)

    def _observe(self, ids: np.ndarray) -> np.ndarray:
        env, p = self.env, self.plant
        qpos, qvel = self._rows(self._qpos, ids), self._rows(self._qvel, ids)
        true_planar = p.planar_states(qpos, qvel)
        true_twist = YoubotPlant.body_twists(true_planar)
        joints, joint_rates = qpos[:, p._arm_qpos], qvel[:, p._arm_dof]
        wheel_rates = self._wheel_speeds(qvel, true_twist)
        planar, twist = true_planar, true_twist
        if env._sensing:
            planar, joints, joint_rates, wheel_rates = self._measure(ids, true_planar, joints, joint_rates,
                                                                     wheel_rates)
            twist = YoubotPlant.body_twists(planar)
        true_ee = self._ee_state(ids, self._site_xpos, self._site_xquat, self._cvel, self._subtree_com)
        ee_pos, ee_quat, ee_vel = self._measured_ee(ids, planar, joints, joint_rates) if env._sensing else true_ee
        ref_pos, ref_quat, ref_vel, ref_acc, stage = env.task.references(self._time[ids])
        e_pos = ee_pos - ref_pos
        e_ori = quat_errors(ee_quat, ref_quat)
        o = np.empty((ids.size, self._n_obs))
        o[:, 0:3] = planar[:, :3]
        o[:, 3:8] = joints
        o[:, 8:11] = planar[:, 3:6]
        o[:, 11:16] = joint_rates
        o[:, 16:19] = twist
        o[:, 19:23] = wheel_rates
        o[:, 23:26] = ee_pos
        o[:, 26:30] = ee_quat
        o[:, 30:36] = ee_vel
        o[:, 36:39] = ref_pos
        o[:, 39:43] = ref_quat
        o[:, 43:49] = ref_vel
        o[:, 49:55] = ref_acc
        o[:, 55:58] = e_pos
        o[:, 58:61] = e_ori
        o[:, 61:67] = ee_vel - ref_vel
        if env.include_base_frame_errors:  # the four error 3-vectors, turned by −ψ, as the single env
            o[:, 67:79] = to_heading_frame(o[:, 55:67].reshape(-1, 4, 3), planar[:, 2:3]).reshape(-1, 12)
        if env._preview_at is not None:  # the pose errors against the reference h s ahead, as the single env
            k = env._preview_at
            ahead_pos, ahead_quat = env.task.references(self._time[ids] + env.reference_preview)[:2]
            o[:, k: k + 3] = ee_pos - ahead_pos
            o[:, k + 3: k + 6] = quat_errors(ee_quat, ahead_quat)
            if env.include_base_frame_errors:
                o[:, k + 6: k + 12] = to_heading_frame(o[:, k: k + 6].reshape(-1, 2, 3),
                                                       planar[:, 2:3]).reshape(-1, 6)
        self._ref_pos[ids] = ref_pos
        self._stage_now = stage
        self._true_planar, self._true_twist = true_planar, true_twist
        self._twist_now[ids] = true_twist
        if env._sensing:
            self._ee = (true_ee[0], true_ee[1])
            self._e_pos, self._e_ori = true_ee[0] - ref_pos, quat_errors(true_ee[1], ref_quat)
        else:
            self._ee = (ee_pos, ee_quat)
            self._e_pos, self._e_ori = e_pos, e_ori
        return o

    def _step_info(self, ids, obs, applied):
        pos_err = np.sqrt((self._e_pos * self._e_pos).sum(axis=1))
        ori_err = np.sqrt((self._e_ori * self._e_ori).sum(axis=1))
        task_info = {"ee_position": self._ee[0].copy(), "ee_quat": self._ee[1].copy(),
                     "reference": self._ref_pos[ids].copy(), "stage": self._stage_now.copy()}
        return self._common_info(ids, pos_err, ori_err, self._true_planar, self._true_twist, applied, task_info)

    def _marker_position(self, i: int) -> np.ndarray:
        return self._ref_pos[i].copy()
