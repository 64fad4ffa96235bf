"""Training configs (``configs/<name>.yaml``), every value checked before a run writes anything.

A config uses RL Zoo's key names where one exists. :func:`load_train_config` checks it in three
steps, and any mistake raises :class:`~omni_gym.config.ConfigError` naming the file and the key:

1. the YAML itself (:func:`omni_gym.config.load_yaml`): UTF-8, a mapping, string keys, no key twice;
2. types and ranges, with pydantic: the top-level keys (:class:`TrainConfig`), and the algorithm's own
   keys (:class:`PPOHyperparams`, :class:`SACHyperparams`, :class:`TD3Hyperparams`, with
   ``0 < gamma ≤ 1``, positive sizes and rates, finite numbers), ``policy_kwargs``, ``wrapper_kwargs`` and
   ``imitation``. Unknown keys are refused, with the valid ones listed. Integer keys take ``1e6``
   (RL Zoo's habit) but not ``1.5`` or ``true``;
3. what only the env can tell: the scenario, the env kwargs (the env is built once), the residual
   wrapper's options (observation keys, the expert, the authority), and the settings that only make
   sense together (``fixed_std`` is for PPO, the imitation stage needs a PPO residual and an expert).

This is training code: it needs stable-baselines3 and torch only where a config is turned into SB3
arguments (:meth:`TrainConfig.sb3_policy_kwargs`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator

from omni_gym.config import ConfigError, load_scenario, load_yaml

__all__ = ["ALGOS", "CONFIG_DIR", "TrainConfig", "load_train_config", "IMITATION_DEFAULTS", "PPOHyperparams",
           "SACHyperparams", "TD3Hyperparams"]

ALGOS = ("sac", "td3", "ppo")

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
"""The repository's ``configs/`` folder: the training recipes (the scripts run from a checkout)."""


def _integral(v: Any) -> Any:
    """``1e6`` and ``100000.0`` are integers in a config (RL Zoo writes them so); ``1.5`` is not."""
    if isinstance(v, float) and math.isfinite(v) and v.is_integer():
        return int(v)
    return v


