"""Gymnasium-grade tests of the registered omni_gym environments.

Every test runs over every id in ``omni_gym.ENV_IDS`` × wheel model ("rollers", "ideal"), and
over the action modes ("wrench", "wheel_torque") where the action path matters. Warnings are errors
throughout (``pytestmark``): a Gymnasium or SB3 checker warning, or one from the passive env checker
that ``gymnasium.make`` adds, fails the test.

Episodes are short (tens of steps, ``episode_duration=`` where the end of an episode is tested); the
whole file runs in well under a minute on two cores.
"""

from __future__ import annotations

import math
import pickle
import re
import sys
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import omni_gym
from omni_gym.tasks import quat_errors

pytestmark = pytest.mark.filterwarnings("error")




BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
ENV_IDS = tuple(omni_gym.ENV_IDS)
WHEEL_MODELS = ("rollers", "ideal")
ACTION_MODES = ("wrench", "wheel_torque")

# What each env's documentation promises: action sizes per mode, generalized force, obs size.
EXPECTED = {
    BASE_ID: {"wrench": 3, "wheel_torque": 4, "n_arm": 0, "n_gf": 3, "n_obs": 28},
    WB_ID: {"wrench": 8, "wheel_torque": 9, "n_arm": 5, "n_gf": 8, "n_obs": 67},
}

INFO_SHAPES = {  # key -> shape (None: scalar)
    "wheel_torques": (4,),
    "base_pose": (3,),
    "base_twist": (3,),
    "reference": (3,),
    "position_error": None,
    "orientation_error": None,
    "torque_scale": None,
    "time": None,
}
REWARD_KEYS = {"reward_position", "reward_orientation", "reward_effort", "reward_divergence"}

env_ids = pytest.mark.parametrize("env_id", ENV_IDS, ids=lambda s: s.split("/")[-1])
wheel_models = pytest.mark.parametrize("wheel_model", WHEEL_MODELS)
action_modes = pytest.mark.parametrize("action_mode", ACTION_MODES)


@pytest.fixture
def make():
    """``make(env_id, **kwargs)`` → ``gymnasium.make`` env, closed at teardown."""
    envs = []

    def _make(env_id: str, **kwargs):
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()


