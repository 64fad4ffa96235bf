"""Residual learning: a learned correction added to the computed-torque baseline.

``ResidualWrapper`` (one env) and ``ResidualVectorWrapper`` (a Gymnasium vector env) turn an omni_gym
environment into one whose action is the residual r ∈ [−1, 1]ⁿ:

    a = clip(baseline(obs) + α · r, −1, 1)

The baseline always sees the raw observation of the wrapped env, so an observation normaliser put
*outside* this wrapper (SB3's VecNormalize, Gymnasium's NormalizeObservation) changes only what the
learner sees. With ``append_baseline_action=True`` the baseline's action is appended to the
observation, so the learner knows what it is correcting. ``info["baseline_action"]`` and
``info["residual"]`` report both parts of every step. With ``observation_keys`` (names of the env's
``observation_structure``, e.g. ``["pose_error", "velocity_error"]``, or ``name[a:b]`` for entries a to
b − 1 of one, e.g. ``q[3:]``) the learner sees only those entries (and the baseline action); the baseline
still gets the whole observation.

With ``expert`` (another policy on the same observation, or the keyword arguments of
:func:`~omni_gym.control.make_baseline` for one, e.g. ``{"anticipate": True}``),
``info["expert_residual"]`` is the residual that would make the action the expert's, for the
observation returned with it: clip((expert(obs) − baseline(obs)) / α, −1, 1). It is the label of
``baselines.train``'s imitation stage; the expert never acts.

With ``authority`` (the options of :class:`~omni_gym.safety.ResidualAuthority`), the residual acts
scaled by an authority g ∈ [0, 1] computed from the tracking error and the reference's speed:
a = clip(baseline(obs) + α·g·r, −1, 1), so that the robot falls back to the baseline where the
residual does harm; ``info["residual_authority"]`` reports g.
"""

from __future__ import annotations

import re
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from omni_gym._checks import as_real_array
from omni_gym.control import BaselinePolicy, make_baseline
from omni_gym.safety import ResidualAuthority

__all__ = ["ResidualWrapper", "ResidualVectorWrapper"]


def _check_alpha(alpha: float, name: str = "alpha") -> float:
    """A finite number ≥ 0, or ValueError naming the argument ``name``."""
    try:
        value = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number ≥ 0, got {alpha!r}") from None
    if isinstance(alpha, bool) or not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number ≥ 0, got {alpha!r}")
    return value


def _check_residual(action: Any, shape: tuple[int, ...], noun: str = "residual action") -> np.ndarray:
    """The residual as float64, or a ValueError naming the wrong shape or the non-finite entries."""
    r = as_real_array(action, noun, shape)
    if not np.isfinite(r).all():
        bad = np.argwhere(~np.isfinite(r)).tolist()
        raise ValueError(f"{noun} has non-finite entries at indices {bad}")
    return r


_PART = re.compile(r"^(\w+)(?:\[(\d*):(\d*)\])?$")
"""An observation key: a name of the env's ``observation_structure``, or ``name[a:b]``, entries a to b − 1
of that part (either bound may be left out, as in Python)."""


def _obs_index(structure: dict[str, int] | None, keys: Any) -> np.ndarray | None:
    """Indices of the named parts of the observation (None: all of it); ``name[a:b]`` takes entries a … b − 1
    of a part (e.g. ``q[3:]``, the whole body's arm joints without the base's world pose)."""
    if keys is None:
        return None
    if structure is None:
        raise ValueError("observation_keys needs an omni_gym env (with an observation_structure)")
    if isinstance(keys, str) or not all(isinstance(k, str) for k in keys) or not keys:
        raise ValueError(f"observation_keys must be a non-empty list of names; got {keys!r}")
    starts, start = {}, 0
    for name, size in structure.items():
        starts[name] = (start, size)
        start += size
    parts = [_PART.match(k) for k in keys]
    unknown = [k for k, m in zip(keys, parts, strict=True) if m is None or m[1] not in starts]
    if unknown:
        raise ValueError(f"unknown observation_keys {unknown}; valid: {', '.join(structure)} "
                         "(or name[a:b], entries a to b − 1 of one)")
    index = []
    for key, m in zip(keys, parts, strict=True):
        first, size = starts[m[1]]
        a = 0 if not m[2] else int(m[2])
        b = size if not m[3] else int(m[3])
        if m[2] is not None and not 0 <= a < b <= size:
            raise ValueError(f"observation_keys {key!r}: {m[1]} has {size} entries; a slice [a:b] needs "
                             f"0 ≤ a < b ≤ {size}")
        index.append(np.arange(first + a, first + b))
    return np.concatenate(index)


