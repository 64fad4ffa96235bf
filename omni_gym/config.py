"""YAML configuration: mismatch scenarios and training runs, validated eagerly.

Scenarios live in ``configs/scenarios/<name>.yaml`` and hold mismatch arguments only (see
:mod:`omni_gym.envs.mismatch`). Training configs (``configs/<name>.yaml``) use RL Zoo's key names
where one exists. Unknown keys, wrong types and missing files raise :class:`ConfigError`, which names
the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from omni_gym.envs.mismatch import MISMATCH_KEYS, Mismatch

__all__ = ["ConfigError", "TrainConfig", "CONFIG_DIR", "load_yaml", "load_scenario", "load_train_config",
           "scenario_names"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
"""The repository's ``configs/`` folder (scripts are run from a checkout)."""


class ConfigError(ValueError):
    """A configuration file is missing, unreadable or invalid."""


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a UTF-8 YAML mapping with string keys, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark is fine
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}: {err.object[err.start:err.end]!r}); "
                          "save the file as UTF-8") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    _check_keys(data, path, "the top level")
    return data


def _check_keys(mapping: dict[Any, Any], path: Path, where: str) -> None:
    """Keys of a config mapping are strings: ``1: 2`` or ``true: x`` is a mistake, and names must sort."""
    bad = [k for k in mapping if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{path}: keys at {where} must be strings; got {bad[0]!r} ({type(bad[0]).__name__})")


def scenario_names(config_dir: Path = CONFIG_DIR) -> list[str]:
    """Names of the scenario files in configs/scenarios."""
    return sorted(p.stem for p in (config_dir / "scenarios").glob("*.yaml"))


def load_scenario(name_or_path: str | Path, env_id: str, config_dir: Path = CONFIG_DIR) -> dict[str, Any]:
    """Env keyword arguments of a scenario for ``env_id``: a name in ``configs/scenarios`` or a path.

    A scenario file holds mismatch arguments, an optional ``description`` and an optional
    ``overrides`` mapping from env id to arguments that replace the common ones for that env.
    """
    import omni_gym

    if env_id not in omni_gym.ENV_IDS:
        raise ConfigError(f"unknown env_id {env_id!r}; valid: {', '.join(omni_gym.ENV_IDS)}")
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = config_dir / "scenarios" / f"{name_or_path}.yaml"
        if not p.is_file():
            raise ConfigError(f"unknown scenario {str(name_or_path)!r}; known: {', '.join(scenario_names(config_dir))}")
    data = load_yaml(p)
    unknown = sorted(set(data) - set(MISMATCH_KEYS) - {"description", "overrides"})
    if unknown:
        raise ConfigError(f"{p}: unknown scenario key(s) {unknown}; valid: {', '.join(MISMATCH_KEYS)}, "
                          "description, overrides")
    data.pop("description", None)
    overrides = data.pop("overrides", None) or {}
    if not isinstance(overrides, dict):
        raise ConfigError(f"{p}: overrides must map env ids to arguments")
    _check_keys(overrides, p, "overrides")
    bad_ids = sorted(set(overrides) - set(omni_gym.ENV_IDS))
    if bad_ids:
        raise ConfigError(f"{p}: overrides for unknown env id(s) {bad_ids}")
    for eid, extra in overrides.items():
        if not isinstance(extra, dict):
            raise ConfigError(f"{p}: overrides[{eid!r}] must be a mapping")
        _check_keys(extra, p, f"overrides[{eid!r}]")
        merged = {**data, **extra}
        try:
            Mismatch.from_kwargs(merged, has_arm="WholeBody" in eid)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{p} (for {eid}): {err}") from None
    data.update(overrides.get(env_id, {}))
    try:
        Mismatch.from_kwargs(data, has_arm="WholeBody" in env_id)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{p}: {err}") from None
    return data


ALGOS = ("sac", "td3", "ppo")


VEC_ENVS = ("auto", "dummy", "subproc", "native")

#: The ``imitation`` stage's settings and their defaults (``baselines.imitation``).
IMITATION_DEFAULTS: dict[str, Any] = {"iterations": 3, "steps": 96_000, "epochs": 20, "batch_size": 256,
                                      "learning_rate": 1e-3, "value_warmup": True}


@dataclass
class TrainConfig:
    """One training run (RL Zoo key names where they exist)."""

    env_id: str
    algo: str = "sac"
    n_timesteps: int = 100_000
    policy: str = "MlpPolicy"
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the SB3 algorithm (learning_rate, batch_size, gamma, ...)."""
    n_envs: int = 1
    vec_env: str = "auto"
    """Training envs: "dummy"/"subproc" (SB3's, of single envs), "native" (omni_gym's batched env on
    mujoco.batch) or "auto" (subproc for n_envs > 1, else dummy)."""
    normalize: bool = True
    """VecNormalize on observations (rewards left raw)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    scenario: str = "nominal"
    """Mismatch scenario the training episodes are drawn from (a name in configs/scenarios)."""
    residual: bool = True
    """Learn a residual on the baseline (True) or the whole action from scratch (False)."""
    wrapper_kwargs: dict[str, Any] = field(default_factory=dict)
    """ResidualWrapper arguments: alpha, append_baseline_action, residual_penalty, observation_keys,
    expert (``make_baseline`` options of the policy the ``imitation`` stage clones)."""
    initial_std: float = 0.05
    """Exploration noise at the start (std of the Gaussian policy / action noise), normalised units."""
    fixed_std: bool = False
    """PPO only: hold the exploration std at ``initial_std`` instead of learning it. A learned std
    shrinks as the policy improves, and PPO's clipped update moves the mean by a fraction of the std
    per update, so learning slows to a crawl."""
    seed: int = 0
    eval_freq: int = 10_000
    eval_episodes: int = 2
    checkpoint_freq: int = 20_000
    init_from: str | None = None
    """Start from a trained policy instead of from zero (RL Zoo's ``--trained-agent``): a run folder
    (its ``model.zip``) or a checkpoint ``.zip`` of the same algorithm and policy architecture. Its
    weights, normaliser statistics and step count are taken; this config's hyperparameters, envs and
    scenario are used, and PPO's exploration std restarts at ``initial_std``. ``n_timesteps`` counts
    the source's steps too. Relative paths are from the working directory."""
    imitation: dict[str, Any] | None = None
    """PPO residual runs: before PPO, fit the residual to ``wrapper_kwargs.expert`` by DAgger
    (``baselines.imitation``): ``iterations`` rounds of ``steps`` env steps (the first acted by the
    expert, the others by the fit so far), each followed by ``epochs`` of regression of the policy's
    mean on all the labels so far (``batch_size``, ``learning_rate``); then, with ``value_warmup``, the
    value function is fitted to the returns of the last round. The env steps count in ``n_timesteps``.
    Skipped by a run that starts from ``init_from`` or resumes. Keys and defaults:
    ``IMITATION_DEFAULTS``; ``{}`` takes the defaults."""

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {unknown}; valid: {', '.join(sorted(names))}")
        if "env_id" not in data:
            raise ConfigError(f"{source}: missing required key 'env_id'")
        cfg = cls(**data)
        cfg.validate(source)
        return cfg

    def validate(self, source: str = "<config>") -> None:
        """Check every field; raise ConfigError naming the file and the key."""
        import omni_gym

        if self.env_id not in omni_gym.ENV_IDS:
            raise ConfigError(f"{source}: unknown env_id {self.env_id!r}; valid: {', '.join(omni_gym.ENV_IDS)}")
        if self.algo not in ALGOS:
            raise ConfigError(f"{source}: unknown algo {self.algo!r}; valid: {', '.join(ALGOS)}")
        for key, typ in (("n_timesteps", int), ("n_envs", int), ("seed", int), ("eval_freq", int),
                         ("eval_episodes", int), ("checkpoint_freq", int)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, typ) or v < 0:
                raise ConfigError(f"{source}: {key} must be a non-negative integer, got {v!r}")
        if self.n_envs < 1:
            raise ConfigError(f"{source}: n_envs must be ≥ 1")
        if self.vec_env not in VEC_ENVS:
            raise ConfigError(f"{source}: unknown vec_env {self.vec_env!r}; valid: {', '.join(VEC_ENVS)}")
        for key in ("policy_kwargs", "hyperparams", "env_kwargs", "wrapper_kwargs"):
            if not isinstance(getattr(self, key), dict):
                raise ConfigError(f"{source}: {key} must be a mapping")
        bad = sorted(set(self.wrapper_kwargs) - {"alpha", "append_baseline_action", "residual_penalty",
                                                 "observation_keys", "expert", "authority"})
        if bad:
            raise ConfigError(f"{source}: unknown wrapper_kwargs {bad}; valid: alpha, append_baseline_action, "
                              "residual_penalty, observation_keys, expert, authority")
        if not isinstance(self.wrapper_kwargs.get("expert", {}), dict):
            raise ConfigError(f"{source}: wrapper_kwargs.expert must be a mapping of controller options "
                              f"(make_baseline's), got {self.wrapper_kwargs['expert']!r}")
        for key in ("alpha", "residual_penalty"):
            v = self.wrapper_kwargs.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
                raise ConfigError(f"{source}: wrapper_kwargs.{key} must be a number ≥ 0, got {v!r}")
        if self.fixed_std and self.algo != "ppo":
            raise ConfigError(f"{source}: fixed_std is for PPO (SAC's std is part of its actor, TD3 has "
                              f"fixed action noise already); algo is {self.algo!r}")
        for key in ("normalize", "residual", "fixed_std"):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f"{source}: {key} must be true or false, got {getattr(self, key)!r}")
        if not isinstance(self.wrapper_kwargs.get("append_baseline_action", True), bool):
            raise ConfigError(f"{source}: wrapper_kwargs.append_baseline_action must be true or false")
        if not (isinstance(self.initial_std, (int, float)) and self.initial_std > 0):
            raise ConfigError(f"{source}: initial_std must be a positive number")
        if self.init_from is not None:
            if not isinstance(self.init_from, str) or not self.init_from:
                raise ConfigError(f"{source}: init_from must be a path (a run folder or a model .zip), "
                                  f"got {self.init_from!r}")
        self._check_imitation(source)
        try:
            scenario = load_scenario(self.scenario, self.env_id)
        except ConfigError as err:
            raise ConfigError(f"{source}: {err}") from None
        clash = sorted(set(self.env_kwargs) & set(scenario))
        if clash:
            raise ConfigError(f"{source}: env_kwargs {clash} are also set by scenario {self.scenario!r}; "
                              "set them in one place")
        self._check_env_kwargs(source, scenario)
        self._check_hyperparams(source)

    def _check_imitation(self, source: str) -> None:
        if self.imitation is None:
            return
        if not isinstance(self.imitation, dict):
            raise ConfigError(f"{source}: imitation must be a mapping (or absent), got {self.imitation!r}")
        bad = sorted(set(self.imitation) - set(IMITATION_DEFAULTS))
        if bad:
            raise ConfigError(f"{source}: unknown imitation key(s) {bad}; valid: {', '.join(IMITATION_DEFAULTS)}")
        if self.algo != "ppo" or not self.residual:
            raise ConfigError(f"{source}: imitation is for PPO residual runs (algo: ppo, residual: true)")
        if "expert" not in self.wrapper_kwargs:
            raise ConfigError(f"{source}: imitation needs wrapper_kwargs.expert, the controller it clones")
        for key in ("iterations", "steps", "epochs", "batch_size"):
            v = self.imitation.get(key, IMITATION_DEFAULTS[key])
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{source}: imitation.{key} must be a positive integer, got {v!r}")
        v = self.imitation.get("learning_rate", IMITATION_DEFAULTS["learning_rate"])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or not math.isfinite(v):
            raise ConfigError(f"{source}: imitation.learning_rate must be a positive number, got {v!r}")
        if not isinstance(self.imitation.get("value_warmup", True), bool):
            raise ConfigError(f"{source}: imitation.value_warmup must be true or false")

    def imitation_settings(self) -> dict[str, Any]:
        """``imitation`` with the defaults filled in (None when there is no imitation stage)."""
        return None if self.imitation is None else {**IMITATION_DEFAULTS, **self.imitation}

    def _check_env_kwargs(self, source: str, scenario: dict[str, Any]) -> None:
        """Build the env once (a few tens of ms): a misspelt or invalid argument fails here, not mid-run."""
        import gymnasium as gym

        try:
            env = gym.make(self.env_id, **self.env_kwargs, **scenario)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{source}: env_kwargs: {err}") from None
        try:
            if self.wrapper_kwargs.get("authority") is not None:
                from omni_gym.safety import ResidualAuthority

                if not self.residual:
                    raise ConfigError(f"{source}: wrapper_kwargs.authority is for residual runs (residual: true): "
                                      "without a baseline it would scale the whole action down, not hand over")

                try:
                    ResidualAuthority.from_options(self.wrapper_kwargs["authority"], 1, env.unwrapped.dt,
                                                   env.unwrapped.observation_structure,
                                                   env.unwrapped.plant.mapping.J_b_pinv)
                except (TypeError, ValueError) as err:
                    raise ConfigError(f"{source}: wrapper_kwargs.authority: {err}") from None
            if "expert" in self.wrapper_kwargs:
                from omni_gym.control import make_baseline

                try:
                    make_baseline(env, **self.wrapper_kwargs["expert"])
                except (TypeError, ValueError) as err:
                    raise ConfigError(f"{source}: wrapper_kwargs.expert: {err}") from None
        finally:
            env.close()

    def _check_hyperparams(self, source: str) -> None:
        """Hyperparameter names must be arguments of the SB3 algorithm (when SB3 is installed)."""
        import importlib.util
        import inspect

        if importlib.util.find_spec("stable_baselines3") is None:
            return
        import stable_baselines3 as sb3

        algo = {"sac": sb3.SAC, "td3": sb3.TD3, "ppo": sb3.PPO}[self.algo]
        valid = set(inspect.signature(algo.__init__).parameters) - {"self", "policy", "env", "policy_kwargs",
                                                                    "seed", "device", "tensorboard_log", "verbose"}
        bad = sorted(set(self.hyperparams) - valid)
        if bad:
            raise ConfigError(f"{source}: unknown hyperparams {bad} for {self.algo.upper()}; "
                              f"valid: {', '.join(sorted(valid))}")

    def to_dict(self) -> dict[str, Any]:
        """The config as a plain dict (what config.yaml holds)."""
        return dataclasses.asdict(self)


def load_train_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Read and validate a training config; ``overrides`` replace top-level keys."""
    data = load_yaml(path)
    data.update(overrides or {})
    return TrainConfig.from_dict(data, source=str(path))
