"""Policy files that load without running code, and files written whole or not at all.

SB3 saves a model as ``model.zip``, whose ``data`` entry holds cloudpickled objects, and the observation
normaliser as ``vecnormalize.pkl``, a pickle: loading either runs whatever code the file carries. A run
folder of ``baselines.train`` therefore also holds the **safe format**, which is what
``baselines.common.load_run`` and :func:`omni_gym.pretrained.load` read:

- ``policy.npz``: the policy network's weights (SB3's ``policy.state_dict()``, one array per tensor) and a
  header (``__header__``, JSON: format, algorithm, env steps, run id);
- ``normalizer.npz``: the observation statistics (``mean``, ``var``, ``count``) and ``clip_obs``,
  ``epsilon``, as SB3's ``VecNormalize.normalize_obs`` uses them.

Both are read with ``numpy.load(allow_pickle=False)``; the network is rebuilt from the run's
``config.yaml`` (the algorithm's policy class and the config's ``policy_kwargs``) and the weights are
loaded into it. Building the network needs stable-baselines3 and torch (the ``train`` extra), imported
only then. Checkpoints carry the same pair (``rl_model_policy_<N>_steps.npz``,
``rl_model_normalizer_<N>_steps.npz``). SB3's own files stay beside them for ``--resume``, which
continues the run's own checkpoints, checked against their manifest (``baselines.train``).

:func:`atomic_write` is how every file of a run is written: to a temporary name in the same folder, then
renamed over the target, so a kill or a full disk leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from omni_gym.config import ConfigError

__all__ = ["ACTIVATIONS", "FORMAT", "Normalizer", "atomic_write", "build_policy", "file_digest",
           "load_policy_arrays", "load_normalizer", "load_weights", "save_normalizer", "save_policy",
           "sb3_policy_kwargs", "write_text_atomic"]

FORMAT = "omni_gym.policy/1"
"""The safe format's name and version, in every ``policy.npz`` header."""


def atomic_write(path: Path, write: Callable[[Path], Any]) -> None:
    """``write(tmp)`` to a temporary file beside ``path`` (same suffix, so SB3 and numpy add none), flushed
    to disk, then renamed to ``path``. On any error the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text))


def file_digest(path: Path) -> dict[str, Any]:
    """Size and SHA-256 of a file (what a checkpoint's manifest records of each of its files)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"bytes": path.stat().st_size, "sha256": h.hexdigest()}


# --------------------------------------------------------------------------------- the policy
def save_policy(path: Path, policy: Any, algo: str, num_timesteps: int, run_id: str | None) -> None:
    """Write an SB3 policy's weights in the safe format (atomically)."""
    arrays = {k: v.detach().cpu().numpy() for k, v in policy.state_dict().items()}
    header = {"format": FORMAT, "algo": algo, "num_timesteps": int(num_timesteps), "run_id": run_id}
    atomic_write(path, lambda p: np.savez(p, __header__=np.array(json.dumps(header)), **arrays))


def load_policy_arrays(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(header, weights) of a ``policy.npz``; ConfigError naming the file when it is not one."""
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
        header = json.loads(str(data.pop("__header__")))
    except Exception as err:  # noqa: BLE001 (numpy and zipfile raise many types for a bad file)
        raise ConfigError(f"{path}: not a policy file of omni_gym's safe format ({err})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ConfigError(f"{path}: format {header.get('format') if isinstance(header, dict) else header!r}, "
                          f"expected {FORMAT!r}")
    return header, data


ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "silu": "SiLU",
               "gelu": "GELU"}
"""``policy_kwargs.activation_fn`` of a config, by name (the torch.nn class it stands for)."""


def sb3_policy_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A config's ``policy_kwargs`` as SB3 takes them (``activation_fn`` by name becomes the torch.nn class)."""
    kw = dict(policy_kwargs)
    if kw.get("activation_fn") is not None:
        import torch

        kw["activation_fn"] = getattr(torch.nn, ACTIVATIONS[kw["activation_fn"]])
    return kw


def build_policy(algo: str, policy_kwargs: dict[str, Any], hyperparams: dict[str, Any], observation_space: Any,
                 action_space: Any) -> Any:
    """The untrained SB3 policy network of a config (its ``algo``, ``policy_kwargs`` and ``hyperparams``),
    as the algorithm builds it, to load weights into: the algorithm's ``MlpPolicy`` class."""
    from stable_baselines3 import PPO, SAC, TD3

    algo_cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[algo]
    kw = sb3_policy_kwargs(policy_kwargs)
    if algo == "ppo":  # PPO hands use_sde to its policy; SAC only when it is on
        kw["use_sde"] = bool(hyperparams.get("use_sde", False))
    elif algo == "sac" and hyperparams.get("use_sde"):
        kw["use_sde"] = True
    policy = algo_cls.policy_aliases["MlpPolicy"](observation_space, action_space, lambda _: 0.0, **kw)
    policy.set_training_mode(False)
    return policy


def load_weights(policy: Any, arrays: dict[str, np.ndarray], source: Path, what: str) -> None:
    """Load ``arrays`` into ``policy``; ConfigError naming ``source`` when they do not fit (``what``: the
    network the config describes, for the message)."""
    import torch

    try:
        policy.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in arrays.items()}, strict=True)
    except RuntimeError as err:
        short = " ".join(str(err).split())[:400]
        raise ConfigError(f"{source}: its weights do not fit {what} (a policy of another env, wrapper or "
                          f"architecture? tensor shapes differ: {short})") from None


