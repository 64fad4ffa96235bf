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
from baselines.config import TrainConfig, load_train_config
from omni_gym.config import ConfigError, load_scenario
from omni_gym.policy_files import (
    Normalizer,
    atomic_write,
    build_policy,
    load_normalizer,
    load_policy_arrays,
    load_weights,
)
from omni_gym.pretrained import FOLDER, shipped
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
                        wrapper_kwargs: dict[str, Any], n_envs: int, nthread: int | None = None):
    """The same stack on omni_gym's batched env, for SB3: batched env (same-step autoreset, + scenario; its
    physics on ``nthread`` threads, default one per CPU) → ResidualVectorWrapper → SB3VecEnv → VecMonitor."""
    from stable_baselines3.common.vec_env import VecMonitor

    from omni_gym.sb3 import SB3VecEnv
    from omni_gym.wrappers import ResidualVectorWrapper

    threads = {} if nthread is None else {"nthread": int(nthread)}
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                        **threads, **env_kwargs, **load_scenario(scenario, env_id))
    venv = ResidualVectorWrapper(venv, baseline=None if residual else "none", **wrapper_kwargs)
    keys = ("expert_residual",) if wrapper_kwargs.get("expert") is not None else ()  # the imitation stage's labels
    return VecMonitor(SB3VecEnv(venv, info_keys=keys))


@dataclass
class TrainedRun:
    """A trained policy as saved by ``baselines.train``: its SB3 policy network, config and normaliser."""

    path: Path
    config: TrainConfig
    policy: Any
    """SB3's policy network (``predict`` as SB3 models have it), in evaluation mode."""
    normalizer: Normalizer | None
    num_timesteps: int
    files: tuple[Path, ...]
    """The files it was loaded from."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return obs if self.normalizer is None else self.normalizer.normalize(obs)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.policy.predict(self.normalize(obs), deterministic=True)
        return action


@dataclass(frozen=True)
class RunFiles:
    """Where the files of a trained policy are (:func:`run_files`); they may be missing."""

    folder: Path
    """The run folder, whose ``config.yaml`` describes the policy."""
    policy: Path
    """The weights in the safe format (``policy.npz``)."""
    normalizer: Path
    """The observation statistics in the safe format (``normalizer.npz``)."""
    model: Path
    """SB3's model zip (pickled entries)."""
    vecnormalize: Path
    """SB3's normaliser pickle."""


def run_files(path: str | Path) -> RunFiles:
    """The files of a trained policy's path, which is one of

    - a run folder: its ``policy.npz``, ``normalizer.npz``, ``model.zip``, ``vecnormalize.pkl``;
    - a checkpoint ``rl_model_<N>_steps.zip``: the files saved with it
      (``rl_model_policy_<N>_steps.npz``, ``rl_model_normalizer_<N>_steps.npz``,
      ``rl_model_vecnormalize_<N>_steps.pkl``; where a normaliser is not beside it, the folder's
      ``normalizer.npz`` / ``vecnormalize.pkl``), and as run folder the one holding ``checkpoints/`` if it
      sits in one (whose ``config.yaml`` describes it), else its own folder;
    - any other model ``.zip``: it, and the files and the folder beside it.

    Nothing is checked here."""
    path = Path(path)
    if path.is_dir():
        return RunFiles(path, path / "policy.npz", path / "normalizer.npz", path / "model.zip",
                        path / "vecnormalize.pkl")
    d = path.parent
    m = re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name)
    if not m:
        return RunFiles(d, d / "policy.npz", d / "normalizer.npz", path, d / "vecnormalize.pkl")
    k = m.group(1)
    run = d.parent if d.name == "checkpoints" else d

    def beside(own: str, fallback: str) -> Path:
        return d / own if (d / own).is_file() or not (d / fallback).is_file() else d / fallback

    return RunFiles(run, d / f"rl_model_policy_{k}_steps.npz",
                    beside(f"rl_model_normalizer_{k}_steps.npz", "normalizer.npz"), path,
                    beside(f"rl_model_vecnormalize_{k}_steps.pkl", "vecnormalize.pkl"))


