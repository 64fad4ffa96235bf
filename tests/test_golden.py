"""The env core against golden rollouts recorded before it was rewritten (``tests/golden/record.py``).

Each case reruns one recorded rollout (an env × plant × scenario × seed, the paper's controller acting,
through a reset), as a single env and as a native vector env of one, and must reproduce its observations, rewards, terminations, truncations and info to
1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest
from golden.record import CASES, OUT, SEEDS, case_name, rollout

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
    now = rollout(env_id, wheel_model, scenario, seed, vector=vector)
    assert sorted(now) == sorted(recorded), f"keys differ: {sorted(set(now) ^ set(recorded))}"
    assert now["terminated"].sum() + now["truncated"].sum() >= 1, "the rollout must go through a reset"
    for k, v in recorded.items():
        assert now[k].shape == v.shape, f"{name} {k}: shape {now[k].shape} != {v.shape}"
        np.testing.assert_allclose(now[k], v, rtol=0, atol=TOL, err_msg=f"{name} {k}")
