"""Record the golden rollouts that the env core is held to (``tests/test_golden.py``).

Both envs × both plants × the ``nominal`` and ``all`` scenarios × 3 seeds, 600 control steps each with
4 s episodes (one reset at step 400), the paper's controller (``make_baseline``) acting. Each rollout
keeps every step's reward, termination, truncation, stage and RMS-relevant errors, and every 10th
step's whole observation and numeric info, in float64 (the test compares to 1e-9):

    python -m tests.golden.record            # writes tests/golden/rollouts.npz

Re-record only for a change of behaviour that is meant (a bug fixed), and say which in the commit.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import gymnasium as gym
import numpy as np

import omni_gym
from omni_gym.config import load_scenario
from omni_gym.control import make_baseline

OUT = Path(__file__).with_name("rollouts.npz")
STEPS, EVERY, DURATION, SEEDS = 600, 10, 4.0, (0, 1, 2)
CASES = list(itertools.product(omni_gym.ENV_IDS, ("rollers", "ideal"), ("nominal", "all")))
EVERY_STEP = ("position_error", "orientation_error", "stage", "time", "torque_scale", "action_clipped", "diverged")


def case_name(env_id: str, wheel_model: str, scenario: str, seed: int) -> str:
    return f"{env_id.split('/')[1]}|{wheel_model}|{scenario}|{seed}"


def rollout(env_id: str, wheel_model: str, scenario: str, seed: int) -> dict[str, np.ndarray]:
    """One golden rollout of a single env (see the module docstring), as flat named arrays."""
    env = gym.make(env_id, wheel_model=wheel_model, episode_duration=DURATION, **load_scenario(scenario, env_id))
    policy = make_baseline(env)
    obs, info = env.reset(seed=seed)
    rows: dict[str, list[np.ndarray]] = {"obs": [obs], "reward": [], "terminated": [], "truncated": []}
    sparse_info: dict[str, list[np.ndarray]] = {}
    dense_info: dict[str, list[np.ndarray]] = {k: [] for k in EVERY_STEP}
    for t in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rows["reward"].append(np.float64(reward))
        rows["terminated"].append(np.bool_(terminated))
        rows["truncated"].append(np.bool_(truncated))
        for k in EVERY_STEP:
            dense_info[k].append(np.asarray(info[k], dtype=np.float64))
        if t % EVERY == EVERY - 1:
            rows["obs"].append(obs)
            for k, v in info.items():
                if k != "scenario" and np.asarray(v).dtype != object:
                    sparse_info.setdefault(k, []).append(np.asarray(v, dtype=np.float64))
        if terminated or truncated:
            obs, info = env.reset()
            rows["obs"].append(obs)  # the reset observation of the next episode, right after the last one's
    env.close()
    out = {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}
    out.update({f"info/{k}": np.asarray(v) for k, v in dense_info.items()})
    out.update({f"info_every/{k}": np.asarray(v) for k, v in sparse_info.items()})
    return out


def main() -> None:
    arrays = {}
    for env_id, wheel_model, scenario in CASES:
        for seed in SEEDS:
            name = case_name(env_id, wheel_model, scenario, seed)
            for k, v in rollout(env_id, wheel_model, scenario, seed).items():
                arrays[f"{name}|{k}"] = v
            print("recorded", name)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
