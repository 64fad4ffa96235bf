"""omni_gym: Gymnasium environments for the KUKA youBot omnidirectional mobile manipulator in MuJoCo.

Importing the package registers the environments::

    import gymnasium as gym
    import omni_gym  # noqa: F401

    env = gym.make("omni_gym/YoubotBaseTracking-v0", wheel_model="rollers")

Layers, each importable on its own: :mod:`omni_gym.robot` (parameters, MJCF) →
:mod:`omni_gym.mapping` (J_b, J_b⁺) → :mod:`omni_gym.plant` → :mod:`omni_gym.tasks` →
:mod:`omni_gym.envs`.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__version__ = "0.2.0"

__all__ = ["__version__", "ENV_IDS", "make_baseline", "reference_families"]

ENV_IDS = ("omni_gym/YoubotBaseTracking-v0", "omni_gym/YoubotWholeBodyTracking-v0")

_ENTRY_POINTS = {
    "omni_gym/YoubotBaseTracking-v0": "omni_gym.envs.base_tracking_v0:YoubotBaseTrackingEnv",
    "omni_gym/YoubotWholeBodyTracking-v0": "omni_gym.envs.whole_body_tracking_v0:YoubotWholeBodyTrackingEnv",
}

_VECTOR_ENTRY_POINTS = {
    "omni_gym/YoubotBaseTracking-v0": "omni_gym.envs.vector_env:YoubotBaseTrackingVectorEnv",
    "omni_gym/YoubotWholeBodyTracking-v0": "omni_gym.envs.vector_env:YoubotWholeBodyTrackingVectorEnv",
}

for _env_id, _entry in _ENTRY_POINTS.items():
    if _env_id not in registry:
        # Episodes end by simulated time inside the env (episode_duration), so no TimeLimit step count.
        # vectorization_mode="vector_entry_point" gives the native batched env on mujoco.batch.
        register(id=_env_id, entry_point=_entry, vector_entry_point=_VECTOR_ENTRY_POINTS[_env_id],
                 max_episode_steps=None)


def make_baseline(env, **gains):
    """The paper's computed-torque controller for an omni_gym env, as a policy (obs → action).

    See :func:`omni_gym.control.make_baseline`.
    """
    from omni_gym.control import make_baseline as _make_baseline

    return _make_baseline(env, **gains)


def reference_families(env_id: str) -> list[str]:
    """The built-in names ``reference=`` takes for an env: ``"paper"`` and its random families.

    See :mod:`omni_gym.references` (and there, how to write a reference of your own).
    """
    from omni_gym.references import reference_families as _families

    return _families(env_id)
