"""One episode of a policy in an env: the loop that evaluation, the demo, the paper's figures, the gain
study and the videos share.

    from omni_gym.rollout import run_episode

    ep = run_episode(env, policy, seed=0, record=("time", "position_error"))
    rms = np.sqrt(np.mean(ep["position_error"] ** 2))

``record`` names ``info`` entries to keep after every step, stacked over the episode (``ep[key]``, first
axis the step); ``defaults`` gives the value of an entry that an ``info`` lacks (e.g. an env without the
residual wrapper has no ``residual_authority``). ``on_reset(obs, info)`` and ``on_step(k, obs, reward, info)``
see everything else (a video's frames, a printed trace). The soak test (``baselines.soak``) keeps its own
loop: it resets at random inside episodes and checks every output, which is not one episode of a policy.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Episode", "run_episode"]


@dataclass
class Episode:
    """What :func:`run_episode` saw."""

    steps: int
    terminated: bool
    truncated: bool
    """Truncated by the env (its time limit), not by ``max_steps``."""
    last_info: dict[str, Any]
    records: dict[str, np.ndarray]
    """Each recorded ``info`` entry, stacked over the steps (copies)."""

    def __getitem__(self, key: str) -> np.ndarray:
        return self.records[key]


def run_episode(env: Any, act: Callable[[Any], Any], *, seed: int | None = None, options: dict | None = None,
                record: Sequence[str] = (), defaults: dict[str, Any] | None = None,
                on_reset: Callable[[Any, dict], None] | None = None,
                on_step: Callable[[int, Any, float, dict], None] | None = None,
                max_steps: int | None = None) -> Episode:
    """Reset ``env`` (``seed``, ``options``), then step it with ``act(obs)`` until it terminates or truncates
    (or after ``max_steps``). Raises KeyError naming an entry of ``record`` that an ``info`` lacks and
    ``defaults`` does not give."""
    defaults = defaults or {}
    rows: dict[str, list] = {k: [] for k in record}
    obs, info = env.reset(seed=seed, options=options)
    if on_reset is not None:
        on_reset(obs, info)
    terminated = truncated = False
    k = 0
    for k in itertools.count(1):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        for key, rows_k in rows.items():
            if key in info:
                rows_k.append(np.copy(info[key]))
            elif key in defaults:
                rows_k.append(defaults[key])
            else:
                raise KeyError(f"info has no {key!r} to record (it has {', '.join(sorted(info))})")
        if on_step is not None:
            on_step(k, obs, reward, info)
        if terminated or truncated or (max_steps is not None and k >= max_steps):
            break
    return Episode(k, bool(terminated), bool(truncated), info, {key: np.asarray(v) for key, v in rows.items()})
