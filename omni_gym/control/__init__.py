"""Controllers: the nominal model (eqs. 36–39) and the paper's computed-torque laws as policies."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from omni_gym.control.controllers import BaselinePolicy, VehicleComputedTorque, WholeBodyComputedTorque
from omni_gym.control.nominal import NominalModel

__all__ = ["BaselinePolicy", "NominalModel", "VehicleComputedTorque", "WholeBodyComputedTorque", "make_baseline"]


def _unwrapped(env: Any) -> Any:
    """The omni_gym env under any wrappers (single or native vector: both have the ``core``); for
    another vector env, its first sub-env's."""
    if isinstance(env, gym.vector.VectorEnv):
        if hasattr(env.unwrapped, "core"):  # omni_gym's native vector env
            return env.unwrapped
        envs = getattr(env, "envs", None)
        if envs is not None:  # SyncVectorEnv (and vector wrappers forwarding .envs)
            return envs[0].unwrapped
        return env.get_attr("unwrapped")[0]  # AsyncVectorEnv: a pickled copy of the sub-env
    return getattr(env, "unwrapped", env)


def make_baseline(env: Any, **gains: Any) -> BaselinePolicy:
    """The paper's controller for ``env`` (an omni_gym env, any wrapper of one, or a vector env).

    Returns a policy mapping an observation (or a batch) to an action in ``env``'s action space:
    :class:`VehicleComputedTorque` for YoubotBaseTracking, :class:`WholeBodyComputedTorque` for
    YoubotWholeBodyTracking. Keyword arguments are the controller's gains and options; for the whole
    body, ``anticipate=True`` sets ``preview_at`` from an env with ``reference_preview`` (the
    anticipating expert of :class:`WholeBodyComputedTorque`).
    """
    from omni_gym.envs.base_tracking_v0 import BaseTrackingCore
    from omni_gym.envs.whole_body_tracking_v0 import WholeBodyCore

    env_type = type(_unwrapped(env)).__name__
    base = getattr(_unwrapped(env), "core", None)
    kind = type(base)
    if not issubclass(kind, (BaseTrackingCore, WholeBodyCore)):
        raise TypeError(f"no baseline for {env_type}; expected an omni_gym youBot environment")
    scale, mode, params = base.action_scale, base.action_mode, base.params
    if issubclass(kind, BaseTrackingCore):
        if gains.pop("anticipate", False):
            raise ValueError("anticipate is for the whole-body env (its reference_preview); the vehicle's "
                             "controller has no such option")
        gains.setdefault("observation_size", base.observation_space.shape[0])  # more with base-frame errors
        return VehicleComputedTorque(scale, mode, params, arm_q=params.arm.home_q, **gains)
    if issubclass(kind, WholeBodyCore):
        gains.setdefault("observation_size", base.observation_space.shape[0])  # more with base-frame or preview errors
        anticipate = gains.pop("anticipate", False)
        if not isinstance(anticipate, bool):
            raise ValueError(f"anticipate must be true or false; got {anticipate!r}")
        if anticipate:
            if base.preview_at is None:
                raise ValueError("anticipate=True needs the env's reference_preview (> 0 s): the observation has no "
                                 "preview of the reference to anticipate")
            gains["preview_at"] = base.preview_at
        return WholeBodyComputedTorque(scale, mode, params, **gains)
    raise TypeError(f"no baseline for {env_type}; expected an omni_gym youBot environment")
