"""The shipped residual policies, as package data: load one by env id (needs the ``train`` extra).

    import omni_gym.pretrained

    shipped = omni_gym.pretrained.load("omni_gym/YoubotBaseTracking-v0")
    env = shipped.make_env(scenario="all")   # the env as the policy was trained on, with its residual wrapper
    obs, info = env.reset(seed=0)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(shipped.predict(obs))

Each folder here is a run of ``baselines.train`` in the safe format (``policy.npz``, ``normalizer.npz``:
:mod:`omni_gym.policy_files`, nothing is unpickled) with its ``config.yaml``. The shipped policy of each env
is named on a ``shipped: <env id>: <folder>`` line of this folder's ``README.md``, which also holds how
each policy was trained and chosen. ``load`` takes an env id (its shipped policy) or a folder name (any
of :func:`names`, e.g. the policies as trained, without the residual authority).

The action ``predict`` returns is the residual the wrapper of ``make_env`` adds to the paper's controller
(a = clip(b + α·g·r, −1, 1)); the wrapper also applies the policy's residual authority and shows the
policy the observation keys it was trained on.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from omni_gym.config import ConfigError, load_yaml
from omni_gym.policy_files import Normalizer, build_policy, load_normalizer, load_policy_arrays, load_weights

__all__ = ["FOLDER", "Pretrained", "load", "names", "shipped"]

FOLDER = Path(__file__).resolve().parent
"""Where the shipped policies are (package data)."""


def names() -> list[str]:
    """The policy folders here (the shipped ones and the ones kept for comparison)."""
    return sorted(p.name for p in FOLDER.iterdir() if (p / "policy.npz").is_file())


def shipped(readme: Path = FOLDER / "README.md") -> dict[str, Path]:
    """The shipped policy folder of each env, from the ``shipped: <env id>: <folder>`` lines of ``readme``.
    Raises ConfigError naming the line for an unknown env id, a second line for one env, or a folder
    without ``policy.npz``."""
    import omni_gym

    if not readme.is_file():
        raise ConfigError(f"no {readme}: it names the shipped policies")
    out: dict[str, Path] = {}
    for n, line in enumerate(readme.read_text().splitlines(), 1):
        m = re.fullmatch(r"\s*shipped:\s*(\S+):\s*(\S+)\s*", line.strip("`"))
        if not m:
            continue
        env_id, name = m.groups()
        if env_id not in omni_gym.ENV_IDS:
            raise ConfigError(f"{readme}:{n}: unknown env id {env_id!r}; valid: {', '.join(omni_gym.ENV_IDS)}")
        if env_id in out:
            raise ConfigError(f"{readme}:{n}: a second shipped policy for {env_id}")
        folder = readme.parent / name
        if not (folder / "policy.npz").is_file():
            raise ConfigError(f"{readme}:{n}: no policy.npz in {folder}")
        out[env_id] = folder
    return out


@dataclass
class Pretrained:
    """A shipped policy: its network, observation statistics and the settings it was trained with."""

    env_id: str
    folder: Path
    config: dict[str, Any]
    """The run's ``config.yaml`` (``env_kwargs``, ``wrapper_kwargs``, ``scenario`` it trained on, ...)."""
    policy: Any
    """SB3's policy network, in evaluation mode."""
    normalizer: Normalizer | None
    num_timesteps: int

    @property
    def wrapper_kwargs(self) -> dict[str, Any]:
        """The residual wrapper's arguments as the policy acts (the imitation expert left out)."""
        return {k: v for k, v in self.config.get("wrapper_kwargs", {}).items() if k != "expert"}

    def make_env(self, **env_kwargs: Any) -> gym.Env:
        """The env stack the policy acts in: the env with the run's ``env_kwargs`` (``env_kwargs`` here
        replace or add to them, e.g. ``scenario="all"``, ``render_mode="rgb_array"``) and the residual
        wrapper with the run's options."""
        from omni_gym.wrappers import ResidualWrapper

        env = gym.make(self.env_id, **{**self.config.get("env_kwargs", {}), **env_kwargs})
        return ResidualWrapper(env, baseline=None if self.config.get("residual", True) else "none",
                               **self.wrapper_kwargs)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The residual action of the wrapped env's observation (deterministic)."""
        if self.normalizer is not None:
            obs = self.normalizer.normalize(obs)
        return self.policy.predict(obs, deterministic=True)[0]

    __call__ = predict


def load(env_id_or_name: str) -> Pretrained:
    """The shipped policy of an env id, or the policy folder of that name (:func:`names`). Needs
    stable-baselines3 and torch (``pip install "omni_gym[train]"``) to build the network."""
    import omni_gym

    if env_id_or_name in omni_gym.ENV_IDS:
        table = shipped()
        if env_id_or_name not in table:
            raise ConfigError(f"no shipped policy for {env_id_or_name}")
        folder = table[env_id_or_name]
    elif env_id_or_name in names():
        folder = FOLDER / env_id_or_name
    else:
        raise ConfigError(f"no shipped policy {env_id_or_name!r}; env ids: {', '.join(omni_gym.ENV_IDS)}; "
                          f"folders: {', '.join(names())}")
    config = load_yaml(folder / "config.yaml")
    env_id, algo = config.get("env_id"), config.get("algo")
    if env_id not in omni_gym.ENV_IDS or algo not in ("ppo", "sac", "td3"):
        raise ConfigError(f"{folder / 'config.yaml'}: not a training run's config (env_id {env_id!r}, algo {algo!r})")
    header, arrays = load_policy_arrays(folder / "policy.npz")
    found = Pretrained(env_id, folder, config, None, None, int(header.get("num_timesteps", 0)))
    env = found.make_env()
    found.policy = build_policy(algo, config.get("policy_kwargs", {}), config.get("hyperparams", {}),
                                env.observation_space, env.action_space)
    env.close()
    load_weights(found.policy, arrays, folder / "policy.npz", f"{env_id}'s observations with this run's wrapper")
    if config.get("normalize", True):
        found.normalizer = load_normalizer(folder / "normalizer.npz")
    return found
