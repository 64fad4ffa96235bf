"""Native batched vector environments on ``mujoco.batch``: N youBots stepped together, no per-env Python loop.

``gymnasium.make_vec("omni_gym/YoubotBaseTracking-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns a :class:`YoubotBaseTrackingVectorEnv` (and likewise for the whole-body env). Sub-environment i
behaves like ``gymnasium.make(id, **kwargs)`` reset with seed s + i: both run the same env core
(:mod:`omni_gym.envs.core`, N rows here, one there), so the observations, rewards, terminations and
info are the same. The physics of all N simulations advances in one ``mujoco.batch.Batch.step`` call,
on ``nthread`` threads (default: one per CPU, at most N). This module adds only what a vector env is:

- Gymnasium 1.x semantics: ``autoreset_mode`` ``"next_step"`` (default), ``"same_step"``
  (``info["final_obs"]`` and ``info["final_info"]``) or ``"disabled"``;
- ``reset(seed=s)`` seeds sub-env i with s + i (a list of seeds is taken as is);
  ``reset(options={"reset_mask": mask})`` resets only some sub-envs;
- ``info`` as a dict of arrays with ``_key`` masks; ``single_observation_space`` and ``single_action_space``.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from omni_gym.envs.base_tracking_v0 import BaseTrackingCore
from omni_gym.envs.core import YoubotCore, core_attribute
from omni_gym.envs.whole_body_tracking_v0 import WholeBodyCore
from omni_gym.envs.youbot_env import DEFAULT_CAMERA_CONFIG, add_render_geoms, check_render_args, check_render_mode

__all__ = ["YoubotVectorEnv", "YoubotBaseTrackingVectorEnv", "YoubotWholeBodyTrackingVectorEnv"]

_AUTORESET = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
              "disabled": AutoresetMode.DISABLED}


def _autoreset_mode(mode: Any) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    if mode in _AUTORESET:
        return _AUTORESET[mode]
    raise ValueError(f"unknown autoreset_mode {mode!r}; valid: {', '.join(_AUTORESET)} or a gymnasium AutoresetMode")


class YoubotVectorEnv(VectorEnv):
    """N sub-environments of one omni_gym env, its ``core_class`` with N rows (see the module docstring).

    Args:
        num_envs: number of sub-environments N.
        autoreset_mode: ``"next_step"`` (default), ``"same_step"``, ``"disabled"`` or an ``AutoresetMode``.
        nthread: physics threads (default: ``min(os.cpu_count(), N)``).
        max_episode_steps: truncate after this many steps too (as ``gymnasium.make``'s TimeLimit).
        render_mode, width, height, camera_name: ``"rgb_array"`` or ``"depth_array"`` frames of each sub-env.
        **kwargs: the single environment's keyword arguments (wheel_model, action_mode, weights, model
            mismatch...), checked by the core.

    Attributes of the core that are not the vector env's own (``plant``, ``params``, ``dt``,
    ``observation_structure``, ``action_scale``...) read through.
    """

    core_class: type[YoubotCore]

    def __init__(self, num_envs: int = 1, *, autoreset_mode: Any = "next_step", nthread: int | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None, width: int = 640,
                 height: int = 480, camera_name: str | None = "track", **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer ≥ 1, got {num_envs!r}")
        if render_mode == "human":
            raise ValueError("the batched vector env renders 'rgb_array' or 'depth_array', not 'human'")
        check_render_mode(render_mode, ("rgb_array", "depth_array"))
        if nthread is None:
            nthread = min(os.cpu_count() or 1, int(num_envs))
        if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1:
            raise ValueError(f"nthread must be an integer ≥ 1, got {nthread!r}")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.num_envs = n = int(num_envs)
        self.core = core = self.core_class(n, backend="batch", nthread=int(nthread),
                                           max_episode_steps=max_episode_steps, **kwargs)
        self.model = core.model
        check_render_args(width, height, camera_name, core.model)
        self.render_mode, self.width, self.height, self.camera_name = render_mode, width, height, camera_name
        self.metadata = {"render_modes": ["rgb_array", "depth_array"],
                         "render_fps": max(1, int(round(1.0 / core.dt))), "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = core.observation_space
        self.single_action_space = core.action_space
        self.observation_space = batch_space(core.observation_space, n)
        self.action_space = batch_space(core.action_space, n)
        self._mask_names: dict[tuple[str, ...], list[str]] = {}  # the info's keys → their masks' names
        self._autoreset = np.zeros(n, dtype=bool)
        self._needs_reset = True
        self._renderer = None
        self._render_data = None

    def __getattr__(self, name: str) -> Any:
        return core_attribute(self, name)

    @property
    def batch(self) -> mujoco.batch.Batch:
        """The ``mujoco.batch.Batch`` of the N simulations."""
        return self.core.physics.batch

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
        rngs = self.core.rngs
        for i in ids:
            if seeds[i] is not None or rngs[i] is None:
                rngs[i], _ = seeding.np_random(seeds[i])
        obs, info = self.core.reset(ids)
        infos = self._masked(info, ids)
        self._add_scenarios(infos, ids)
        self._autoreset[ids] = False
        self._needs_reset = False
        return obs, infos

    def step(self, actions: Any):
        """Step all sub-envs with a batch of actions; autoreset as ``autoreset_mode`` says."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = self.core.check_actions(actions)
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise gym.error.ResetNeeded(f"sub-environments {np.flatnonzero(self._autoreset).tolist()} are done: "
                                        "with autoreset_mode='disabled', reset them (options={'reset_mask': ...})")
        restart = self._autoreset if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if restart is not None and not restart.any():
            restart = None
        ids = None if restart is None else np.flatnonzero(~restart)
        obs, reward, terminated, truncated, _ = self.core.step(a, ids)
        infos = self._masked(self.core.info.copy(), self.core.all_rows if ids is None else ids)
        if restart is not None:  # next-step autoreset: these sub-envs start over instead of stepping
            self._merge_reset(np.flatnonzero(restart), obs, infos)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            d = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in d:
                final_obs[i] = obs[i].copy()
            final_info = {k: v.copy() for k, v in infos.items() if not k.startswith("_")}
            for k in list(final_info):
                final_info[f"_{k}"] = done.copy()
            self._merge_reset(d, obs, infos)
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
        self._autoreset = done.copy()
        return obs, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per sub-environment (``render_mode`` ``"rgb_array"`` or ``"depth_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to gymnasium.make_vec")
            return None
        core = self.core
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._render_data = mujoco.MjData(self.model)
            self._renderer = MujocoRenderer(self.model, self._render_data, DEFAULT_CAMERA_CONFIG, self.width,
                                            self.height, camera_name=self.camera_name)
        mocap = self.model.body("ref_0").mocapid[0]
        frames = []
        for i in range(self.num_envs):
            d = core.physics.get_data(i, self._render_data)
            d.mocap_pos[mocap] = core.marker_position(i)
            mujoco.mj_kinematics(self.model, d)
            add_render_geoms(self._renderer, self.render_mode, self.render_geoms)  # e.g. the reference path
            frames.append(self._renderer.render(self.render_mode))
        return tuple(frames)

    render_geoms: tuple[dict[str, Any], ...] = ()
    """Visual-only geoms drawn in every frame (as :attr:`omni_gym.envs.youbot_env.YoubotEnv.render_geoms`)."""

    def close_extras(self, **kwargs: Any) -> None:
        """Close the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ info
    def _merge_reset(self, r: np.ndarray, obs: np.ndarray, infos: dict[str, Any]) -> None:
        """Reset sub-envs ``r`` and write their reset observation and info into this step's results."""
        obs_r, info_r = self.core.reset(r)
        obs[r] = obs_r[r]
        for key, arr in info_r.items():
            if key in infos:
                infos[key][r] = arr
                infos[f"_{key}"][r] = True
        self._add_scenarios(infos, r)

    def _add_scenarios(self, infos: dict[str, Any], ids: np.ndarray) -> None:
        """``info["scenario"]``: the mismatch drawn by the sub-envs ``ids`` just reset (Gymnasium's nested info)."""
        scenario: dict[str, Any] = {}
        for i in ids:
            scenario = self._add_info(scenario, self.core.scenarios[i], int(i))
        infos["scenario"] = scenario
        infos["_scenario"] = np.zeros(self.num_envs, dtype=bool)
        infos["_scenario"][ids] = True

    def _masked(self, info: dict[str, np.ndarray], ids: np.ndarray) -> dict[str, Any]:
        """Info as (N, ...) arrays with ``_key`` masks, true in rows ``ids``; ``info`` (a fresh dict of fresh
        arrays) holds either every row (the core's step), and then gets the masks itself, or only rows
        ``ids`` (its reset)."""
        n = self.num_envs
        out: dict[str, Any] = {}
        if ids.size == n:  # every row: the dict and its arrays as they are (fresh, owned by this step)
            keys = tuple(info)
            names = self._mask_names.get(keys)
            if names is None:
                names = self._mask_names[keys] = [f"_{key}" for key in keys]
            masks = np.ones((len(keys), n), dtype=bool)  # one allocation; each mask is a row of it
            info.update(zip(names, masks, strict=True))
            return info
        mask = np.zeros(n, dtype=bool)
        mask[ids] = True
        for key, val in info.items():
            if val.shape[0] == n:
                arr = val
            else:
                arr = np.zeros((n, *val.shape[1:]), dtype=val.dtype)
                arr[ids] = val
            out[key] = arr
            out[f"_{key}"] = mask.copy()
        return out


class YoubotBaseTrackingVectorEnv(YoubotVectorEnv):
    """Batched :class:`~omni_gym.envs.base_tracking_v0.YoubotBaseTrackingEnv` (the vehicle, paper §6)."""

    core_class = BaseTrackingCore


class YoubotWholeBodyTrackingVectorEnv(YoubotVectorEnv):
    """Batched :class:`~omni_gym.envs.whole_body_tracking_v0.YoubotWholeBodyTrackingEnv` (paper §5)."""

    core_class = WholeBodyCore