Int = Annotated[int, BeforeValidator(_integral)]
Count = Annotated[int, BeforeValidator(_integral), Field(ge=0)]
"""An integer ≥ 0 (a frequency of 0 is "off")."""
Size = Annotated[int, BeforeValidator(_integral), Field(ge=1)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Discount = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
"""In (0, 1]."""
Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
"""In [0, 1]."""
Finite = Annotated[float, Field(allow_inf_nan=False)]


class _Strict(BaseModel):
    """No unknown keys, no silent conversions ("2" is not 2, 1 is not true)."""

    model_config = ConfigDict(extra="forbid", strict=True, use_attribute_docstrings=True)


# ------------------------------------------------------------------- the algorithms' own keys
class PPOHyperparams(_Strict):
    """``hyperparams`` of a PPO run: SB3's ``PPO`` arguments that a YAML file can hold (SB3's defaults)."""

    learning_rate: Positive = 3e-4
    n_steps: Annotated[int, BeforeValidator(_integral), Field(ge=2)] = 2048
    batch_size: Annotated[int, BeforeValidator(_integral), Field(ge=2)] = 64
    """At least 2: SB3 normalises the advantages over a minibatch."""
    n_epochs: Size = 10
    gamma: Discount = 0.99
    gae_lambda: Fraction = 0.95
    clip_range: Positive = 0.2
    clip_range_vf: Positive | None = None
    normalize_advantage: bool = True
    ent_coef: NonNegative = 0.0
    vf_coef: NonNegative = 0.5
    max_grad_norm: Positive = 0.5
    use_sde: bool = False
    sde_sample_freq: Annotated[int, BeforeValidator(_integral), Field(ge=-1)] = -1
    target_kl: Positive | None = None
    stats_window_size: Size = 100


TrainFreq = Size | Annotated[tuple[Size, Literal["step", "episode"]], Field(strict=False)]
GradientSteps = Annotated[int, BeforeValidator(_integral), Field(ge=-1)]


class _OffPolicyHyperparams(_Strict):
    learning_rate: Positive = 3e-4
    buffer_size: Size = 1_000_000
    learning_starts: Count = 100
    """Forced to 0 for residual runs: no uniformly random actions before learning starts."""
    batch_size: Size = 256
    tau: Discount = 0.005
    gamma: Discount = 0.99
    train_freq: TrainFreq = 1
    """An integer, or ``[n, step]`` / ``[n, episode]``."""
    gradient_steps: GradientSteps = 1
    """-1: as many gradient steps as env steps in the rollout."""
    optimize_memory_usage: bool = False
    stats_window_size: Size = 100

    @field_validator("gradient_steps")
    @classmethod
    def _not_zero(cls, v: int) -> int:
        if v == 0:
            raise ValueError("0 gradient steps would never learn; give ≥ 1, or -1 (as many as env steps)")
        return v


class SACHyperparams(_OffPolicyHyperparams):
    """``hyperparams`` of a SAC run."""

    ent_coef: Positive | Annotated[str, Field(pattern=r"^auto(_\d+(\.\d*)?(e-?\d+)?)?$")] = "auto"
    """A positive number, ``auto`` or ``auto_<initial value>``."""
    target_update_interval: Size = 1
    target_entropy: Finite | Literal["auto"] = "auto"
    use_sde: bool = False
    sde_sample_freq: Annotated[int, BeforeValidator(_integral), Field(ge=-1)] = -1
    use_sde_at_warmup: bool = False


class TD3Hyperparams(_OffPolicyHyperparams):
    """``hyperparams`` of a TD3 run (its action noise is ``initial_std``, not a hyperparameter)."""

    policy_delay: Size = 2
    target_policy_noise: NonNegative = 0.2
    target_noise_clip: NonNegative = 0.5


HYPERPARAMS: dict[str, type[_Strict]] = {"ppo": PPOHyperparams, "sac": SACHyperparams, "td3": TD3Hyperparams}

# -------------------------------------------------------------------------------- the policy
Layers = list[Size]
Activation = Literal["tanh", "relu", "elu", "leaky_relu", "silu", "gelu"]
"""``activation_fn`` by name (``omni_gym.policy_files.ACTIVATIONS``)."""


class _ActorCriticArch(_Strict):
    pi: Layers = []
    vf: Layers = []


class _ActorQArch(_Strict):
    pi: Layers = []
    qf: Layers = []


class PPOPolicyKwargs(_Strict):
    """``policy_kwargs`` of a PPO run (SB3's ``ActorCriticPolicy``)."""

    net_arch: Layers | _ActorCriticArch | None = None
    activation_fn: Activation | None = None
    log_std_init: Finite | None = None
    """Set from ``initial_std`` when absent."""
    ortho_init: bool = True
    share_features_extractor: bool = True


class OffPolicyPolicyKwargs(_Strict):
    """``policy_kwargs`` of a SAC or TD3 run."""

    net_arch: Layers | _ActorQArch | None = None
    activation_fn: Activation | None = None
    n_critics: Size = 2
    share_features_extractor: bool = False


class SACPolicyKwargs(OffPolicyPolicyKwargs):
    log_std_init: Finite | None = None


POLICY_KWARGS: dict[str, type[_Strict]] = {"ppo": PPOPolicyKwargs, "sac": SACPolicyKwargs,
                                           "td3": OffPolicyPolicyKwargs}


# ------------------------------------------------------------------ wrapper and imitation stage
class WrapperKwargs(_Strict):
    """``wrapper_kwargs``: :class:`omni_gym.wrappers.ResidualWrapper` options (checked again by building it)."""

    alpha: NonNegative = 0.3
    append_baseline_action: bool = True
    residual_penalty: NonNegative = 0.0
    observation_keys: Annotated[list[str], Field(min_length=1)] | None = None
    expert: dict[str, Any] | None = None
    """``make_baseline`` options of the controller the imitation stage clones."""
    authority: dict[str, Any] | None = None
    """:class:`omni_gym.safety.ResidualAuthority` options."""

    @field_validator("observation_keys")
    @classmethod
    def _unique(cls, v: list[str] | None) -> list[str] | None:
        if v is not None and len(set(v)) != len(v):
            raise ValueError(f"names a key twice: {sorted({k for k in v if v.count(k) > 1})}")
        return v


class Imitation(_Strict):
    """``imitation``: the DAgger stage before PPO (:mod:`baselines.imitation`)."""

    iterations: Size = 3
    steps: Size = 96_000
    epochs: Size = 20
    batch_size: Size = 256
    learning_rate: Positive = 1e-3
    value_warmup: bool = True


IMITATION_DEFAULTS: dict[str, Any] = Imitation().model_dump()
"""The ``imitation`` stage's settings and their defaults."""


# ------------------------------------------------------------------------------ the run
class TrainConfig(_Strict):
    """One training run (RL Zoo key names where they exist)."""

    env_id: str
    algo: Literal["sac", "td3", "ppo"] = "sac"
    n_timesteps: Count = 100_000
    policy: Literal["MlpPolicy"] = "MlpPolicy"
    """The observations are flat vectors: SB3's MLP policy."""
    policy_kwargs: dict[str, Any] = {}
    hyperparams: dict[str, Any] = {}
    """Keyword arguments of the SB3 algorithm (learning_rate, batch_size, gamma, ...): the algorithm's model
    above (:data:`HYPERPARAMS`)."""
    n_envs: Size = 1
    vec_env: Literal["auto", "dummy", "subproc", "native"] = "auto"
    """Training envs: "dummy"/"subproc" (SB3's, of single envs), "native" (omni_gym's batched env on
    mujoco.batch) or "auto" (subproc for n_envs > 1, else dummy)."""
    normalize: bool = True
    """VecNormalize on observations (rewards left raw)."""
    env_kwargs: dict[str, Any] = {}
    scenario: str = "nominal"
    """Mismatch scenario the training episodes are drawn from (a name in omni_gym/scenarios, or a path)."""
    residual: bool = True
    """Learn a residual on the baseline (True) or the whole action from scratch (False)."""
    wrapper_kwargs: dict[str, Any] = {}
    """ResidualWrapper arguments (:class:`WrapperKwargs`)."""
    initial_std: Positive = 0.05
    """Exploration noise at the start (std of the Gaussian policy / action noise), normalised units."""
    fixed_std: bool = False
    """PPO only: hold the exploration std at ``initial_std`` instead of learning it. A learned std
    shrinks as the policy improves, and PPO's clipped update moves the mean by a fraction of the std
    per update, so learning slows to a crawl."""
    seed: Count = 0
    eval_freq: Count = 10_000
    """Env steps between evaluations; 0: none."""
    eval_episodes: Size = 2
    checkpoint_freq: Count = 20_000
    """Env steps between checkpoints; 0: none (the final model is saved all the same)."""
    init_from: Annotated[str, Field(min_length=1)] | None = None
    """Start from a trained policy instead of from zero (RL Zoo's ``--trained-agent``): a run folder
    or a checkpoint ``.zip`` of the same algorithm and policy architecture. Its weights, normaliser
    statistics and step count are taken; this config's hyperparameters, envs and scenario are used, and
    PPO's exploration std restarts at ``initial_std``. ``n_timesteps`` counts the source's steps too.
    Relative paths are from the working directory."""
    imitation: dict[str, Any] | None = None
    """PPO residual runs: before PPO, fit the residual to ``wrapper_kwargs.expert`` by DAgger
    (``baselines.imitation``): ``iterations`` rounds of ``steps`` env steps (the first acted by the
    expert, the others by the fit so far), each followed by ``epochs`` of regression of the policy's
    mean on all the labels so far (``batch_size``, ``learning_rate``); then, with ``value_warmup``, the
    value function is fitted to the returns of the last round. The env steps count in ``n_timesteps``.
    Skipped by a run that starts from ``init_from`` or resumes. Keys and defaults: :class:`Imitation`;
    ``{}`` takes the defaults."""
    run_id: str | None = None
    """Written by ``baselines.train`` into a run's ``config.yaml`` (a new id for every new run; a resume
    continues only checkpoints of its own id). A recipe leaves it out; one copied from a run folder keeps
    it, and a new run replaces it."""

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> TrainConfig:
        """Validate ``data`` (the keys of a config file) in full; raise ConfigError naming ``source``."""
        try:
            cfg = cls.model_validate(data)
        except ValidationError as err:
            raise ConfigError(_describe(err, source, "", cls)) from None
        # the nested mappings, by the algorithm's own models; what they hold is what the user wrote
        for key, model in (("hyperparams", HYPERPARAMS[cfg.algo]), ("policy_kwargs", POLICY_KWARGS[cfg.algo]),
                           ("wrapper_kwargs", WrapperKwargs), ("imitation", Imitation)):
            value = getattr(cfg, key)
            if value is None:
                continue
            try:
                model.model_validate(value)
            except ValidationError as err:
                where = f"{key} ({cfg.algo.upper()})" if key in ("hyperparams", "policy_kwargs") else key
                raise ConfigError(_describe(err, source, f"{key}.", model, where)) from None
        cfg._check_together(source)
        cfg._check_env(source)
        return cfg

    def _check_together(self, source: str) -> None:
        """Settings that only make sense together."""
        if self.fixed_std and self.algo != "ppo":
            raise ConfigError(f"{source}: fixed_std is for PPO (SAC's std is part of its actor, TD3 has "
                              f"fixed action noise already); algo is {self.algo!r}")
        if self.wrapper_kwargs.get("authority") is not None and not self.residual:
            raise ConfigError(f"{source}: wrapper_kwargs.authority is for residual runs (residual: true): "
                              "without a baseline it would scale the whole action down, not hand over")
        if self.imitation is not None:
            if self.algo != "ppo" or not self.residual:
                raise ConfigError(f"{source}: imitation is for PPO residual runs (algo: ppo, residual: true)")
            if self.wrapper_kwargs.get("expert") is None:
                raise ConfigError(f"{source}: imitation needs wrapper_kwargs.expert, the controller it clones")
        if self.algo == "ppo" and self.hyperparams.get("n_steps", 2048) * self.n_envs < 2:
            raise ConfigError(f"{source}: hyperparams.n_steps × n_envs must be ≥ 2 (PPO normalises advantages)")

    def _check_env(self, source: str) -> None:
        """Build the env and the residual wrapper once (a few tens of ms): a misspelt or invalid env
        argument, observation key, expert or authority option fails here, not mid-run."""
        import gymnasium as gym

        from omni_gym.wrappers import ResidualWrapper

        try:
            scenario = load_scenario(self.scenario, self.env_id)
        except ConfigError as err:
            raise ConfigError(f"{source}: {err}") from None
        clash = sorted(set(self.env_kwargs) & set(scenario))
        if clash:
            raise ConfigError(f"{source}: env_kwargs {clash} are also set by scenario {self.scenario!r}; "
                              "set them in one place")
        try:
            env = gym.make(self.env_id, **self.env_kwargs, **scenario)
        except (TypeError, ValueError, gym.error.Error) as err:
            raise ConfigError(f"{source}: env_kwargs: {err}") from None
        try:
            ResidualWrapper(env, baseline=None if self.residual else "none", **self.wrapper_kwargs)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{source}: wrapper_kwargs: {err}") from None
        finally:
            env.close()

    def imitation_settings(self) -> dict[str, Any] | None:
        """``imitation`` with the defaults filled in (None when there is no imitation stage)."""
        return None if self.imitation is None else Imitation.model_validate(self.imitation).model_dump()

    def sb3_policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` as SB3 takes them (``activation_fn`` by name becomes the torch.nn class)."""
        from omni_gym.policy_files import sb3_policy_kwargs

        return sb3_policy_kwargs(self.policy_kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The config as a plain dict (what config.yaml holds)."""
        return self.model_dump()


def _describe(err: ValidationError, source: str, prefix: str, model: type[BaseModel], where: str | None = None) -> str:
    """One line per problem: the file, the key (dotted), what is wrong and the value given."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"] if not (isinstance(p, str) and ("[" in p or p.startswith("function"))))
        key = prefix + loc if loc else (where or prefix.rstrip("."))
        if e["type"] == "extra_forbidden":
            valid = ", ".join(model.model_fields) if len(e["loc"]) == 1 else None
            lines.append(f"unknown key {key!r} in {where or 'the config'}" + (f"; valid: {valid}" if valid else ""))
        elif e["type"] == "missing":
            lines.append(f"missing required key {key!r}")
        else:
            msg = e["msg"].replace("Value error, ", "")
            lines.append(f"{key}: {msg} (got {e['input']!r})")
    lines = list(dict.fromkeys(lines))  # a union's members report the same input once each
    return f"{source}: " + "; ".join(lines)


def load_train_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Read and validate a training config; ``overrides`` replace top-level keys."""
    data = load_yaml(path)
    data.update(overrides or {})
    return TrainConfig.from_dict(data, source=str(path))