def _make_expert(env: Any, expert: Any, alpha: float) -> BaselinePolicy | None:
    """The ``expert`` argument as a policy: None, a policy (callable), or ``make_baseline`` kwargs."""
    if expert is None:
        return None
    if alpha == 0:
        raise ValueError("expert needs alpha > 0: with alpha = 0 no residual can make the expert's action")
    if isinstance(expert, dict):
        try:
            return make_baseline(env, **expert)
        except TypeError as err:
            raise ValueError(f"expert {expert!r}: not options of the env's controller ({err})") from None
    if not callable(expert):
        raise ValueError(f"expert must be a policy (callable) or a dict of make_baseline options; got {expert!r}")
    return expert


def _expert_residual(expert_action: Any, base_action: np.ndarray, alpha: float) -> np.ndarray:
    """The residual r ∈ [−1, 1] that turns the baseline's action into the expert's: clip((a_e − a_b)/α)."""
    return np.clip((np.asarray(expert_action, dtype=np.float64) - base_action) / alpha, -1.0, 1.0)


def _odometry(env: Any) -> np.ndarray | None:
    """The wheel-speeds → base-twist matrix of an omni_gym env's vehicle (J_b⁺ of its force mapping, eq. 34:
    ν = ω·J_b⁺), for the authority's slip ramp; None for another env."""
    mapping = getattr(getattr(env, "plant", None), "mapping", None)
    return None if mapping is None else mapping.J_b_pinv


def _obs_space(base: spaces.Box, n_act: int, append: bool, index: np.ndarray | None = None) -> spaces.Box:
    low, high = (base.low, base.high) if index is None else (base.low[index], base.high[index])
    if append:
        low, high = np.concatenate([low, -np.ones(n_act)]), np.concatenate([high, np.ones(n_act)])
    return spaces.Box(low.astype(base.dtype), high.astype(base.dtype), dtype=base.dtype)


class _Residual:
    """The residual's arithmetic over N rows, written once for both wrappers: the baseline (and expert)
    actions of the observations, the learner's view of them, the authority, and a = clip(b + α·g·r).
    With ``one`` (the single env's wrapper, N = 1) the baseline and expert are called on one observation,
    so that any policy of one observation serves there."""

    def __init__(self, env: Any, n: int, one: bool, base_env: Any, single_obs_space: spaces.Box, n_act: int,
                 baseline: BaselinePolicy | str | None, alpha: float, append_baseline_action: bool,
                 residual_penalty: float, observation_keys: list[str] | None, expert: Any,
                 authority: dict[str, Any] | None) -> None:
        if baseline is None:
            baseline = make_baseline(env)
        elif baseline == "none":
            baseline = None
        elif isinstance(baseline, str):
            raise ValueError(f"baseline must be a policy, None (the paper's controller) or 'none'; got {baseline!r}")
        self.baseline = baseline
        self.alpha = _check_alpha(alpha)
        self.residual_penalty = _check_alpha(residual_penalty, "residual_penalty")
        self.append_baseline_action = bool(append_baseline_action)
        self.n, self.n_act, self.one = n, n_act, one
        structure = getattr(base_env, "observation_structure", None)
        self.index = _obs_index(structure, observation_keys)
        self.observation_space = _obs_space(single_obs_space, n_act, self.append_baseline_action, self.index)
        self.expert = _make_expert(env, expert, self.alpha)
        self.authority = ResidualAuthority.from_options(authority, n, getattr(base_env, "dt", 0.01),
                                                        structure or {}, _odometry(base_env))
        self.base_action = np.zeros((n, n_act))
        self.expert_residual = np.zeros((n, n_act))
        self.g = np.ones(n)

    def _call(self, policy: Any, obs: np.ndarray) -> np.ndarray:
        if self.one:
            return np.asarray(policy(obs[0]), dtype=np.float64).reshape(1, self.n_act)
        return np.asarray(policy(obs), dtype=np.float64)

    def baseline_actions(self, obs: np.ndarray) -> np.ndarray:
        if self.baseline is None:
            return np.zeros((obs.shape[0], self.n_act))
        return self._call(self.baseline, obs)

    def view(self, obs: np.ndarray, base_action: np.ndarray) -> np.ndarray:
        """What the learner sees of observations (N, n_obs): the chosen entries and the baseline's action."""
        seen = obs if self.index is None else obs[:, self.index]
        if self.append_baseline_action:
            return np.concatenate([seen, base_action], axis=1).astype(self.observation_space.dtype)
        return seen

    def augment(self, obs: np.ndarray) -> np.ndarray:
        """New observations (N, n_obs): the baseline's (and expert's) actions and the authority for them,
        and the learner's view."""
        self.base_action = self.baseline_actions(obs)
        if self.authority is not None:
            self.g = self.authority(obs)
        if self.expert is not None:
            self.expert_residual = _expert_residual(self._call(self.expert, obs), self.base_action, self.alpha)
        return self.view(obs, self.base_action)

    def action(self, r: np.ndarray) -> np.ndarray:
        """a = clip(b + α·g·r, −1, 1) for residuals (N, n_act) on the last augmented observations."""
        return np.clip(self.base_action + self.alpha * self.g[:, None] * r, -1.0, 1.0).astype(np.float32)

    def penalty(self, r: np.ndarray) -> np.ndarray:
        """reward_residual = −β·mean(r²) per row."""
        return -self.residual_penalty * (r * r).sum(axis=1) / r.shape[1]