def random_actions(env, n: int, seed: int = 0, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(low, high, size=(n, *env.action_space.shape)).astype(env.action_space.dtype)


def numeric_items(info: dict) -> dict[str, np.ndarray]:
    """The numeric / boolean entries of an info dict, as arrays."""
    out = {}
    for k, v in info.items():
        a = np.asarray(v)
        if a.dtype.kind in "biuf":
            out[k] = a
    return out


def assert_bitwise_equal(a, b, what: str = "") -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, \
        f"{what}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
    assert a.tobytes() == b.tobytes(), f"{what} differs:\n{a}\n{b}"


def assert_info_bitwise_equal(i1: dict, i2: dict) -> None:
    assert i1.keys() == i2.keys()
    n1, n2 = numeric_items(i1), numeric_items(i2)
    assert n1.keys() == n2.keys()
    for k in n1:
        assert_bitwise_equal(n1[k], n2[k], f"info[{k!r}]")


def rollout(env, actions, seed: int):
    """reset(seed), then step through ``actions``: the list of (obs, reward, term, trunc, info)."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def assert_rollouts_equal(r1, r2) -> None:
    assert len(r1) == len(r2)
    for k, (s1, s2) in enumerate(zip(r1, r2, strict=True)):
        assert_bitwise_equal(s1[0], s2[0], f"obs at step {k}")
        assert_bitwise_equal(float(s1[1]), float(s2[1]), f"reward at step {k}")
        assert (s1[2], s1[3]) == (s2[2], s2[3]), f"terminated/truncated at step {k}"
        assert_info_bitwise_equal(s1[4], s2[4])


def mujoco_state(env) -> dict[str, np.ndarray]:
    d = env.unwrapped.data
    return {"time": np.array(d.time), "qpos": d.qpos.copy(), "qvel": d.qvel.copy(),
            "act": d.act.copy(), "ctrl": d.ctrl.copy(), "qacc_warmstart": d.qacc_warmstart.copy(),
            "qfrc_applied": d.qfrc_applied.copy(), "xfrc_applied": d.xfrc_applied.copy()}


def obs_slices(env) -> dict[str, slice]:
    out, i = {}, 0
    for name, n in env.unwrapped.observation_structure.items():
        out[name] = slice(i, i + n)
        i += n
    return out


def dof(env, joint: str) -> int:
    return int(env.unwrapped.model.joint(joint).dofadr[0])


# ============================================================================ registration
def test_every_env_id_has_expectations():
    assert set(ENV_IDS) == set(EXPECTED), "a new env id needs its entry in EXPECTED"
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        assert gym.spec(env_id).max_episode_steps is None  # episodes end by simulated time


@env_ids
@wheel_models
@action_modes
def test_spaces(make, env_id, wheel_model, action_mode):
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    e = EXPECTED[env_id]
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (e[action_mode],), np.float32)
    assert env.observation_space.shape == (e["n_obs"],)
    assert env.observation_space.dtype == np.float64
    assert env.unwrapped.action_scale.shape == (e[action_mode],)
    assert env.unwrapped.wheel_model == wheel_model and env.unwrapped.action_mode == action_mode


# ============================================================================ API checkers
@env_ids
@wheel_models
@action_modes
def test_gymnasium_check_env(env_id, wheel_model, action_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, wheel_model=wheel_model, action_mode=action_mode)
        try:
            gym_check_env(env.unwrapped, skip_render_check=True)
        finally:
            env.close()


@env_ids
@wheel_models
@action_modes
def test_sb3_check_env(env_id, wheel_model, action_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, wheel_model=wheel_model, action_mode=action_mode)
        try:
            sb3_check_env(env, warn=True)
        finally:
            env.close()


# ======================================================================== seeding, reset, pickling
@env_ids
@wheel_models
def test_seeded_determinism(make, env_id, wheel_model):
    """Same seed and actions → bit-identical observations, rewards and numeric infos."""
    e1, e2 = make(env_id, wheel_model=wheel_model), make(env_id, wheel_model=wheel_model)
    actions = random_actions(e1, 50, seed=1)
    assert_rollouts_equal(rollout(e1, actions, seed=123), rollout(e2, actions, seed=123))


@env_ids
@wheel_models
def test_reset_seed(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model)
    o1, i1 = env.reset(seed=7)
    for a in random_actions(env, 5):
        env.step(a)
    o2, i2 = env.reset(seed=7)
    assert_bitwise_equal(o1, o2, "reset(seed=7) obs")
    assert_info_bitwise_equal(i1, i2)
    o3, _ = env.reset(seed=8)
    assert not np.array_equal(o1, o3), "different seeds must give different initial observations"
    # the reset noise reaches the base pose (and, with an arm, the joints)
    assert not np.array_equal(o1[:3], o3[:3])
    # unseeded resets continue the seeded stream: reproducible, and different from each other
    other = make(env_id, wheel_model=wheel_model)
    seq1 = [env.reset(seed=11)[0], env.reset()[0], env.reset()[0]]
    seq2 = [other.reset(seed=11)[0], other.reset()[0], other.reset()[0]]
    for a, b in zip(seq1, seq2, strict=True):
        assert_bitwise_equal(a, b, "unseeded reset after reset(seed=11)")
    assert not np.array_equal(seq1[1], seq1[2])


@env_ids
@wheel_models
def test_zero_noise_reset_is_seed_independent(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, reset_noise_scale=0.0)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert_bitwise_equal(o1, o2, "noise-free reset")
    assert np.all(o1[:3] == 0.0), "noise-free reset starts the base at the origin"


@env_ids
@wheel_models
def test_reset_restores_full_state(make, env_id, wheel_model):
    """After stepping, reset(seed) puts MuJoCo in the state of a fresh env's reset(seed), and the
    two envs then stay bit-identical."""
    used, fresh = make(env_id, wheel_model=wheel_model), make(env_id, wheel_model=wheel_model)
    used.reset(seed=0)
    for a in random_actions(used, 20, seed=2):
        used.step(a)
    assert not np.array_equal(used.unwrapped.data.qvel, 0.0)
    o_used, _ = used.reset(seed=5)
    o_fresh, _ = fresh.reset(seed=5)
    assert_bitwise_equal(o_used, o_fresh, "obs")
    s_used, s_fresh = mujoco_state(used), mujoco_state(fresh)
    for k in s_used:
        assert_bitwise_equal(s_used[k], s_fresh[k], f"data.{k}")
    actions = random_actions(used, 20, seed=3)
    assert_rollouts_equal(rollout(used, actions, seed=5), rollout(fresh, actions, seed=5))


@env_ids
@wheel_models
def test_pickle_roundtrip(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, action_mode="wheel_torque", reset_noise_scale=0.02)
    env.reset(seed=0)
    for a in random_actions(env, 5):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    try:
        u = clone.unwrapped
        assert (u.wheel_model, u.action_mode) == (wheel_model, "wheel_torque")
        assert u.reset_noise_scale == 0.02
        assert clone.action_space == env.action_space
        assert clone.observation_space == env.observation_space
        actions = random_actions(env, 20, seed=4)
        assert_rollouts_equal(rollout(env, actions, seed=9), rollout(clone, actions, seed=9))
    finally:
        clone.close()


# ============================================================================ vector envs
@env_ids
@wheel_models
def test_sync_vector_env(env_id, wheel_model):
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", wheel_model=wheel_model)
    try:
        n_obs, n_act = EXPECTED[env_id]["n_obs"], EXPECTED[env_id]["wrench"]
        obs, info = venv.reset(seed=0)
        assert obs.shape == (2, n_obs)
        assert not np.array_equal(obs[0], obs[1]), "sub-envs get different seeds"
        venv.action_space.seed(0)
        for _ in range(5):
            obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
        assert venv.action_space.shape == (2, n_act)
        assert obs.shape == (2, n_obs) and rew.shape == (2,) and term.shape == trunc.shape == (2,)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        assert not term.any() and not trunc.any()
        assert info["wheel_torques"].shape == (2, 4)
        assert info["generalized_force"].shape == (2, EXPECTED[env_id]["n_gf"])
    finally:
        venv.close()


def test_async_vector_env():
    venv = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="async", wheel_model="ideal")
    try:
        obs, _ = venv.reset(seed=0)
        assert obs.shape == (2, EXPECTED[BASE_ID]["n_obs"])
        venv.action_space.seed(0)
        for _ in range(3):
            obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
        assert np.isfinite(obs).all() and rew.shape == (2,) and not term.any()
        assert info["base_pose"].shape == (2, 3)
    finally:
        venv.close()


# ============================================================================ info and rewards
@env_ids
@wheel_models
@action_modes
def test_info_contents_and_reward_terms(make, env_id, wheel_model, action_mode):
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    u = env.unwrapped
    J_b = u.plant.mapping.J_b
    limit = u.plant.wheel_torque_limit
    n_arm = EXPECTED[env_id]["n_arm"]
    sl = obs_slices(env)
    obs, info = env.reset(seed=0)
    t_prev = info["time"]
    for k, a in enumerate(random_actions(env, 30, seed=5)):
        lo, hi = (v[0] for v in u.plant.wheel_torque_envelope(obs[sl["wheel_velocities"]][None]))  # at this
        # step's wheel speeds (the observation is the true state: no sensing model here)
        obs, reward, terminated, truncated, info = env.step(a)
        assert not terminated and not truncated
        assert isinstance(reward, float) and math.isfinite(reward)
        for key, shape in INFO_SHAPES.items():
            v = np.asarray(info[key])
            assert v.shape == (shape or ()), f"info[{key!r}] shape {v.shape}"
            assert np.isfinite(v).all(), f"info[{key!r}] = {v}"
        assert np.asarray(info["generalized_force"]).shape == (EXPECTED[env_id]["n_gf"],)
        assert isinstance(info["action_clipped"], bool) and isinstance(info["diverged"], bool)
        assert info["diverged"] is False
        assert 0.0 < info["torque_scale"] <= 1.0
        assert info["position_error"] >= 0.0 and info["orientation_error"] >= 0.0
        assert info["time"] == pytest.approx(t_prev + u.dt, abs=1e-9)
        t_prev = info["time"]
        # the reward terms add up to the reward
        terms = {key: v for key, v in info.items() if key.startswith("reward_")}
        assert set(terms) == REWARD_KEYS
        assert np.isclose(sum(terms.values()), reward, rtol=1e-12, atol=1e-12), (terms, reward)
        assert terms["reward_divergence"] == 0.0
        assert all(v <= 0.0 for v in terms.values())
        # generalized force = J_b τ_m (and the arm torques), wheel torques within the limit
        tau = np.asarray(info["wheel_torques"])
        gf = np.asarray(info["generalized_force"])
        np.testing.assert_allclose(gf[:3], J_b @ tau, rtol=1e-12, atol=1e-12)
        if n_arm:
            np.testing.assert_allclose(gf[3:], info["arm_torques"], rtol=0, atol=0)
            assert np.all(np.abs(gf[3:]) <= u.plant.arm_torque_limits * (1 + 1e-12))
        assert np.all(np.abs(tau) <= limit * (1 + 1e-12)), f"step {k}: {tau} exceeds ±{limit}"
        # info agrees with the plant and the observation
        # against MuJoCo's own: base_link's frame and velocity in its local frame (mj_objectVelocity)
        d, body = mujoco.MjData(u.model), u.model.body("base_link").id
        d.qpos[:], d.qvel[:] = u.data.qpos, u.data.qvel
        mujoco.mj_forward(u.model, d)
        R = d.xmat[body].reshape(3, 3)
        np.testing.assert_allclose(info["base_pose"], [*d.xpos[body][:2], math.atan2(R[1, 0], R[0, 0])], atol=1e-9)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(u.model, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)  # (angular, linear), world
        c, s_ = math.cos(info["base_pose"][2]), math.sin(info["base_pose"][2])  # the heading frame (x fwd, z up)
        np.testing.assert_allclose(info["base_twist"], [c * vel[3] + s_ * vel[4], c * vel[4] - s_ * vel[3], vel[2]],
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(info["base_twist"], obs[sl["base_twist"]])
        np.testing.assert_array_equal(info["reference"], obs[sl["reference_position"]])
        if action_mode == "wheel_torque":
            assert info["torque_scale"] == 1.0
            requested = a[:4].astype(np.float64) * limit
            expected = np.clip(requested, lo, hi)
            np.testing.assert_allclose(tau, expected, rtol=1e-15)
            assert info["action_clipped"] is bool(np.any(expected != requested))
        else:
            assert np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)


@env_ids
@wheel_models
@action_modes
def test_info_reports_applied_wheel_torques(make, env_id, wheel_model, action_mode):
    """Full forward drive spins the wheels up into the motor's torque-speed limit; info must report
    the torques the plant really applied (and flag the clipping)."""
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    u = env.unwrapped
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    a[:4 if action_mode == "wheel_torque" else 1] = 1.0  # all wheels forward / full Fx
    p, d = u.plant, u.data
    for _ in range(20):
        _, _, _, _, info = env.step(a)
        if p.ideal:  # what MuJoCo applied: the wrench J_b τ on the planar joints, less the gearbox damping
            speeds = p.mapping.J_b.T @ info["base_twist"]
            applied = np.linalg.lstsq(p.mapping.J_b, d.actuator_force[p.wrench_act], rcond=None)[0] \
                + p.params.base.wheel_damping * speeds
            np.testing.assert_allclose(info["wheel_torques"], applied, atol=1e-9)
        else:  # what MuJoCo applied at the wheel hinges
            applied = d.actuator_force[p.wheel_act]
            np.testing.assert_array_equal(info["wheel_torques"], applied)
        np.testing.assert_allclose(info["generalized_force"][:3], p.mapping.J_b @ info["wheel_torques"], atol=1e-9)
        if np.any(np.abs(applied) < p.wheel_torque_limit - 1e-9):
            assert info["action_clipped"] is True


@env_ids
@wheel_models
def test_wrench_saturation(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model)
    u = env.unwrapped
    n = env.action_space.shape[0]
    J_b, J_b_pinv = u.plant.mapping.J_b, u.plant.mapping.J_b_pinv
    limit = u.plant.wheel_torque_limit
    env.reset(seed=0)

    full = np.ones(n, np.float32)
    _, _, _, _, info = env.step(full)
    assert info["action_clipped"] is True
    assert info["torque_scale"] < 1.0
    tau = info["wheel_torques"]
    assert np.max(np.abs(tau)) == pytest.approx(limit, rel=1e-12)  # scaled exactly to the limit
    # scaling keeps the wrench's direction: F_applied = torque_scale · a ⊙ F_max
    np.testing.assert_allclose(info["generalized_force"][:3],
                               info["torque_scale"] * u.action_scale[:3], rtol=1e-10, atol=1e-10)

    tiny = np.full(n, 1e-3, np.float32)
    _, _, _, _, info = env.step(tiny)
    assert info["action_clipped"] is False
    assert info["torque_scale"] == 1.0

    a = np.array([0.01, -0.02, 0.015, 0.1, -0.2, 0.3, -0.4, 0.5][:n], np.float32)
    _, _, _, _, info = env.step(a)
    assert info["action_clipped"] is False and info["torque_scale"] == 1.0
    wrench = a[:3].astype(np.float64) * u.action_scale[:3]
    np.testing.assert_allclose(info["wheel_torques"], J_b_pinv @ wrench, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(info["generalized_force"][:3], wrench, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(J_b @ J_b_pinv, np.eye(3), atol=1e-12)
    if n > 3:
        np.testing.assert_allclose(info["arm_torques"], a[3:] * u.action_scale[3:], rtol=1e-15)


@env_ids
@wheel_models
@action_modes
def test_out_of_box_action_is_clipped(make, env_id, wheel_model, action_mode):
    """An action outside [−1, 1] is clipped to the box (and reported), never beyond the limits."""
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    u = env.unwrapped
    u.reset(seed=0)
    n = env.action_space.shape[0]
    _, _, _, _, info = u.step(np.full(n, 3.0))
    assert info["action_clipped"] is True
    np.testing.assert_array_equal(info["clipped_action"], np.ones(n))
    assert np.all(np.abs(info["wheel_torques"]) <= u.plant.wheel_torque_limit * (1 + 1e-12))
    if action_mode == "wheel_torque":
        np.testing.assert_allclose(info["wheel_torques"], np.full(4, u.plant.wheel_torque_limit))


@env_ids
@wheel_models
def test_wheel_torque_mode(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, action_mode="wheel_torque")
    u = env.unwrapped
    assert env.action_space.shape == (EXPECTED[env_id]["wheel_torque"],)
    env.reset(seed=0)
    a = random_actions(env, 1, seed=6)[0]
    _, _, _, _, info = env.step(a)
    limit = u.plant.wheel_torque_limit
    np.testing.assert_allclose(info["wheel_torques"], a[:4].astype(np.float64) * limit, rtol=1e-15)
    np.testing.assert_allclose(info["generalized_force"][:3],
                               u.plant.mapping.J_b @ info["wheel_torques"])
    if EXPECTED[env_id]["n_arm"]:
        np.testing.assert_allclose(info["arm_torques"], a[4:] * u.plant.arm_torque_limits,
                                   rtol=1e-15)


# ============================================================================ bad input
@env_ids
@wheel_models
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(make, env_id, wheel_model, bad):
    env = make(env_id, wheel_model=wheel_model)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    t0 = env.unwrapped.data.time
    qpos0 = env.unwrapped.data.qpos.copy()
    a = np.zeros(n, np.float32)
    a[2] = bad
    with pytest.raises(ValueError, match=r"\b2\b"):
        env.step(a)
    a = np.zeros(n)
    a[0], a[n - 1] = bad, bad
    with pytest.raises(ValueError, match=rf"\[0, {n - 1}\]"):
        env.unwrapped.step(a)
    # a rejected action does not touch the simulation, and the env stays usable
    assert env.unwrapped.data.time == t0
    np.testing.assert_array_equal(env.unwrapped.data.qpos, qpos0)
    obs, _, terminated, _, _ = env.step(np.zeros(n, np.float32))
    assert np.isfinite(obs).all() and not terminated


@env_ids
@wheel_models
@action_modes
def test_wrong_action_shape_raises(make, env_id, wheel_model, action_mode):
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    expected = re.escape(str((n,)))
    for bad in (np.zeros(n + 1), np.zeros(n - 1), np.zeros((1, n)), 0.0):
        with pytest.raises(ValueError, match=expected):
            env.unwrapped.step(bad)
    with pytest.raises(ValueError, match=expected):
        env.step(np.zeros(n + 1, np.float32))  # through the wrappers too
    with pytest.raises(ValueError):
        env.unwrapped.step(["a"] * n)


@env_ids
def test_unknown_wheel_model_raises(env_id):
    with pytest.raises(ValueError, match="bogus") as err:
        gym.make(env_id, wheel_model="bogus")
    for valid in WHEEL_MODELS:
        assert valid in str(err.value)


@env_ids
def test_unknown_action_mode_raises(env_id):
    with pytest.raises(ValueError, match="bogus") as err:
        gym.make(env_id, action_mode="bogus")
    for valid in ACTION_MODES:
        assert valid in str(err.value)


@env_ids
@pytest.mark.parametrize("kwargs", [
    {"frame_skip": 0}, {"frame_skip": 1.5}, {"physics_dt": 0.0}, {"episode_duration": 0.0},
    {"reset_noise_scale": -0.1}, {"render_mode": "bogus"},
], ids=lambda kw: "-".join(f"{k}={v}" for k, v in kw.items()))
def test_bad_constructor_arguments_raise(env_id, kwargs):
    # the class itself: gym.make warns (an error here) before the env sees a bad render_mode
    env_cls = load_env_creator(gym.spec(env_id).entry_point)
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        env_cls(wheel_model="ideal", **kwargs)


@env_ids
@wheel_models
def test_reset_options_rejected(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model)
    with pytest.raises(ValueError, match="x"):
        env.reset(seed=0, options={"x": 1})
    obs, _ = env.reset(seed=0, options={})  # empty options are fine
    assert np.isfinite(obs).all()


# ============================================================================ divergence
def _poke_huge_arm_velocity(env):
    u = env.unwrapped
    u.data.qvel[dof(env, u.params.arm.joints[0].name)] = 1e12  # MuJoCo auto-resets


def _poke_nan_arm_position(env):
    u = env.unwrapped
    u.data.qpos[u.model.joint(u.params.arm.joints[2].name).qposadr[0]] = np.nan  # MuJoCo resets


def _poke_beyond_obs_bound(env):
    """Finite for MuJoCo, but beyond the observation bound: the env's own divergence check."""
    u = env.unwrapped
    if u.wheel_model == "ideal":
        u.data.qvel[dof(env, "base_x")] = 1e6
    else:
        u.data.qvel[dof(env, u.params.arm.joints[4].name)] = 5e4


POKES = {"huge_qvel": _poke_huge_arm_velocity, "nan_qpos": _poke_nan_arm_position,
         "obs_bound": _poke_beyond_obs_bound}


@wheel_models
@pytest.mark.parametrize("poke", POKES)
def test_divergence_terminates_and_reset_recovers(make, wheel_model, poke):
    kw = dict(wheel_model=wheel_model, action_mode="wheel_torque")
    env = make(WB_ID, **kw)
    u = env.unwrapped
    env.reset(seed=0)
    actions = random_actions(env, 3, seed=7)
    for a in actions:
        obs_prev, _, _, _, _ = env.step(a)
    POKES[poke](env)
    obs, reward, terminated, truncated, info = env.step(actions[0])
    assert terminated is True and truncated is False
    assert info["diverged"] is True
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert_bitwise_equal(obs, obs_prev, "obs on divergence (the last finite one)")
    assert reward == -u.divergence_penalty
    terms = {k: v for k, v in info.items() if k.startswith("reward_")}
    assert set(terms) == REWARD_KEYS
    assert np.isclose(sum(terms.values()), reward)
    assert terms["reward_divergence"] == -u.divergence_penalty
    # each poke takes the path it is meant to: MuJoCo's auto-reset, or the env's observation bound
    n_bad = sum(u.data.warning[w].number for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                                    mujoco.mjtWarning.mjWARN_BADQVEL,
                                                    mujoco.mjtWarning.mjWARN_BADQACC))
    assert (n_bad == 0) is (poke == "obs_bound"), n_bad

    # the next reset starts a clean episode, identical to a fresh env's
    fresh = make(WB_ID, **kw)
    o_env, _ = env.reset(seed=3)
    o_fresh, _ = fresh.reset(seed=3)
    assert_bitwise_equal(o_env, o_fresh, "obs after reset")
    for k, v in mujoco_state(env).items():
        assert_bitwise_equal(v, mujoco_state(fresh)[k], f"data.{k} after reset")
    assert all(w.number == 0 for w in u.data.warning), "MuJoCo warnings survive the reset"
    actions = random_actions(env, 20, seed=8)
    r_env, r_fresh = rollout(env, actions, seed=3), rollout(fresh, actions, seed=3)
    assert_rollouts_equal(r_env, r_fresh)
    for obs, _, terminated, truncated, info in r_env[1:]:
        assert np.isfinite(obs).all() and not terminated and not truncated
        assert info["diverged"] is False