# ----------------------------------------------------------------------------- the normaliser
@dataclass(frozen=True)
class Normalizer:
    """Observation statistics, applied as SB3's ``VecNormalize.normalize_obs`` does."""

    mean: np.ndarray
    var: np.ndarray
    count: float
    clip_obs: float
    epsilon: float

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs)

    @classmethod
    def of(cls, vec_normalize: Any) -> Normalizer:
        """The statistics of an SB3 ``VecNormalize``."""
        rms = vec_normalize.obs_rms
        return cls(np.asarray(rms.mean, np.float64), np.asarray(rms.var, np.float64), float(rms.count),
                   float(vec_normalize.clip_obs), float(vec_normalize.epsilon))

    def apply_to(self, vec_normalize: Any) -> None:
        """Put these statistics into an SB3 ``VecNormalize`` (to go on training from them)."""
        vec_normalize.obs_rms.mean = self.mean.copy()
        vec_normalize.obs_rms.var = self.var.copy()
        vec_normalize.obs_rms.count = self.count
        vec_normalize.clip_obs = self.clip_obs
        vec_normalize.epsilon = self.epsilon


def save_normalizer(path: Path, normalizer: Normalizer) -> None:
    atomic_write(path, lambda p: np.savez(p, mean=normalizer.mean, var=normalizer.var, count=normalizer.count,
                                          clip_obs=normalizer.clip_obs, epsilon=normalizer.epsilon))


def load_normalizer(path: Path) -> Normalizer:
    """A ``normalizer.npz``; ConfigError naming the file for anything else."""
    try:
        with np.load(path, allow_pickle=False) as f:
            n = Normalizer(np.asarray(f["mean"], np.float64), np.asarray(f["var"], np.float64), float(f["count"]),
                           float(f["clip_obs"]), float(f["epsilon"]))
    except Exception as err:  # noqa: BLE001 (numpy and zipfile raise many types for a bad file)
        raise ConfigError(f"{path}: cannot read the observation normaliser ({err})") from None
    if n.mean.ndim != 1 or n.mean.shape != n.var.shape or not (np.all(np.isfinite(n.mean))
                                                               and np.all(n.var >= 0)):
        raise ConfigError(f"{path}: the observation statistics are malformed (shapes {n.mean.shape}, "
                          f"{n.var.shape}, or a non-finite mean or negative variance)")
    return n
