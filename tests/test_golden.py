"""The env core and the controllers against golden rollouts recorded before the core was rewritten
(``tests/golden/record.py``: an env × plant × scenario × seed, the paper's controller acting, through a
reset).

- The env: each recorded rollout's actions replayed, as a single env and as a native vector env of one,
  must reproduce its observations, rewards, terminations, truncations and info to 1e-9.
- The controller: on each recorded observation, ``make_baseline`` must give the recorded action, to
  the float32 rounding of an action (1 ulp at |a| ≤ 1 is 1.2e-7).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from golden.record import CASES, DURATION, EVERY, OUT, SEEDS, case_name, rollout

from omni_gym.config import load_scenario
from omni_gym.control import make_baseline

TOL = 1e-9


@pytest.fixture(scope="module")
def golden():
    with np.load(OUT) as f:
        return dict(f)


@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("env_id, wheel_model, scenario", CASES)
def test_reproduces_the_golden_rollout(golden, env_id, wheel_model, scenario, seed, vector):
    name = case_name(env_id, wheel_model, scenario, seed)
    recorded = {k[len(name) + 1:]: v for k, v in golden.items() if k.startswith(name + "|")}
    assert recorded, f"no golden rollout {name}: re-record with python -m tests.golden.record"
    now = rollout(env_id, wheel_model, scenario, seed, vector=vector, actions=recorded["action"])
    assert sorted(now) == sorted(recorded), f"keys differ: {sorted(set(now) ^ set(recorded))}"
    assert now["terminated"].sum() + now["truncated"].sum() >= 1, "the rollout must go through a reset"
    for k, v in recorded.items():
        assert now[k].shape == v.shape, f"{name} {k}: shape {now[k].shape} != {v.shape}"
        np.testing.assert_allclose(now[k], v, rtol=0, atol=TOL, err_msg=f"{name} {k}")


@pytest.mark.parametrize("batched", [False, True], ids=["one", "batch"])
@pytest.mark.parametrize("env_id, wheel_model, scenario", CASES)
def test_controller_gives_the_golden_actions(golden, env_id, wheel_model, scenario, batched):
    """The observations of every 10th step (and the resets) against the actions taken there."""
    env = gym.make(env_id, wheel_model=wheel_model, episode_duration=DURATION, **load_scenario(scenario, env_id))
    policy = make_baseline(env)
    for seed in SEEDS:
        name = case_name(env_id, wheel_model, scenario, seed)
        obs, actions = golden[f"{name}|obs"], golden[f"{name}|action"]
        done = golden[f"{name}|terminated"].astype(bool) | golden[f"{name}|truncated"].astype(bool)
        # obs row k is the observation before the step of index EVERY·k (a reset adds a row, see record.py)
        steps, row, rows = [0], 1, [0]
        for t in range(actions.shape[0]):
            if t % EVERY == EVERY - 1:
                if t + 1 < actions.shape[0] and not done[t]:
                    steps.append(t + 1)
                    rows.append(row)
                row += 1
            if done[t]:
                if t + 1 < actions.shape[0]:
                    steps.append(t + 1)
                    rows.append(row)
                row += 1
        got = policy(obs[rows]) if batched else np.stack([policy(o) for o in obs[rows]])
        np.testing.assert_allclose(got, actions[steps], rtol=0, atol=2.5e-7, err_msg=name)