@env_ids
@wheel_models
def test_divergence_in_wrench_mode(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model)
    env.reset(seed=0)
    for a in random_actions(env, 2):
        env.step(a)
    env.unwrapped.data.qvel[:] = 1e12
    obs, reward, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert terminated and info["diverged"] and np.isfinite(obs).all()
    obs, _ = env.reset(seed=0)
    obs, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert np.isfinite(obs).all() and not terminated and not info["diverged"]


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_step_results_are_the_callers_own(env_id):
    """What a step returns is not overwritten by the next one (the core's buffers are copied out)."""
    env = gym.make(env_id, wheel_model="ideal")
    env.reset(seed=0)
    a = np.full(env.action_space.shape, 0.2, dtype=np.float32)
    obs, _, terminated, _, info = env.step(a)
    kept = obs.copy(), {k: np.copy(v) for k, v in info.items()}
    obs2, *_ = env.step(a)
    assert not np.array_equal(obs, obs2)
    np.testing.assert_array_equal(obs, kept[0])
    for k, v in kept[1].items():
        np.testing.assert_array_equal(info[k], v, err_msg=k)
    assert terminated is False


@wheel_models
def test_divergence_obs_is_a_new_array(make, wheel_model):
    env = make(WB_ID, wheel_model=wheel_model, action_mode="wheel_torque").unwrapped
    env.reset(seed=0)
    obs_prev, *_ = env.step(np.zeros(9))
    _poke_huge_arm_velocity(env)
    obs, _, terminated, _, _ = env.step(np.zeros(9))
    assert terminated
    assert not np.shares_memory(obs, obs_prev)