class _ResidualSettings:
    """The residual's settings on a wrapper, read and set through to its :class:`_Residual`."""

    residual: _Residual

    baseline = property(lambda self: self.residual.baseline, lambda self, v: setattr(self.residual, "baseline", v),
                        doc="The policy the residual corrects (None: a zero baseline).")
    alpha = property(lambda self: self.residual.alpha,
                     lambda self, v: setattr(self.residual, "alpha", _check_alpha(v)), doc="The residual scale α.")
    residual_penalty = property(lambda self: self.residual.residual_penalty,
                                lambda self, v: setattr(self.residual, "residual_penalty",
                                                                 _check_alpha(v, "residual_penalty")),
                                doc="β of ``reward_residual``.")
    expert = property(lambda self: self.residual.expert, doc="The expert policy (None: none).")
    authority = property(lambda self: self.residual.authority, doc="The residual authority (None: g = 1).")
    append_baseline_action = property(lambda self: self.residual.append_baseline_action,
                                      doc="Whether the observation carries the baseline's action.")


class ResidualWrapper(_ResidualSettings, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """a = clip(baseline(obs) + α·r, −1, 1) on a single environment.

    Args:
        env: an omni_gym environment (any wrappers allowed).
        baseline: the policy to correct; default ``make_baseline(env)``. ``None``-like zero baseline
            is available as ``baseline="none"``, which turns the wrapper into plain α-scaling (used to
            train from scratch with the same action interface).
        alpha: residual scale (fraction of the normalised action range).
        append_baseline_action: append the baseline's action to the observation.
        residual_penalty: β in an extra reward term ``reward_residual`` = −β·mean(r²), which keeps
            the correction at zero unless it pays (reported in ``info``, so the ``reward_*`` terms
            still sum to the reward).
        observation_keys: parts of the env's ``observation_structure`` the learner sees (default all).
        expert: a policy on the env's observation (or the kwargs of ``make_baseline`` for one) whose
            residual against the baseline ``info["expert_residual"]`` reports (default None: none).
        authority: options of :class:`~omni_gym.safety.ResidualAuthority` (default None: g = 1 always).
    """

    def __init__(self, env: gym.Env, baseline: BaselinePolicy | str | None = None, alpha: float = 0.3,
                 append_baseline_action: bool = True, residual_penalty: float = 0.0,
                 observation_keys: list[str] | None = None, expert: Any = None,
                 authority: dict[str, Any] | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, baseline=baseline, alpha=alpha,
                                                 append_baseline_action=append_baseline_action,
                                                 residual_penalty=residual_penalty,
                                                 observation_keys=observation_keys, expert=expert,
                                                 authority=authority)
        gym.Wrapper.__init__(self, env)
        n_act = env.action_space.shape[0]
        self.residual = res = _Residual(env, 1, True, env.unwrapped, env.observation_space, n_act, baseline, alpha,
                                        append_baseline_action, residual_penalty, observation_keys, expert,
                                        authority)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self.observation_space = res.observation_space

    def reset(self, **kwargs: Any):
        """Reset the env; the observation carries the baseline's action when asked."""
        obs, info = self.env.reset(**kwargs)
        if self.authority is not None:
            self.authority.reset()
        obs = self.residual.augment(np.asarray(obs)[None])[0]
        if self.expert is not None:
            info["expert_residual"] = self.residual.expert_residual[0]
        return obs, info

    def step(self, action: Any):
        """Act with clip(baseline + α·residual, −1, 1); the info reports both parts."""
        res = self.residual
        r = _check_residual(action, self.action_space.shape)
        base, g = res.base_action[0], float(res.g[0])
        obs, reward, terminated, truncated, info = self.env.step(res.action(r[None])[0])
        info["baseline_action"] = base
        info["residual"] = r
        if self.authority is not None:
            info["residual_authority"] = g
        if self.residual_penalty:
            penalty = float(res.penalty(r[None])[0])
            info["reward_residual"] = penalty
            reward = float(reward) + penalty
        obs = res.augment(np.asarray(obs)[None])[0]
        if self.expert is not None:
            info["expert_residual"] = res.expert_residual[0]
        return obs, reward, terminated, truncated, info


class ResidualVectorWrapper(_ResidualSettings, gym.vector.VectorWrapper):
    """The same on a Gymnasium vector env: one batched baseline call per step for all sub-envs."""

    def __init__(self, env: gym.vector.VectorEnv, baseline: BaselinePolicy | str | None = None, alpha: float = 0.3,
                 append_baseline_action: bool = True, residual_penalty: float = 0.0,
                 observation_keys: list[str] | None = None, expert: Any = None,
                 authority: dict[str, Any] | None = None) -> None:
        super().__init__(env)
        n_act = env.single_action_space.shape[0]
        base_env = env.unwrapped  # omni_gym's native vector env (its core's attributes read through)
        if not hasattr(base_env, "core") and getattr(env, "envs", None):
            base_env = env.envs[0].unwrapped  # a SyncVectorEnv of omni_gym envs
        self.residual = res = _Residual(env, env.num_envs, False, base_env, env.single_observation_space, n_act,
                                        baseline, alpha, append_baseline_action, residual_penalty, observation_keys,
                                        expert, authority)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, env.num_envs)
        self.single_observation_space = res.observation_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, env.num_envs)
        self._autoreset = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self._next_step = self._autoreset == gym.vector.AutoresetMode.NEXT_STEP
        self._restarting = np.zeros(env.num_envs, dtype=bool)

    def reset(self, **kwargs: Any):
        """Reset the vector env; observations carry the baseline's actions when asked."""
        res = self.residual
        obs, info = self.env.reset(**kwargs)
        mask = (kwargs.get("options") or {}).get("reset_mask")  # a partial reset (autoreset disabled)
        rows = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self._restarting[rows] = False
        saved = None
        if self.authority is not None:
            saved = self.authority.state() if not rows.all() else None
            self.authority.reset(rows)
        obs = res.augment(obs)
        if saved is not None:  # the rows that go on keep their authority: no extra step of its filters
            self.authority.set_state(saved, ~rows)
            res.g[~rows] = saved["g"][~rows]
        if self.expert is not None:
            info = {**info, "expert_residual": res.expert_residual,
                    "_expert_residual": np.ones(self.num_envs, dtype=bool)}
        return obs, info

    def step(self, actions: Any):
        """Act with clip(baseline + α·residual, −1, 1) for every sub-env."""
        res = self.residual
        r = _check_residual(actions, self.action_space.shape, "residual actions")
        base, g = res.base_action, res.g
        obs, reward, terminated, truncated, info = self.env.step(res.action(r))
        # with next-step autoreset, sub-envs that ended last step only restarted now: no residual acted
        acted = ~self._restarting
        info = dict(info)
        info["baseline_action"], info["_baseline_action"] = base, acted.copy()
        info["residual"], info["_residual"] = r, acted.copy()
        if self.authority is not None:
            info["residual_authority"], info["_residual_authority"] = g, acted.copy()
            # rows whose returned observation starts a new episode: next-step autoreset, the rows restarted
            # now; same-step, the rows that ended now
            # (autoreset disabled: none; reset(options={"reset_mask": ...}) restarts them)
            if self._autoreset != gym.vector.AutoresetMode.DISABLED:
                self.authority.reset(self._restarting.copy() if self._next_step else (terminated | truncated))
        if self.residual_penalty:
            penalty = np.where(acted, res.penalty(r), 0.0)
            info["reward_residual"], info["_reward_residual"] = penalty, acted.copy()
            reward = reward + penalty
            if "final_info" in info:  # same-step autoreset: the finished episodes' terms still sum up
                done = info["_final_info"]
                info["final_info"] = {**info["final_info"], "reward_residual": penalty.copy(),
                                      "_reward_residual": done.copy()}
        self._restarting = (terminated | truncated) if self._next_step else np.zeros(self.num_envs, dtype=bool)
        if (self.append_baseline_action or res.index is not None) and "final_obs" in info:
            # same-step autoreset: the last observations of finished episodes, in this wrapper's space
            final = info["final_obs"].copy()
            for i in np.flatnonzero(info["_final_obs"]):
                last = np.asarray(final[i])[None]
                final[i] = res.view(last, res.baseline_actions(last))[0]
            info["final_obs"] = final
        obs = res.augment(obs)
        if self.expert is not None:  # for the observations returned now (a restarted episode's first one too)
            info["expert_residual"] = res.expert_residual
            info["_expert_residual"] = np.ones(self.num_envs, dtype=bool)
        return obs, reward, terminated, truncated, info