class UntrustedPolicy(ConfigError):
    """A policy exists only in SB3's pickled format, and loading it was not allowed (``trust=False``)."""


def load_run(path: str | Path, trust: bool = False) -> TrainedRun:
    """Load a trained policy (:func:`run_files`: a run folder, a checkpoint in its ``checkpoints/`` with the
    normaliser saved with it, or a model zip) with the run's ``config.yaml``.

    The safe format (``policy.npz``, ``normalizer.npz``; :mod:`omni_gym.policy_files`) is read where it is
    there, and nothing in the folder can run code. A policy that has only SB3's pickled files (a run of an
    older omni_gym, or another tool's) loads only with ``trust=True``: unpickling runs whatever code the
    files carry. Raises :class:`UntrustedPolicy` for that, and ConfigError naming the problem for a
    missing, corrupt or mismatched file.
    """
    f = run_files(path)
    safe = f.policy.is_file()
    if not safe and not f.model.is_file():
        raise ConfigError(f"no trained model at {f.policy if f.folder == Path(path) else f.model}")
    cfg = load_train_config(f.folder / "config.yaml")
    env = make_env(cfg.env_id, cfg.env_kwargs, "nominal", cfg.residual, acting_wrapper_kwargs(cfg.wrapper_kwargs),
                   monitor=False)
    obs_space, act_space = env.observation_space, env.action_space
    env.close()
    what = f"{cfg.env_id}'s observations {obs_space.shape} with this run's wrapper"
    if safe:
        header, arrays = load_policy_arrays(f.policy)
        if header.get("algo") != cfg.algo:
            raise ConfigError(f"{f.policy}: a {str(header.get('algo')).upper()} policy, but "
                              f"{f.folder / 'config.yaml'} says algo: {cfg.algo}")
        policy = build_policy(cfg.algo, cfg.policy_kwargs, cfg.hyperparams, obs_space, act_space)
        load_weights(policy, arrays, f.policy, what)
        steps, files = int(header.get("num_timesteps", 0)), [f.policy]
        normalizer = None
        if cfg.normalize:
            if not f.normalizer.is_file():
                raise ConfigError(f"{f.folder}: config says normalize: true but {f.normalizer.name} is missing"
                                  + ("" if f.normalizer.parent == f.folder else f" from {f.normalizer.parent}"))
            normalizer = load_normalizer(f.normalizer)
            files.append(f.normalizer)
    else:
        if not trust:
            raise UntrustedPolicy(
                f"{f.model} is in SB3's pickled format only (no {f.policy.name} beside it): loading it runs any "
                "code the file carries. Load it with --trust (trust=True) only if it comes from a source you "
                f"trust; `python -m baselines.export_policy {path} --trust` converts it once to the safe format")
        policy, normalizer, steps = _load_pickled(cfg, f, obs_space)
        files = [f.model] + ([f.vecnormalize] if cfg.normalize else [])
    if normalizer is not None and normalizer.mean.shape != obs_space.shape:
        raise ConfigError(f"{files[-1]}: normaliser is for {normalizer.mean.shape} observations, expected "
                          f"{obs_space.shape}")
    return TrainedRun(f.folder, cfg, policy, normalizer, steps, tuple(files))