@wheel_models
def test_divergence_on_first_step_is_detected(make, wheel_model):
    env = make(WB_ID, wheel_model=wheel_model, action_mode="wheel_torque").unwrapped
    env.reset(seed=0)
    _poke_huge_arm_velocity(env)
    _, _, terminated, _, info = env.step(np.zeros(9))
    assert terminated and info["diverged"]


# ============================================================================ episode end, timing
@env_ids
@wheel_models
def test_truncation(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, episode_duration=0.05, frame_skip=5,
               physics_dt=0.002)
    n = env.action_space.shape[0]
    for episode in range(2):  # reset restarts the episode clock
        env.reset(seed=episode)
        for k in range(1, 6):
            _, _, terminated, truncated, info = env.step(np.zeros(n, np.float32))
            assert not terminated
            assert truncated is (k == 5), f"step {k}: truncated={truncated}"
        assert info["time"] == pytest.approx(0.05, abs=1e-9)


@env_ids
@wheel_models
@pytest.mark.parametrize("frame_skip", [1, 2, 3, 4, 5])
def test_frame_skip(make, env_id, wheel_model, frame_skip):
    physics_dt = 0.002
    env = make(env_id, wheel_model=wheel_model, frame_skip=frame_skip, physics_dt=physics_dt)
    u = env.unwrapped
    assert u.dt == pytest.approx(frame_skip * physics_dt, rel=1e-12)
    assert u.model.opt.timestep == physics_dt
    assert u.metadata["render_fps"] == round(1.0 / u.dt)
    _, info = env.reset(seed=0)
    assert info["time"] == 0.0
    for k, a in enumerate(random_actions(env, 4), start=1):
        obs, _, terminated, truncated, info = env.step(a)
        assert np.isfinite(obs).all() and not terminated and not truncated
        assert info["time"] == pytest.approx(k * frame_skip * physics_dt, abs=1e-9)
        assert u.data.time == info["time"]


