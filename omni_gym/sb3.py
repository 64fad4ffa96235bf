"""Stable-Baselines3 on the native batched env: a ``VecEnv`` adapter over a Gymnasium ``VectorEnv``.

    import gymnasium as gym
    from stable_baselines3 import PPO
    from omni_gym.sb3 import SB3VecEnv

    venv = gym.make_vec("omni_gym/YoubotBaseTracking-v0", num_envs=16,
                        vectorization_mode="vector_entry_point", autoreset_mode="same_step")
    model = PPO("MlpPolicy", SB3VecEnv(venv)).learn(100_000)

SB3's VecEnv resets a finished sub-env within the step and hands the last observation over in
``infos[i]["terminal_observation"]``, with ``infos[i]["TimeLimit.truncated"]`` for a time limit: that is
Gymnasium's ``autoreset_mode="same_step"``, which the adapter requires. SB3's wrappers (``VecNormalize``,
``VecMonitor``) go on top. Needs ``stable-baselines3`` (the ``train`` extra).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """SB3's ``VecEnv`` API over a Gymnasium vector env with same-step autoreset.

    Args:
        venv: the vector env (e.g. omni_gym's batched env, or a :class:`~omni_gym.wrappers.ResidualVectorWrapper`
            of one), with ``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``.
        info_keys: scalar entries of the vector info copied into each sub-env's info dict every step
            (e.g. ``("position_error",)``). Empty by default: building N dicts per step costs time, and
            SB3 itself needs only the terminal observation.
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Sequence[str] = ()) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with autoreset_mode='same_step'; this one has {mode}. "
                             "Create it with gymnasium.make_vec(..., vectorization_mode='vector_entry_point', "
                             "autoreset_mode='same_step')")
        self.venv = venv  # before VecEnv.__init__, which asks get_attr("render_mode")
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.info_keys = tuple(info_keys)
        self.render_mode = getattr(venv, "render_mode", None)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seeds and options SB3 set), return the observations."""
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        if any(o != self._options[0] for o in self._options):
            raise ValueError("SB3VecEnv passes one options dict to all sub-envs; got different ones")
        obs, info = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = self._split(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step the vector env: observations, float32 rewards, dones and one info dict per sub-env."""
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = self._split(info)
        if dones.any():
            # as SB3's DummyVecEnv: a finished sub-env's info is its last step's; the reset's goes to reset_infos
            final_obs, final = info["final_obs"], self._split(info["final_info"], required=False)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = infos[i]
                infos[i] = final[i]
                infos[i]["terminal_observation"] = final_obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def _split(self, info: dict[str, Any], required: bool = True) -> list[dict[str, Any]]:
        """Per-sub-env dicts of ``info_keys``; a missing key is an error unless not ``required`` (the
        finished episodes' ``final_info`` carries only what the env reports at an episode's end)."""
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key in self.info_keys:
            if key not in info:
                if not required:
                    continue
                raise KeyError(f"info has no {key!r}; it has {sorted(k for k in info if not k.startswith('_'))}")
            values, mask = info[key], info.get(f"_{key}", np.ones(self.num_envs, dtype=bool))
            for i in np.flatnonzero(mask):
                v = values[i]
                out[i][key] = v.item() if np.ndim(v) == 0 and hasattr(v, "item") else np.array(v, copy=True)
        return out

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The first sub-env's frame (or None without a render_mode)."""
        frames = self.venv.render()
        return None if frames is None else np.asarray(frames[0])

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per sub-env."""
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    # every sub-env is built from the same arguments: its attributes are the batched env's
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the batched env (its core's), once per requested sub-env."""
        value = getattr(self.venv.unwrapped, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Not supported: the sub-envs share one set of arguments."""
        raise NotImplementedError("the batched env's sub-environments share one set of arguments: set_attr is "
                                  "not supported")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Not supported: there are no per-sub-env objects."""
        raise NotImplementedError("the batched env has no per-sub-env objects to call methods on")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Always False: the batched env has no per-sub-env Gymnasium wrappers."""
        return [False for _ in self._get_indices(indices)]
