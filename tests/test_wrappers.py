"""Residual learning wrappers: a = clip(baseline(obs) + α·r, −1, 1).

Every check compares the wrapped env against an identical env driven by hand (``make_baseline`` on
the raw observation, same seed), so "the wrapper adds nothing but the residual" is tested exactly.
Warnings are errors throughout.
Episodes are tens of steps on the ideal plant (one rollers case), the file runs in a few seconds.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import omni_gym
from omni_gym import make_baseline
from omni_gym.wrappers import ResidualVectorWrapper, ResidualWrapper

pytestmark = pytest.mark.filterwarnings("error")

BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
N_OBS = {BASE_ID: 28, WB_ID: 67}
N_ACT = {BASE_ID: 3, WB_ID: 8}
STEPS = 25




def make(env_id: str = BASE_ID, wheel_model: str = "ideal", **kwargs) -> gym.Env:
    return gym.make(env_id, wheel_model=wheel_model, **kwargs)


class RecordObs(gym.Wrapper):
    """Records the observations the wrapped env returns (the raw ones, under ResidualWrapper)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.last_obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.last_obs = obs.copy()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.last_obs = obs.copy()
        return obs, reward, terminated, truncated, info


# ================================================================== zero residual = the baseline
@pytest.mark.parametrize("env_id, wheel_model", [(BASE_ID, "ideal"), (BASE_ID, "rollers"), (WB_ID, "ideal")])
@pytest.mark.parametrize("append", [True, False])
def test_zero_residual_reproduces_baseline(env_id, wheel_model, append):
    wrapped = ResidualWrapper(make(env_id, wheel_model), alpha=0.3, append_baseline_action=append)
    raw = make(env_id, wheel_model)
    policy = make_baseline(raw)
    n_obs, n_act = N_OBS[env_id], N_ACT[env_id]
    ow, _ = wrapped.reset(seed=7)
    oe, _ = raw.reset(seed=7)
    zero = np.zeros(n_act, dtype=np.float32)
    for _ in range(STEPS):
        np.testing.assert_array_equal(ow[:n_obs], oe)
        a = policy(oe)
        if append:
            np.testing.assert_array_equal(ow[n_obs:], a)
        ow, rw, tw, trw, iw = wrapped.step(zero)
        oe, re_, te, tre, ie = raw.step(a)
        assert rw == re_ and (tw, trw) == (te, tre)
        np.testing.assert_array_equal(iw["baseline_action"], a)
        np.testing.assert_array_equal(iw["clipped_action"], ie["clipped_action"])
        np.testing.assert_array_equal(iw["residual"], zero)
    np.testing.assert_array_equal(ow[:n_obs], oe)


@pytest.mark.parametrize("env_id", [BASE_ID, WB_ID])
@pytest.mark.parametrize("append", [True, False])
def test_observation_space(env_id, append):
    inner = make(env_id)
    env = ResidualWrapper(inner, append_baseline_action=append)
    n_obs, n_act = N_OBS[env_id], N_ACT[env_id]
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (n_act,), np.float32)
    if append:
        space = env.observation_space
        assert space.shape == (n_obs + n_act,) and space.dtype == inner.observation_space.dtype
        np.testing.assert_array_equal(space.low[:n_obs], inner.observation_space.low)
        np.testing.assert_array_equal(space.high[:n_obs], inner.observation_space.high)
        np.testing.assert_array_equal(space.low[n_obs:], -1.0)
        np.testing.assert_array_equal(space.high[n_obs:], 1.0)
    else:
        assert env.observation_space == inner.observation_space
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and obs.dtype == env.observation_space.dtype
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