# ============================================================================ rendering
@env_ids
@wheel_models
def test_render_rgb_array(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    img = env.render()
    assert isinstance(img, np.ndarray) and img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 10 and img.std() > 1.0, "uniform image"


@env_ids
@wheel_models
def test_render_depth_array(make, env_id, wheel_model):
    env = make(env_id, wheel_model=wheel_model, render_mode="depth_array", width=64, height=48)
    env.reset(seed=0)
    depth = env.render()
    assert isinstance(depth, np.ndarray) and depth.shape == (48, 64)
    assert np.issubdtype(depth.dtype, np.floating)
    assert np.isfinite(depth).all() and depth.max() > depth.min()


@env_ids
def test_render_human_without_display_raises(make, env_id, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")  # the check is Linux's; run it on any host
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = make(env_id, wheel_model="ideal", render_mode="human")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="DISPLAY"):
        env.render()
    with pytest.raises(RuntimeError, match="DISPLAY"):
        env.step(np.zeros(env.action_space.shape, np.float32))  # human mode renders every step


@env_ids
def test_render_without_mode_warns(make, env_id):
    env = make(env_id, wheel_model="ideal")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


# ============================================================================ observations
@env_ids
@wheel_models
@action_modes
def test_observations(make, env_id, wheel_model, action_mode):
    env = make(env_id, wheel_model=wheel_model, action_mode=action_mode)
    structure = env.unwrapped.observation_structure
    assert sum(structure.values()) == env.observation_space.shape[0] == EXPECTED[env_id]["n_obs"]
    assert all(isinstance(n, int) and n > 0 for n in structure.values())
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for a in random_actions(env, 30, seed=9):
        obs, _, _, _, info = env.step(a)
        assert obs.dtype == np.float64 and env.observation_space.contains(obs)
    sl = obs_slices(env)
    pose = obs[sl["base_pose"]] if "base_pose" in sl else obs[sl["q"]][:3]
    np.testing.assert_array_equal(pose, info["base_pose"])


@wheel_models
def test_base_info_does_not_alias_observation(make, wheel_model):
    env = make(BASE_ID, wheel_model=wheel_model)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.zeros(3, np.float32))
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            assert not np.shares_memory(v, obs), k