def _load_pickled(cfg: TrainConfig, f: RunFiles, obs_space: Any) -> tuple[Any, Normalizer | None, int]:
    """SB3's model zip and normaliser pickle (trusted: this runs the code they hold)."""
    import pickle

    from stable_baselines3 import PPO, SAC, TD3

    algo = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg.algo]
    if not zipfile.is_zipfile(f.model):
        raise ConfigError(f"{f.model} is not an SB3 model (not a zip archive: corrupt or truncated?)")
    try:
        model = algo.load(f.model, device="cpu")
    except Exception as err:  # SB3 raises many types for a bad archive
        raise ConfigError(f"{f.model}: cannot load as a {cfg.algo.upper()} model: {err}") from None
    if model.observation_space.shape != obs_space.shape:
        raise ConfigError(f"{f.model}: model expects observations of shape {model.observation_space.shape}, "
                          f"but {cfg.env_id} with this run's wrapper gives {obs_space.shape}")
    normalizer = None
    if cfg.normalize:
        if not f.vecnormalize.is_file():
            raise ConfigError(f"{f.folder}: config says normalize: true but {f.vecnormalize.name} is missing"
                              + ("" if f.vecnormalize.parent == f.folder else f" from {f.vecnormalize.parent}"))
        try:
            with open(f.vecnormalize, "rb") as fh:
                normalizer = Normalizer.of(pickle.load(fh))
        except Exception as err:
            raise ConfigError(f"{f.vecnormalize}: cannot read the observation normaliser: {err}") from None
    model.policy.set_training_mode(False)
    return model.policy, normalizer, int(model.num_timesteps)


PRETRAINED = FOLDER
"""The shipped policies' folder (package data: ``omni_gym/pretrained``)."""


def shipped_policies(readme: Path = FOLDER / "README.md") -> dict[str, Path]:
    """The shipped policy folder of each env (:func:`omni_gym.pretrained.shipped`)."""
    return shipped(readme)


def policy_folder(path: str | Path, out: str | Path, authority: dict[str, Any] | None = None) -> Path:
    """A policy folder at ``out`` from a trained policy's ``path`` (a run folder or a checkpoint,
    :func:`run_files`): its safe files (``policy.npz``, ``normalizer.npz`` where there is one), its run's
    ``resolved_scenario.yaml`` and ``config.yaml``, with ``wrapper_kwargs.authority`` set to ``authority``
    (:class:`omni_gym.safety.ResidualAuthority`'s options; None keeps the run's). How a checkpoint is put
    behind a residual authority (the ``_safe`` folders of ``omni_gym/pretrained``)."""
    import shutil

    import yaml

    from omni_gym.config import load_yaml

    f, out = run_files(path), Path(out)
    if not f.policy.is_file():
        raise ConfigError(f"{path}: no {f.policy.name} (the safe format; baselines.export_policy converts pickles)")
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(f.policy, out / "policy.npz")
    if f.normalizer.is_file():
        shutil.copy(f.normalizer, out / "normalizer.npz")
    scenario = f.folder / "resolved_scenario.yaml"
    if scenario.is_file():
        shutil.copy(scenario, out / scenario.name)
    cfg = load_yaml(f.folder / "config.yaml")
    if authority is not None:
        cfg["wrapper_kwargs"]["authority"] = dict(authority)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    return out


def finished_evaluation(folder: str | Path) -> dict[str, Any] | None:
    """The ``results.json`` of a ``baselines.evaluate --out folder`` run that completed, else None (not run,
    or interrupted: evaluate writes its episodes as they finish, with ``complete`` false until the last)."""
    f = Path(folder) / "results.json"
    if not f.is_file():
        return None
    results = json.loads(f.read_text())
    return results if results.get("complete") else None


def write_json(path: Path, data: Any) -> None:
    """``data`` as JSON, written whole or not at all (:func:`omni_gym.policy_files.atomic_write`)."""
    text = json.dumps(data, indent=2, default=_jsonable)
    atomic_write(Path(path), lambda p: p.write_text(text))


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


__all__ = ["EVAL_SEED_BASE", "PRETRAINED", "TRAIN_SEED_LIMIT", "RunFiles", "TrainedRun", "UntrustedPolicy",
           "acting_wrapper_kwargs", "load_run", "policy_folder", "run_files",
           "make_env", "omni_gym", "shipped_policies", "write_json"]