# ====================================================================== the action composition
@pytest.mark.parametrize("env_id", [BASE_ID, WB_ID])
def test_action_is_clipped_sum(env_id):
    """a = clip(baseline + α·r, −1, 1): the env's clipped_action, with clipping actually happening."""
    alpha = 1.5  # large, so that clipping happens on both envs within a few steps
    rec = RecordObs(make(env_id))
    env = ResidualWrapper(rec, alpha=alpha)
    policy = make_baseline(make(env_id))
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    n_clipped = 0
    for _ in range(STEPS):
        expected_base = policy(rec.last_obs)
        r = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, _, _, _, info = env.step(r)
        base = info["baseline_action"]
        np.testing.assert_array_equal(base, expected_base)
        unclipped = base + alpha * r.astype(np.float64)
        expected = np.clip(unclipped, -1.0, 1.0).astype(np.float32)
        np.testing.assert_array_equal(info["clipped_action"], expected)
        np.testing.assert_array_equal(info["residual"], r)
        n_clipped += int((np.abs(unclipped) > 1).any())
    assert n_clipped > 0, "no step saturated: the clip was not exercised"


def test_baseline_none_is_alpha_scaling():
    alpha = 0.4
    env = ResidualWrapper(make(), baseline="none", alpha=alpha, append_baseline_action=True)
    assert env.baseline is None
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[N_OBS[BASE_ID]:], 0.0)
    rng = np.random.default_rng(1)
    for _ in range(5):
        r = rng.uniform(-1, 1, 3).astype(np.float32)
        obs, _, _, _, info = env.step(r)
        np.testing.assert_array_equal(info["baseline_action"], 0.0)
        np.testing.assert_allclose(info["clipped_action"], alpha * r, rtol=1e-6)
        np.testing.assert_array_equal(obs[N_OBS[BASE_ID]:], 0.0)
    # α = 1, no baseline: the residual is the action itself (the "scratch" configs)
    env = ResidualWrapper(make(), baseline="none", alpha=1.0, append_baseline_action=False)
    env.reset(seed=0)
    r = np.array([0.5, -1.0, 0.25], np.float32)
    _, _, _, _, info = env.step(r)
    np.testing.assert_array_equal(info["clipped_action"], r)


def test_custom_baseline_policy():
    env = ResidualWrapper(make(), baseline=lambda obs: np.full(3, 0.1), alpha=0.5)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[-3:], 0.1, rtol=1e-6)
    _, _, _, _, info = env.step(np.full(3, 0.2, np.float32))
    np.testing.assert_allclose(info["clipped_action"], 0.2, rtol=1e-6)


# ================================================= the baseline sees raw observations (normaliser outside)
def test_baseline_sees_raw_obs_under_normalize_observation():
    rec = RecordObs(make())
    res = ResidualWrapper(rec, alpha=0.3, append_baseline_action=True)
    env = gym.wrappers.NormalizeObservation(res)
    policy = make_baseline(make())
    obs, _ = env.reset(seed=11)
    n = N_OBS[BASE_ID]
    assert not np.allclose(obs[:n], rec.last_obs), "the normaliser did nothing: the test would be vacuous"
    for _ in range(10):
        raw = rec.last_obs
        expected = policy(raw)
        obs, _, _, _, info = env.step(np.zeros(3, np.float32))
        np.testing.assert_array_equal(info["baseline_action"], expected)
        np.testing.assert_array_equal(info["clipped_action"], expected)
        assert not np.allclose(obs[:n], rec.last_obs)


# ============================================================================== bad input
@pytest.mark.parametrize("bad", [
    np.array([np.nan, 0, 0], np.float32),
    np.array([0, np.inf, 0], np.float32),
    np.zeros(2, np.float32),
    np.zeros(4, np.float32),
    np.zeros((1, 3), np.float32),
])
def test_bad_residual_raises(bad):
    env = ResidualWrapper(make())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="residual action"):
        env.step(bad)


@pytest.mark.parametrize("alpha", [-0.1, float("nan"), float("inf")])
def test_bad_alpha_raises(alpha):
    with pytest.raises(ValueError, match="alpha"):
        ResidualWrapper(make(), alpha=alpha)
    with pytest.raises(ValueError, match="alpha"):
        ResidualVectorWrapper(gym.make_vec(BASE_ID, num_envs=1, vectorization_mode="sync", wheel_model="ideal"),
                              alpha=alpha)


