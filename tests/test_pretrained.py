"""The shipped policies as package data (``omni_gym.pretrained``): they load by env id without the repository's
scripts, act as ``baselines.common.load_run`` loads them, and track better than the baseline. About 15 s."""

from __future__ import annotations

import numpy as np
import pytest

import omni_gym
import omni_gym.pretrained
from baselines.common import PRETRAINED, load_run, policy_folder
from omni_gym.config import ConfigError


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_the_shipped_policy_loads_by_env_id_and_acts_as_the_scripts_load_it(env_id):
    shipped = omni_gym.pretrained.load(env_id)
    assert shipped.env_id == env_id and shipped.folder == omni_gym.pretrained.shipped()[env_id]
    assert shipped.folder.parent == omni_gym.pretrained.FOLDER and "authority" in shipped.wrapper_kwargs
    run = load_run(shipped.folder)
    env = shipped.make_env(scenario="delay_noise")
    obs, _ = env.reset(seed=1)
    batch = np.random.default_rng(0).normal(size=(64, obs.size)).astype(np.float32) + obs
    np.testing.assert_array_equal(shipped.predict(batch), run.predict(batch))
    for _ in range(50):
        obs, reward, terminated, truncated, info = env.step(shipped(obs))
    assert np.isfinite(obs).all() and not info["diverged"] and info["residual_authority"] >= 0.0
    env.close()


@pytest.mark.parametrize("reference", ["paper", "lissajous"])
def test_the_shipped_vehicle_policy_tracks_better_than_the_baseline(reference):
    """Physics, not formulas: 8 s of the paper's lemniscate, and of a Lissajous curve drawn from a seed
    training never used, under delay and noise: the shipped residual against the same wrapper with α = 0
    (the paper's controller)."""
    shipped = omni_gym.pretrained.load("omni_gym/YoubotBaseTracking-v0")
    errors = {}
    for name, alpha in (("baseline", 0.0), ("shipped", None)):
        env = shipped.make_env(scenario="delay_noise", episode_duration=8.0, reference=reference)
        if alpha is not None:
            env.alpha = alpha
        obs, _ = env.reset(seed=1_000_100)
        err = []
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(shipped(obs))
            err.append(info["position_error"])
            done = terminated or truncated
        errors[name] = float(np.sqrt(np.mean(np.square(err[200:]))))  # after the 2 s start transient
        env.close()
    assert errors["shipped"] < 0.8 * errors["baseline"], errors


def test_the_safe_vehicle_folder_is_the_trained_one_behind_its_authority(tmp_path):
    """``policy_folder`` rebuilds the shipped vehicle folder from the network as trained and the shipped
    authority: the same weights, byte for byte, the same config, the same actions."""
    shipped = PRETRAINED / "base_residual_ppo_smooth_safe"
    authority = omni_gym.pretrained.load("base_residual_ppo_smooth_safe").wrapper_kwargs["authority"]
    assert authority["slip_trip"] == 1.0
    out = policy_folder(PRETRAINED / "base_residual_ppo_smooth", tmp_path / "safe", authority)
    for name in ("policy.npz", "normalizer.npz", "resolved_scenario.yaml"):
        assert (out / name).read_bytes() == (shipped / name).read_bytes(), name
    assert load_run(out).config == load_run(shipped).config
    assert load_run(PRETRAINED / "base_residual_ppo_smooth").config.wrapper_kwargs.get("authority") is None
    with pytest.raises(ConfigError, match="no policy.npz"):
        policy_folder(tmp_path / "nowhere", tmp_path / "x")


def test_unknown_names_are_refused():
    with pytest.raises(ConfigError, match=r"no shipped policy 'omni_gym/Youbot-v9'; env ids: .*folders: "):
        omni_gym.pretrained.load("omni_gym/Youbot-v9")
    assert "base_residual_ppo_errors" in omni_gym.pretrained.names()
    assert omni_gym.pretrained.load("base_residual_ppo_errors").wrapper_kwargs.get("authority") is None


def test_the_safe_normaliser_is_sb3s():
    """``Normalizer`` (statistics read without a pickle) normalises exactly as SB3's ``VecNormalize`` (which
    hands the policy float32; the policy casts ours to float32 the same way)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from baselines.common import make_env
    from omni_gym.policy_files import Normalizer

    venv = VecNormalize(DummyVecEnv([lambda: make_env("omni_gym/YoubotBaseTracking-v0", {"wheel_model": "ideal"},
                                                      "nominal", True, {})]), norm_reward=False, clip_obs=3.0)
    venv.reset()
    for _ in range(30):
        venv.step(np.zeros((1, 3), np.float32))
    obs = np.random.default_rng(0).normal(0.0, 5.0, (16, venv.observation_space.shape[0]))
    np.testing.assert_array_equal(Normalizer.of(venv).normalize(obs).astype(np.float32), venv.normalize_obs(obs))
    venv.close()