@wheel_models
def test_whole_body_info_does_not_alias_observation(make, wheel_model):
    env = make(WB_ID, wheel_model=wheel_model)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.zeros(8, np.float32))
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            assert not np.shares_memory(v, obs), k


# ========================================================================= physics through the env
PUSH_TOL = {  # wheel model -> (|y|/x, |yaw| rad) after 0.2 s of a pure Fx push
    "ideal": (0.01, 2e-3),
    "rollers": (0.02, 4e-3),
}


def _push(make, wheel_model, action, duration=0.2):
    env = make(BASE_ID, wheel_model=wheel_model, reset_noise_scale=0.0)
    env.reset(seed=0)
    a = np.asarray(action, np.float32)
    for _ in range(round(duration / env.unwrapped.dt)):
        obs, _, terminated, _, info = env.step(a)
        assert not terminated
    assert info["time"] == pytest.approx(duration, abs=1e-9)
    return info


@wheel_models
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_forward_push_accelerates_base(make, wheel_model, sign):
    """A constant (a, 0, 0) wrench moves the base along x only.

    The yaw tolerance is not zero even for the ideal model: the welded arm puts the centre of mass
    about 1 mm to the right of base_link's origin, where the wrench acts.
    """
    a = 0.1 * sign
    info = _push(make, wheel_model, (a, 0.0, 0.0))
    x, y, yaw = info["base_pose"]
    vx, vy, wz = info["base_twist"]
    y_tol, yaw_tol = PUSH_TOL[wheel_model]
    assert sign * x > 0.01, x
    assert sign * vx > 0.1, vx
    assert abs(y) < y_tol * abs(x) and abs(vy) < y_tol * abs(vx)
    assert abs(yaw) < yaw_tol and abs(wz) < 10 * yaw_tol
    # uniform acceleration from rest: x ≈ ½·v·t (semi-implicit Euler adds one step: 1 + 1/100)
    assert x / (0.5 * vx * info["time"]) == pytest.approx(1.01, abs=0.02)
    assert info["action_clipped"] is False


