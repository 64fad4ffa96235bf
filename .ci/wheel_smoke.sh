#!/usr/bin/env bash
# Build omni_gym's wheel, install it with the train extra in a fresh virtual environment (no checkout on the
# path), and use it from a folder outside the checkout: the envs by id, a shipped scenario by name, the
# baseline controller, the native vector env, a shipped policy (omni_gym.pretrained); and `import omni_gym`
# must not pull in torch or stable-baselines3.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
repo=$(pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
.venv/bin/python -m pip wheel --quiet --no-deps --no-build-isolation -w "$work/dist" .
${PYTHON:-python3} -m venv "$work/venv"
# torch==2.13.0 is a local CPU wheel on the project machines; elsewhere the extra takes PyPI's torch
"$work/venv/bin/python" -m pip install --quiet torch==2.13.0 2>/dev/null || true
whl=$(ls "$work"/dist/omni_gym-*.whl)
"$work/venv/bin/python" -m pip install --quiet "$whl[train]"
cd "$work"
MUJOCO_GL=${MUJOCO_GL:-egl} "$work/venv/bin/python" - "$repo" <<'PY'
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import omni_gym
from omni_gym import make_baseline
from omni_gym.config import scenario_names

repo = Path(sys.argv[1]).resolve()
where = Path(omni_gym.__file__).resolve()
assert repo not in where.parents, f"omni_gym imported from the checkout: {where}"
assert {"nominal", "all", "randomized"} <= set(scenario_names()), scenario_names()
for env_id in omni_gym.ENV_IDS:
    env = gym.make(env_id, scenario="all")
    obs, info = env.reset(seed=0)
    policy = make_baseline(env)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
    assert np.isfinite(obs).all() and not info["diverged"], env_id
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", scenario="randomized")
    venv.reset(seed=0)
    venv.step(np.zeros(venv.action_space.shape, np.float32))
    venv.close()
heavy = sorted({"torch", "stable_baselines3", "pydantic"} & set(sys.modules))
assert not heavy, f"import omni_gym pulled in {heavy}"
import omni_gym.pretrained

for env_id in omni_gym.ENV_IDS:
    shipped = omni_gym.pretrained.load(env_id)
    assert repo not in shipped.folder.parents, shipped.folder
    env = shipped.make_env(scenario="all")
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(shipped.predict(obs))
    assert np.isfinite(obs).all() and not info["diverged"], env_id
print(f"wheel smoke test passed: omni_gym {omni_gym.__version__} from {where.parent}")
PY