def test_alpha_zero_allowed_and_bad_baseline_string():
    ResidualWrapper(make(), alpha=0.0)
    with pytest.raises(ValueError, match="baseline"):
        ResidualWrapper(make(), baseline="paper")


# ============================================================================ vector envs
def test_vector_wrapper_zero_residual_reproduces_per_env_baseline():
    venv = ResidualVectorWrapper(gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="sync", wheel_model="ideal"),
                                 alpha=0.3)
    assert venv.single_action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    assert venv.action_space.shape == (2, 3)
    assert venv.single_observation_space.shape == (31,) and venv.observation_space.shape == (2, 31)
    raws = [make() for _ in range(2)]
    policy = make_baseline(raws[0])
    obs, _ = venv.reset(seed=5)  # sub-envs seeded 5 and 6
    raw_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(raws)]
    assert obs.shape == (2, 31)
    for _ in range(STEPS):
        for i in range(2):
            np.testing.assert_array_equal(obs[i, :28], raw_obs[i])
            np.testing.assert_array_equal(obs[i, 28:], policy(raw_obs[i]))
        obs, rew, term, trunc, _ = venv.step(np.zeros((2, 3), np.float32))
        for i, e in enumerate(raws):
            raw_obs[i], r, *_ = e.step(policy(raw_obs[i]))
            assert rew[i] == r
    for bad in (np.zeros((2, 2)), np.zeros(3), np.full((2, 3), np.nan)):
        with pytest.raises(ValueError, match="residual actions"):
            venv.step(bad)
    venv.close()


def test_vector_wrapper_append_false():
    venv = ResidualVectorWrapper(gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="sync", wheel_model="ideal"),
                                 append_baseline_action=False)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 28) and venv.single_observation_space.shape == (28,)
    venv.close()


def test_vector_wrapper_baseline_none():
    venv = ResidualVectorWrapper(gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="sync", wheel_model="ideal"),
                                 baseline="none", append_baseline_action=False)
    venv.reset(seed=0)
    venv.close()


def test_sb3_dummy_vec_env_per_env_wrapper():
    venv = DummyVecEnv([lambda: ResidualWrapper(make(), alpha=0.2) for _ in range(2)])
    venv.seed(5)  # env i gets seed 5 + i
    obs = venv.reset()
    raws = [make() for _ in range(2)]
    policy = make_baseline(raws[0])
    raw_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(raws)]
    assert obs.shape == (2, 31)
    for _ in range(15):
        for i in range(2):
            np.testing.assert_array_equal(obs[i, :28], raw_obs[i])
        obs, rew, done, infos = venv.step(np.zeros((2, 3), np.float32))
        for i, e in enumerate(raws):
            a = policy(raw_obs[i])
            np.testing.assert_array_equal(infos[i]["baseline_action"], a)
            raw_obs[i], r, *_ = e.step(a)
            assert rew[i] == np.float32(r)
    venv.close()


# ================================================================================ checkers
@pytest.mark.parametrize("env_id", [BASE_ID, WB_ID])
@pytest.mark.parametrize("append", [True, False])
def test_sb3_check_env_on_wrapper(env_id, append):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = ResidualWrapper(make(env_id), append_baseline_action=append)
        sb3_check_env(env, warn=True)
        env.close()