def test_push_rollers_matches_ideal(make):
    """The roller contacts deliver the ideal model's motion to within a few percent."""
    ideal = _push(make, "ideal", (0.1, 0.0, 0.0))
    rollers = _push(make, "rollers", (0.1, 0.0, 0.0))
    assert rollers["base_pose"][0] == pytest.approx(ideal["base_pose"][0], rel=0.04)
    assert rollers["base_twist"][0] == pytest.approx(ideal["base_twist"][0], rel=0.04)


@wheel_models
def test_lateral_and_turning_push(make, wheel_model):
    info = _push(make, wheel_model, (0.0, 0.1, 0.0))
    x, y, _ = info["base_pose"]
    assert y > 0.01 and abs(x) < 0.02 * y and info["base_twist"][1] > 0.1
    info = _push(make, wheel_model, (0.0, 0.0, 0.1))
    x, y, yaw = info["base_pose"]
    assert yaw > 0.1 and info["base_twist"][2] > 1.0 and math.hypot(x, y) < 0.05 * yaw


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@wheel_models
@pytest.mark.parametrize("sensing", [{}, {"obs_noise_std": 0.01, "encoder_counts": 400}], ids=["true", "sensed"])
def test_whole_body_base_frame_errors(make, wheel_model, sensing):
    """include_base_frame_errors appends the three errors turned by −ψ; the rest is unchanged."""
    plain = make(WB_ID, wheel_model=wheel_model, **sensing)
    env = make(WB_ID, wheel_model=wheel_model, include_base_frame_errors=True, **sensing)
    structure = env.unwrapped.observation_structure
    assert list(structure)[-3:] == ["position_error_base", "orientation_error_base", "velocity_error_base"]
    assert env.observation_space.shape == (79,) == (sum(structure.values()),)
    baseline, plain_baseline = omni_gym.make_baseline(env), omni_gym.make_baseline(plain)
    o_plain, _ = plain.reset(seed=4)
    obs, _ = env.reset(seed=4)
    sl = obs_slices(env)
    turned = 0.0
    for _ in range(400):  # the base turns while it heads for the setpoint
        np.testing.assert_array_equal(obs[:67], o_plain)
        assert env.observation_space.contains(obs)
        psi = obs[sl["q"]][2]
        R = _rz(psi)
        np.testing.assert_allclose(R @ obs[sl["position_error_base"]], obs[sl["position_error"]], atol=1e-12)
        np.testing.assert_allclose(R @ obs[sl["orientation_error_base"]], obs[sl["orientation_error"]], atol=1e-12)
        v, vb = obs[sl["velocity_error"]], obs[sl["velocity_error_base"]]
        np.testing.assert_allclose(R @ vb[:3], v[:3], atol=1e-12)
        np.testing.assert_allclose(R @ vb[3:], v[3:], atol=1e-12)
        turned = max(turned, abs(psi))
        a = baseline(obs)
        np.testing.assert_array_equal(a, plain_baseline(o_plain))  # the baseline ignores them
        obs, *_ = env.step(a)
        o_plain, *_ = plain.step(a)
    assert turned > 0.3  # the rotation was exercised


@wheel_models
@pytest.mark.parametrize("base_frame", [False, True], ids=["world", "world+base"])
@pytest.mark.parametrize("sensing", [{}, {"obs_noise_std": 0.01, "encoder_counts": 400}], ids=["true", "sensed"])
def test_whole_body_reference_preview(make, wheel_model, base_frame, sensing):
    """reference_preview=h appends the pose errors against the reference h s ahead; the rest is unchanged.

    The reference's switch (at regulation_end) shows in the preview h s before it shows in the errors.
    """
    h, switch = 0.2, 0.5
    kw = dict(wheel_model=wheel_model, regulation_end=switch, include_base_frame_errors=base_frame, **sensing)
    plain = make(WB_ID, **kw)
    env = make(WB_ID, reference_preview=h, **kw)
    n_plain = plain.observation_space.shape[0]
    structure = env.unwrapped.observation_structure
    names = ["preview_position_error", "preview_orientation_error"]
    if base_frame:
        names += ["preview_position_error_base", "preview_orientation_error_base"]
    assert list(structure)[-len(names):] == names
    assert env.observation_space.shape == (n_plain + 3 * len(names),) == (sum(structure.values()),)
    baseline, plain_baseline = omni_gym.make_baseline(env), omni_gym.make_baseline(plain)
    task = env.unwrapped.task
    obs, _ = env.reset(seed=4)
    o_plain, _ = plain.reset(seed=4)
    sl = obs_slices(env)
    ahead_only = after = False
    for _ in range(90):
        np.testing.assert_array_equal(obs[:n_plain], o_plain)
        assert env.observation_space.contains(obs)
        t = env.unwrapped.data.time
        ahead_pos, ahead_quat = (v[0] for v in task.references(np.array([t + h]))[:2])
        np.testing.assert_allclose(obs[sl["preview_position_error"]], obs[sl["ee_position"]] - ahead_pos,
                                   atol=1e-12)
        np.testing.assert_allclose(obs[sl["preview_orientation_error"]],
                                   quat_errors(obs[sl["ee_quat"]][None], ahead_quat[None])[0], atol=1e-12)
        if base_frame:
            R = _rz(obs[sl["q"]][2])
            np.testing.assert_allclose(R @ obs[sl["preview_position_error_base"]],
                                       obs[sl["preview_position_error"]], atol=1e-12)
            np.testing.assert_allclose(R @ obs[sl["preview_orientation_error_base"]],
                                       obs[sl["preview_orientation_error"]], atol=1e-12)
        differs = not np.allclose(obs[sl["preview_position_error"]], obs[sl["position_error"]], atol=1e-9)
        assert differs == (t + h > switch)  # equal on the setpoint only
        ahead_only |= differs and t <= switch
        after |= t > switch
        a = baseline(obs)
        np.testing.assert_array_equal(a, plain_baseline(o_plain))  # the baseline ignores them
        obs, *_ = env.step(a)
        o_plain, *_ = plain.step(a)
    assert ahead_only and after  # the switch was previewed, then passed


