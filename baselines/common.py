"""Pieces the training and evaluation scripts share: env construction, seeds, loading a trained run."""

from __future__ import annotations

import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import omni_gym
from omni_gym.config import ConfigError, TrainConfig, load_scenario, load_train_config
from omni_gym.wrappers import ResidualWrapper

TRAIN_SEED_LIMIT = 1_000_000
"""Training env seeds are below this; evaluation seeds start at EVAL_SEED_BASE, so they never meet."""
EVAL_SEED_BASE = 1_000_000


def make_env(env_id: str, env_kwargs: dict[str, Any], scenario: str | dict[str, Any], residual: bool,
             wrapper_kwargs: dict[str, Any], monitor: bool = True) -> gym.Env:
    """The whole wrapper stack: omni_gym env (+ scenario) → Monitor → ResidualWrapper. ``scenario`` is a
    scenario name or path, or its mismatch arguments already resolved (a dict, as ``load_scenario`` gives)."""
    mismatch = scenario if isinstance(scenario, dict) else load_scenario(scenario, env_id)
    env = gym.make(env_id, **env_kwargs, **mismatch)
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env)
    return ResidualWrapper(env, baseline=None if residual else "none", **wrapper_kwargs)


def acting_wrapper_kwargs(wrapper_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The wrapper kwargs of a policy that only acts (evaluation, videos): without ``expert``, whose
    labels only the imitation stage reads and which would cost a second controller call per step."""
    return {k: v for k, v in wrapper_kwargs.items() if k != "expert"}


def make_native_vec_env(env_id: str, env_kwargs: dict[str, Any], scenario: str, residual: bool,
                        wrapper_kwargs: dict[str, Any], n_envs: int):
    """The same stack on omni_gym's batched env, for SB3: batched env (same-step autoreset, + scenario)
    → ResidualVectorWrapper → SB3VecEnv → VecMonitor."""
    from stable_baselines3.common.vec_env import VecMonitor

    from omni_gym.sb3 import SB3VecEnv
    from omni_gym.wrappers import ResidualVectorWrapper

    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                        **env_kwargs, **load_scenario(scenario, env_id))
    venv = ResidualVectorWrapper(venv, baseline=None if residual else "none", **wrapper_kwargs)
    keys = ("expert_residual",) if wrapper_kwargs.get("expert") is not None else ()  # the imitation stage's labels
    return VecMonitor(SB3VecEnv(venv, info_keys=keys))


@dataclass
class TrainedRun:
    """A trained policy as saved by ``baselines.train``: the SB3 model, its config, its normaliser."""

    path: Path
    config: TrainConfig
    model: Any
    obs_rms: Any | None
    clip_obs: float

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        eps = 1e-8
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + eps), -self.clip_obs, self.clip_obs)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return action


def run_files(path: str | Path) -> tuple[Path, Path, Path]:
    """(model, normaliser, run folder) of a trained policy's path, which is one of

    - a run folder: its ``model.zip``, ``vecnormalize.pkl`` and itself;
    - a checkpoint ``rl_model_<N>_steps.zip``: the ``rl_model_vecnormalize_<N>_steps.pkl`` saved with it
      (or, where that is not beside it, a ``vecnormalize.pkl``), and as run folder the one holding
      ``checkpoints/`` if it sits in one (whose ``config.yaml`` describes it), else its own folder;
    - any other model ``.zip``: the ``vecnormalize.pkl`` and the folder beside it.

    Nothing is checked here; the files may be missing."""
    path = Path(path)
    if path.is_dir():
        return path / "model.zip", path / "vecnormalize.pkl", path
    m = re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name)
    if m:
        run = path.parent.parent if path.parent.name == "checkpoints" else path.parent
        stats = path.parent / f"rl_model_vecnormalize_{m.group(1)}_steps.pkl"
        if not stats.is_file() and (path.parent / "vecnormalize.pkl").is_file():
            stats = path.parent / "vecnormalize.pkl"
        return path, stats, run
    return path, path.parent / "vecnormalize.pkl", path.parent


def load_run(path: str | Path, device: str = "cpu") -> TrainedRun:
    """Load a trained policy: the model, the run's ``config.yaml`` and the normaliser (:func:`run_files`:
    a run folder, a checkpoint in its ``checkpoints/`` with the normaliser saved with it, or a model zip).

    Raises ConfigError naming the problem for a missing, corrupt or mismatched file.
    """
    import pickle

    from stable_baselines3 import PPO, SAC, TD3

    model_file, norm_file, folder = run_files(path)
    if not model_file.is_file():
        raise ConfigError(f"no trained model at {model_file}")
    cfg = load_train_config(folder / "config.yaml")
    algo = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg.algo]
    if not zipfile.is_zipfile(model_file):
        raise ConfigError(f"{model_file} is not an SB3 model (not a zip archive: corrupt or truncated?)")
    try:
        model = algo.load(model_file, device=device)
    except Exception as err:  # SB3 raises many types for a bad archive
        raise ConfigError(f"{model_file}: cannot load as a {cfg.algo.upper()} model: {err}") from None
    env = make_env(cfg.env_id, cfg.env_kwargs, "nominal", cfg.residual, acting_wrapper_kwargs(cfg.wrapper_kwargs),
                   monitor=False)
    n_obs = env.observation_space.shape[0]
    env.close()
    if model.observation_space.shape != (n_obs,):
        raise ConfigError(f"{model_file}: model expects observations of shape {model.observation_space.shape}, "
                          f"but {cfg.env_id} with this run's wrapper gives ({n_obs},)")
    obs_rms, clip = None, 10.0
    if cfg.normalize:
        if not norm_file.is_file():
            raise ConfigError(f"{folder}: config says normalize: true but {norm_file.name} is missing"
                              + ("" if norm_file.parent == folder else f" from {norm_file.parent}"))
        try:
            with open(norm_file, "rb") as f:
                vn = pickle.load(f)
        except Exception as err:
            raise ConfigError(f"{norm_file}: cannot read the observation normaliser: {err}") from None
        obs_rms, clip = vn.obs_rms, float(vn.clip_obs)
        if obs_rms.mean.shape != (n_obs,):
            raise ConfigError(f"{norm_file}: normaliser is for {obs_rms.mean.shape} observations, expected ({n_obs},)")
    return TrainedRun(folder, cfg, model, obs_rms, clip)


PRETRAINED = Path(__file__).resolve().parent / "pretrained"
"""The shipped policies' folder; its README names the shipped policy of each env (:func:`shipped_policies`)."""


