"""RLlib on the native batched env: an env creator for RLlib's current API stack (env runners).

    from ray.rllib.algorithms.ppo import PPOConfig
    from omni_gym.rllib import register

    name = register()  # "omni_gym_residual", in RLlib's registry
    config = (PPOConfig()
              .environment(name, env_config={"env_id": "omni_gym/YoubotBaseTracking-v0", "scenario": "all",
                                             "wrapper_kwargs": {"alpha": 1.0}})
              .env_runners(num_env_runners=2, num_envs_per_env_runner=8,
                           gym_env_vectorize_mode="vector_entry_point"))
    algo = config.build_algo()

Each env runner builds one omni_gym vector env of ``num_envs_per_env_runner`` robots on ``mujoco.batch``
(``gym_env_vectorize_mode="vector_entry_point"``: RLlib then does not vectorize single envs itself), with
Gymnasium's next-step autoreset that RLlib expects, and :class:`~omni_gym.wrappers.ResidualVectorWrapper`
on top (one batched baseline call per step; ``residual: False`` in ``env_config`` for a policy from
scratch). ``env_config`` keys: ``env_id`` (required), ``env_kwargs``, ``scenario`` (a name or YAML path,
default ``nominal``), ``residual`` (default True) and ``wrapper_kwargs``.

RLlib is not a dependency of omni_gym. Its ``rllib`` extra pins gymnasium 1.2.2; omni_gym's ``ray`` extra
installs Ray Tune and RLlib's other requirements instead and runs RLlib on the gymnasium that omni_gym
uses (``tests/test_rllib.py``). ``baselines.train_rllib`` is a recipe.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from omni_gym.config import load_scenario
from omni_gym.wrappers import ResidualVectorWrapper

__all__ = ["ENV_CONFIG_KEYS", "make_vector_env", "register"]

ENV_CONFIG_KEYS = ("env_id", "env_kwargs", "scenario", "residual", "wrapper_kwargs", "num_envs")
"""What ``env_config`` may hold (``num_envs`` is RLlib's: it adds it for each env runner)."""


def make_vector_env(env_config: dict[str, Any]) -> gym.vector.VectorEnv:
    """The vector env of one env runner (see the module docstring); unknown keys are an error naming them."""
    config = dict(env_config)
    unknown = sorted(set(config) - set(ENV_CONFIG_KEYS))
    if unknown:
        raise ValueError(f"unknown env_config keys {unknown}; valid: {', '.join(ENV_CONFIG_KEYS)}")
    if "env_id" not in config:
        raise ValueError("env_config needs env_id (an omni_gym env id)")
    env_id = config["env_id"]
    venv = gym.make_vec(env_id, num_envs=int(config.get("num_envs", 1)), vectorization_mode="vector_entry_point",
                        autoreset_mode="next_step", **config.get("env_kwargs", {}),
                        **load_scenario(config.get("scenario", "nominal"), env_id))
    residual = config.get("residual", True)
    return ResidualVectorWrapper(venv, baseline=None if residual else "none", **config.get("wrapper_kwargs", {}))


def register(name: str = "omni_gym_residual") -> str:
    """Register :func:`make_vector_env` with RLlib (``ray.tune.register_env``) as ``name``; returns it."""
    from ray.tune.registry import register_env

    register_env(name, make_vector_env)
    return name