def test_gymnasium_check_env_on_wrapper():
    """Gymnasium's checker, every warning an error except its notice that the env is wrapped (which is
    the point here). The close check re-creates the wrapped env from its spec."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=r".*is different from the unwrapped version")
        env = ResidualWrapper(make())
        gym_check_env(env, skip_render_check=True)
        env.close()


def test_wrapped_spec_can_be_remade():
    env = ResidualWrapper(make(), alpha=0.1)
    again = gym.make(env.spec)
    assert isinstance(again, ResidualWrapper) and again.alpha == 0.1


def test_registered_ids_cover_both_envs():
    assert set(N_OBS) == set(omni_gym.ENV_IDS)


# ============================================================================ observation_keys
def test_observation_keys_select_what_the_learner_sees():
    base = gym.make("omni_gym/YoubotBaseTracking-v0", wheel_model="ideal")
    env = ResidualWrapper(base, observation_keys=["pose_error", "velocity_error"])
    full = ResidualWrapper(gym.make("omni_gym/YoubotBaseTracking-v0", wheel_model="ideal"))
    obs, _ = env.reset(seed=1)
    obs_full, _ = full.reset(seed=1)
    assert env.observation_space.shape == (9,) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:6], obs_full[22:28])  # pose_error, velocity_error
    np.testing.assert_array_equal(obs[6:], obs_full[28:])  # the baseline action, from the full observation
    r = np.full(3, 0.1)
    for _ in range(3):
        o, *_ = env.step(r)
        o_full, *_ = full.step(r)
    np.testing.assert_array_equal(o, np.concatenate([o_full[22:28], o_full[28:]]))


def test_observation_keys_vector_wrapper_and_final_obs():
    venv = gym.make_vec("omni_gym/YoubotBaseTracking-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        wheel_model="ideal", autoreset_mode="same_step", episode_duration=0.03)
    env = ResidualVectorWrapper(venv, observation_keys=["pose_error"])
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 6) and env.single_observation_space.shape == (6,)
    for _ in range(3):
        obs, _, _, truncated, info = env.step(np.zeros((2, 3)))
    assert truncated.all() and all(f.shape == (6,) for f in info["final_obs"])


def test_observation_keys_base_frame_errors_batched():
    """The learner's base-frame errors come through the batched whole-body env; the baseline still acts."""
    kw = dict(wheel_model="ideal", include_base_frame_errors=True)
    keys = ["position_error_base", "velocity_error_base"]
    venv = gym.make_vec("omni_gym/YoubotWholeBodyTracking-v0", num_envs=2,
                        vectorization_mode="vector_entry_point", **kw)
    env = ResidualVectorWrapper(venv, observation_keys=keys)
    single = ResidualWrapper(gym.make("omni_gym/YoubotWholeBodyTracking-v0", **kw), observation_keys=keys)
    obs, _ = env.reset(seed=3)
    o, _ = single.reset(seed=3)
    assert obs.shape == (2, 17) and o.shape == (17,)
    for _ in range(20):
        obs, *_ = env.step(np.zeros((2, 8)))
        o, *_ = single.step(np.zeros(8))
    np.testing.assert_allclose(obs[0], o, atol=1e-6)
    assert np.abs(o[9:]).max() > 0  # the baseline's action, not zeros


def test_observation_keys_slice_of_a_part():
    """``q[3:]`` is the whole body's arm joints: the learner does not see where in the world the base is."""
    kw = dict(wheel_model="ideal", include_base_frame_errors=True)
    env = ResidualWrapper(gym.make("omni_gym/YoubotWholeBodyTracking-v0", **kw), observation_keys=["q[3:]", "qdot[:3]"])
    full = ResidualWrapper(gym.make("omni_gym/YoubotWholeBodyTracking-v0", **kw))
    obs, _ = env.reset(seed=2)
    obs_full, _ = full.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(8))
        obs_full, *_ = full.step(np.zeros(8))
    assert obs.shape == (5 + 3 + 8,) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:5], obs_full[3:8])  # q1 … q5
    np.testing.assert_array_equal(obs[5:8], obs_full[8:11])  # ẋ, ẏ, ψ̇
    assert np.abs(obs[5:8]).max() > 0


