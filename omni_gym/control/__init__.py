"""Controllers: the nominal model (eqs. 36–39) and the paper's computed-torque laws as policies."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from omni_gym.control.controllers import BaselinePolicy, VehicleComputedTorque, WholeBodyComputedTorque
from omni_gym.control.nominal import NominalModel

__all__ = ["BaselinePolicy", "NominalModel", "VehicleComputedTorque", "WholeBodyComputedTorque", "make_baseline"]


def _env_attr(env: Any, name: str) -> Any:
    if isinstance(env, gym.vector.VectorEnv):
        return env.get_attr(name)[0]
    return getattr(env.unwrapped, name)


def make_baseline(env: Any, **gains: Any) -> BaselinePolicy:
    """The paper's controller for ``env`` (an omni_gym env, any wrapper of one, or a vector env).

    Returns a policy mapping an observation (or a batch) to an action in ``env``'s action space:
    :class:`VehicleComputedTorque` for YoubotBaseTracking, :class:`WholeBodyComputedTorque` for
    YoubotWholeBodyTracking. Keyword arguments are the controller's gains and options.
    """
    from omni_gym.envs.base_tracking_v0 import YoubotBaseTrackingEnv
    from omni_gym.envs.whole_body_tracking_v0 import YoubotWholeBodyTrackingEnv

    kind = _env_attr(env, "__class__")
    scale = _env_attr(env, "action_scale")
    mode = _env_attr(env, "action_mode")
    params = _env_attr(env, "params")
    if issubclass(kind, YoubotBaseTrackingEnv):
        return VehicleComputedTorque(scale, mode, params, arm_q=params.arm.home_q, **gains)
    if issubclass(kind, YoubotWholeBodyTrackingEnv):
        return WholeBodyComputedTorque(scale, mode, params, **gains)
    raise TypeError(f"no baseline for {kind.__name__}; expected an omni_gym youBot environment")
