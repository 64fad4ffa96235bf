"""RLlib's current API stack on omni_gym: env runners building the native batched env with the residual
wrapper (omni_gym.rllib), and the recipe script training a few iterations with two env runners."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("ray.rllib", reason="the ray extra (pip install -e '.[ray]'); CI installs it")

from omni_gym.rllib import make_vector_env  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ENV = "omni_gym/YoubotBaseTracking-v0"


def test_an_env_runner_gets_the_native_batched_env_with_the_residual():
    venv = make_vector_env({"env_id": ENV, "num_envs": 3, "env_kwargs": {"wheel_model": "ideal"},
                            "wrapper_kwargs": {"alpha": 1.0, "observation_keys": ["pose_error"]}})
    core = venv.unwrapped.core
    assert core.n == 3 and type(core.physics).__name__ == "BatchPhysics"  # one mujoco.batch for the runner
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 3 + 3)  # the pose error and the baseline's action
    # a zero residual is the baseline: the robots track
    for _ in range(50):
        obs, *_ = venv.step(np.zeros((3, 3), dtype=np.float32))
    assert np.abs(obs[:, :2]).max() < 0.2
    with pytest.raises(ValueError, match="unknown env_config keys"):
        make_vector_env({"env_id": ENV, "scenrio": "all"})
    with pytest.raises(ValueError, match="env_id"):
        make_vector_env({})


def test_the_recipe_trains_with_two_env_runners(tmp_path):
    from baselines import train_rllib

    cfg = yaml.safe_load((ROOT / "configs" / "base_residual_ppo_errors.yaml").read_text())
    cfg["env_kwargs"].update(wheel_model="ideal", episode_duration=1.0)
    cfg["hyperparams"].update(n_steps=64, batch_size=64, n_epochs=1)
    config = tmp_path / "quick.yaml"
    config.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    assert train_rllib.main(["--config", str(config), "--env-runners", "2", "--envs-per-runner", "2",
                             "--iterations", "2", "--out", str(out)]) == 0
    info = json.loads((out / "train_info.json").read_text())
    assert info["env_steps"] == 2 * 64 * 2 * 2  # iterations × fragment × runners × envs
    assert info["env_steps_per_s"] > 0
    assert (out / "checkpoint").is_dir()
