"""Record the golden rollouts that the env core is held to (``tests/test_golden.py``).

Both envs × both plants × the ``nominal`` and ``all`` scenarios × 3 seeds, 600 control steps each with
4 s episodes (one reset at step 400), the paper's controller (``make_baseline``) acting. Each rollout
keeps every step's action, reward, termination, truncation, stage and errors, and every 10th step's
whole observation and numeric info, in float64. ``tests/test_golden.py`` replays the recorded actions
(so that the env is held alone, to 1e-9) and checks the controller on the recorded observations (to
the float32 rounding of its actions):

    python -m tests.golden.record            # writes tests/golden/rollouts.npz

The rollouts were recorded at e2d2efe, before the one core, through that main's batched env
(``vector=True``: a vector env of one, reset by hand). Its single env computed the same quantities in
another order (J_b⁺ as a matrix-vector product, the end-effector velocity from ``mj_jacSite`` rather
than ``cvel``); the closed loop amplifies those last-bit differences to up to 6e-8 over 600 steps
(rollers vehicle and ideal whole body), so a golden can only hold one of the two orders at 1e-9. The
one core follows the batched path, and ``tests/test_golden.py`` holds both the single env and the
vector env to it.

Re-recorded once since, when the model came to be built with ``mujoco.MjSpec`` (issue 15): the text MJCF
had rounded every number to 9 significant digits, the spec carries them whole. The compiled models agree
to 1e-8 in every field; replayed open loop, the rollers' contacts amplify the first step's 1.7e-9 to
0.2 over 600 steps (the ideal plant: 3e-8). With the baseline acting, the mean position error of every
case but the rollers under ``all`` was unchanged to 0.1 µm; under ``all`` it moved by 0.3 %.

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


class _VectorOfOne:
    """A native vector env of one sub-env behind the single env's API (reset by hand, no autoreset)."""

    def __init__(self, env_id: str, **kwargs) -> None:
        self.venv = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                                 autoreset_mode="disabled", **kwargs)

    def reset(self, seed=None):
        obs, info = self.venv.reset(seed=seed)
        return obs[0], {k: v[0] for k, v in info.items() if not k.startswith("_") and k != "scenario"}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.venv.step(action[None])
        return obs[0], reward[0], terminated[0], truncated[0], {k: v[0] for k, v in info.items()
                                                                  if not k.startswith("_")}

    def close(self):
        self.venv.close()


def rollout(env_id: str, wheel_model: str, scenario: str, seed: int, vector: bool = False,
            actions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One golden rollout (see the module docstring) of a single env, or with ``vector`` of a native vector
    env of one, as flat named arrays; the baseline acts, or with ``actions`` (STEPS, n_act) they are replayed."""
    kwargs = dict(wheel_model=wheel_model, episode_duration=DURATION, **load_scenario(scenario, env_id))
    env = _VectorOfOne(env_id, **kwargs) if vector else gym.make(env_id, **kwargs)
    policy = make_baseline(env.venv if vector else env)
    obs, info = env.reset(seed=seed)
    rows: dict[str, list[np.ndarray]] = {"obs": [obs], "action": [], "reward": [], "terminated": [], "truncated": []}
    sparse_info: dict[str, list[np.ndarray]] = {}
    dense_info: dict[str, list[np.ndarray]] = {k: [] for k in EVERY_STEP}
    for t in range(STEPS):
        action = policy(obs) if actions is None else actions[t].astype(np.float32)
        rows["action"].append(action)
        obs, reward, terminated, truncated, info = env.step(action)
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
            for k, v in rollout(env_id, wheel_model, scenario, seed, vector=True).items():
                arrays[f"{name}|{k}"] = v
            print("recorded", name)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