def shipped_policies(readme: Path = PRETRAINED / "README.md") -> dict[str, Path]:
    """The shipped policy of each env, from the lines ``shipped: <env id>: baselines/pretrained/<folder>``
    of ``baselines/pretrained/README.md``. Raises ConfigError naming the line for an unknown env id, a
    second line for one env or a folder that is not there."""
    if not readme.is_file():
        raise ConfigError(f"no {readme}: it names the shipped policies")
    out: dict[str, Path] = {}
    for n, line in enumerate(readme.read_text().splitlines(), 1):
        m = re.fullmatch(r"\s*shipped:\s*(\S+):\s*(\S+)\s*", line.strip("`"))
        if not m:
            continue
        env_id, rel = m.groups()
        if env_id not in omni_gym.ENV_IDS:
            raise ConfigError(f"{readme}:{n}: unknown env id {env_id!r}; valid: {', '.join(omni_gym.ENV_IDS)}")
        if env_id in out:
            raise ConfigError(f"{readme}:{n}: a second shipped policy for {env_id}")
        folder = readme.parent.parent.parent / rel
        if not (folder / "model.zip").is_file():
            raise ConfigError(f"{readme}:{n}: no model.zip in {rel}")
        out[env_id] = folder
    return out


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, default=_jsonable))


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


__all__ = ["EVAL_SEED_BASE", "PRETRAINED", "TRAIN_SEED_LIMIT", "TrainedRun", "acting_wrapper_kwargs", "load_run",
           "make_env", "omni_gym", "shipped_policies", "write_json"]