def test_whole_body_reference_preview_validated():
    env_cls = load_env_creator(gym.spec(WB_ID).entry_point)
    env = env_cls(wheel_model="ideal", reference_preview=0.5, reset_noise_scale=0.02)
    env = pickle.loads(pickle.dumps(env))  # EzPickle keeps the order
    assert env.observation_space.shape == (73,) and env.reference_preview == 0.5 and env.reset_noise_scale == 0.02
    assert env_cls(wheel_model="ideal", reference_preview=0).observation_space.shape == (67,)  # 0: off
    for bad in (-0.1, 10.5, float("nan"), "1 s", None):
        with pytest.raises((ValueError, TypeError), match="reference_preview"):
            env_cls(wheel_model="ideal", reference_preview=bad)


def test_whole_body_base_frame_errors_validated():
    env_cls = load_env_creator(gym.spec(WB_ID).entry_point)
    env = env_cls(wheel_model="ideal", include_base_frame_errors=True, reset_noise_scale=0.02)
    env = pickle.loads(pickle.dumps(env))
    assert env.observation_space.shape == (79,) and env.reset_noise_scale == 0.02  # EzPickle keeps the order
    with pytest.raises(TypeError, match="include_base_frame_errors"):
        env_cls(wheel_model="ideal", include_base_frame_errors="yes")
    with pytest.raises(ValueError, match="observation_size"):
        omni_gym.control.WholeBodyComputedTorque(np.ones(8), observation_size=60)


# ------------------------------------------------------------------ issue 18's smaller items
def test_frame_skip_has_an_upper_bound():
    from omni_gym.envs.core import MAX_FRAME_SKIP

    with pytest.raises(ValueError, match=f"frame_skip must be an integer from 1 to {MAX_FRAME_SKIP}"):
        gym.make(ENV_IDS[0], wheel_model="ideal", frame_skip=MAX_FRAME_SKIP + 1)


def test_a_long_control_period_is_not_flagged_diverged():
    """With 4·10⁵ physics steps per control step (the tolerance was absolute: 4·10⁵ additions of dt
    round past it) a healthy step is healthy."""
    env = gym.make(ENV_IDS[0], wheel_model="ideal", frame_skip=400_000, physics_dt=1e-5)
    env.reset(seed=0)
    for _ in range(2):
        _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert not terminated and info["diverged"] is False


def test_residual_penalty_errors_name_it():
    from omni_gym.wrappers import ResidualWrapper

    with pytest.raises(ValueError, match="residual_penalty must be a finite number"):
        ResidualWrapper(gym.make(ENV_IDS[0], wheel_model="ideal"), residual_penalty=-1)
    with pytest.raises(ValueError, match="alpha must be a finite number"):
        ResidualWrapper(gym.make(ENV_IDS[0], wheel_model="ideal"), alpha="big")


@pytest.mark.parametrize("kwargs, pattern", [
    ({"width": 0}, "width must be an integer from 1 to"),
    ({"height": "480"}, "height must be an integer"),
    ({"camera_name": "topdown"}, "unknown camera_name 'topdown'"),
])
@pytest.mark.parametrize("vector", [False, True])
def test_render_arguments_are_checked_at_construction(kwargs, pattern, vector):
    with pytest.raises(ValueError, match=pattern):
        if vector:
            gym.make_vec(ENV_IDS[0], num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal", **kwargs)
        else:
            gym.make(ENV_IDS[0], wheel_model="ideal", **kwargs)


def test_stepping_after_a_divergence_needs_a_reset():
    """Not a silent restart from MuJoCo's reset state: the episode is over until reset()."""
    env = gym.make(ENV_IDS[0], wheel_model="ideal", disable_env_checker=True)
    env.reset(seed=0)
    u = env.unwrapped
    u.data.qvel[u.plant.base_dof] = 1e12
    _, _, terminated, _, _ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert terminated
    with pytest.raises(gym.error.ResetNeeded, match="terminated"):
        env.step(np.zeros(env.action_space.shape, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(env.action_space.shape, np.float32))