@pytest.mark.parametrize("keys, match", [(["pose"], "unknown observation_keys"), ("pose_error", "list of names"),
                                         ([], "list of names"), (["pose_error[1:"], "unknown observation_keys"),
                                         (["pose_error[2:2]"], r"pose_error has 3 entries; a slice \[a:b\] needs"),
                                         (["pose_error[:4]"], r"0 ≤ a < b ≤ 3"),
                                         (["pose[0:1]"], "unknown observation_keys")])
def test_observation_keys_bad_names(keys, match):
    with pytest.raises(ValueError, match=match):
        ResidualWrapper(gym.make("omni_gym/YoubotBaseTracking-v0", wheel_model="ideal"), observation_keys=keys)


# ========================================================================== expert (imitation labels)
EXPERT = {"anticipate": True, "max_position_error": 1.0}
PREVIEW_ENV = dict(wheel_model="ideal", reference_preview=0.5, regulation_end=0.1, episode_duration=0.5)


def test_expert_residual_is_the_expert_minus_the_baseline():
    """info["expert_residual"] labels the observation returned with it; acting with it (α = 2: no
    label is clipped) drives the env exactly as the expert does."""
    env = RecordObs(make(WB_ID, **PREVIEW_ENV))
    wrapped = ResidualWrapper(env, alpha=2.0, expert=EXPERT)
    expert, baseline = make_baseline(env, **EXPERT), make_baseline(env)
    driven = make(WB_ID, **PREVIEW_ENV)  # the expert alone
    obs_e, _ = driven.reset(seed=3)
    _, info = wrapped.reset(seed=3)
    n_differ = 0
    for _ in range(STEPS * 2):
        raw = env.last_obs
        np.testing.assert_allclose(raw, obs_e, atol=1e-5)  # float32 actions: equal to rounding
        want = np.clip((expert(raw) - baseline(raw)) / 2.0, -1, 1)
        np.testing.assert_allclose(info["expert_residual"], want, atol=1e-6)
        n_differ += bool(np.abs(want).max() > 1e-3)
        _, _, term, trunc, info = wrapped.step(info["expert_residual"].astype(np.float32))
        obs_e, *_ = driven.step(expert(obs_e))
        if term or trunc:
            break
    assert n_differ > 5  # the expert acts differently from the baseline here (the jump at 0.1 s)


def test_expert_residual_vector_wrapper_and_sb3_resets():
    """The batched env's labels through SB3VecEnv, across same-step autoresets: a restarted sub-env's
    label (for its first observation) is in ``reset_infos``, the finished one's in its info."""
    from baselines.common import make_native_vec_env
    from baselines.imitation import _current_labels

    venv = make_native_vec_env(WB_ID, {**PREVIEW_ENV, "episode_duration": 0.05}, "nominal", True,
                               {"alpha": 1.0, "append_baseline_action": False, "expert": EXPERT}, 2)
    probe = make(WB_ID, **PREVIEW_ENV)
    expert, baseline = make_baseline(probe, **EXPERT), make_baseline(probe)
    obs = venv.reset()
    labels = _current_labels(venv, None, None)
    resets = 0
    for _ in range(12):
        np.testing.assert_allclose(labels, np.clip(expert(obs) - baseline(obs), -1, 1), atol=1e-5)
        obs, _, dones, infos = venv.step(np.zeros((2, 8), np.float32))
        labels = _current_labels(venv, infos, dones)
        resets += int(dones.sum())
    assert resets >= 4
    venv.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"alpha": 0.0, "expert": EXPERT}, "alpha > 0"),
    ({"expert": "anticipate"}, "expert must be a policy"),
    ({"expert": {"bogus": 1}}, "not options of the env's controller"),
])
def test_expert_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ResidualWrapper(make(WB_ID, **PREVIEW_ENV), **kwargs)
    with pytest.raises(ValueError, match=match):
        ResidualVectorWrapper(gym.make_vec(WB_ID, num_envs=2, vectorization_mode="sync", **PREVIEW_ENV), **kwargs)
