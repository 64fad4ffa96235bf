"""The Gymnasium-MuJoCo-grade suite, run over every registered ``omni_gym/`` environment.

The env ids are found in ``gymnasium.registry`` at collection time, so an environment registered
later is covered with no edit here; every test runs over each id × wheel model ("rollers",
"ideal"), some also over the action modes or mismatch scenarios. Modelled on Gymnasium's
``tests/envs/mujoco/test_mujoco_v5.py`` (checkers per ``frame_skip``, exact reward-term sums), and
stricter than ``tests/test_envs.py`` where they meet:

- determinism and reset compare *every* array of ``MjData`` (and, after a reset, of ``MjModel``,
  which the mismatch scenarios change per episode) bit for bit, not a chosen few;
- the checkers also run with the ``all`` mismatch scenario (noise, delay, encoders, random draws);
- a step is shown to be exactly ``frame_skip`` single ``mj_step`` calls;
- async vector envs give bit-identical results to sync ones, across autoresets;
- the physics blow-up is forced by an absurd applied torque through ``gymnasium.make``.

Warnings are errors throughout. Episodes are short (``episode_duration``); the file runs in about
half a minute on two cores with ``-n 2``.
"""

from __future__ import annotations

import copy
import math
import pickle
import sys
import warnings

import cloudpickle
import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import omni_gym
from omni_gym.config import load_scenario

pytestmark = pytest.mark.filterwarnings("error")

ENV_IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("omni_gym/"))
"""Every registered omni_gym environment, found automatically."""
WHEEL_MODELS = ("rollers", "ideal")
ACTION_MODES = ("wrench", "wheel_torque")
SCENARIOS = ("nominal", "all")

env_ids = pytest.mark.parametrize("env_id", ENV_IDS, ids=lambda s: s.removeprefix("omni_gym/"))
wheel_models = pytest.mark.parametrize("wheel_model", WHEEL_MODELS)
action_modes = pytest.mark.parametrize("action_mode", ACTION_MODES)
scenarios = pytest.mark.parametrize("scenario", SCENARIOS)

_SPARSE_ONLY = ("efc_J_colind", "efc_J_rowadr", "efc_J_rownnz", "efc_J_rowsuper")
"""MjData arrays that hold the sparse constraint Jacobian's structure: with the dense Jacobian (nv < 60,
``mj_isSparse`` false) MuJoCo never writes them and they keep whatever was in its arena."""


# ================================================================================== helpers
def make(env_id: str, wheel_model: str, scenario: str = "nominal", **kwargs) -> gym.Env:
    """``gymnasium.make`` with the mismatch scenario's arguments for ``env_id``."""
    return gym.make(env_id, wheel_model=wheel_model, **load_scenario(scenario, env_id), **kwargs)


@pytest.fixture
def envs():
    """A list to put envs in; all are closed at teardown."""
    made: list = []
    yield made
    for env in made:
        env.close()


def struct_arrays(obj, skip: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every public ndarray and numeric scalar attribute of an MjData or MjModel, copied."""
    out = {}
    for name in dir(obj):
        if name.startswith("_") or name in skip:
            continue
        value = getattr(obj, name)
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[name] = np.array(value)
    return out


def data_arrays(env: gym.Env) -> dict[str, np.ndarray]:
    u = env.unwrapped
    skip = () if mujoco.mj_isSparse(u.model) else _SPARSE_ONLY
    arrays = struct_arrays(u.data, skip)
    arrays["warning_number"] = np.array([w.number for w in u.data.warning])
    return arrays


def assert_same_arrays(a: dict[str, np.ndarray], b: dict[str, np.ndarray], what: str) -> None:
    assert a.keys() == b.keys()
    assert len(a) > 50, f"only {len(a)} {what} arrays found: the attribute scan is broken"
    for name in a:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, f"{what}.{name}"
        assert a[name].tobytes() == b[name].tobytes(), f"{what}.{name} differs:\n{a[name]}\n{b[name]}"


def assert_same(x, y, where: str) -> None:
    """Bit-identical values: arrays by bytes, dicts key by key, everything else by ==."""
    if isinstance(x, (tuple, list)):
        assert type(x) is type(y) and len(x) == len(y), f"{where}: {x!r} vs {y!r}"
        for k, (xk, yk) in enumerate(zip(x, y, strict=True)):
            assert_same(xk, yk, f"{where}[{k}]")
    elif isinstance(x, dict):
        assert isinstance(y, dict) and x.keys() == y.keys(), f"{where}: keys {x.keys()} vs {y.keys()}"
        for k in x:
            assert_same(x[k], y[k], f"{where}[{k!r}]")
    elif isinstance(x, (np.ndarray, np.generic)) or isinstance(y, (np.ndarray, np.generic)):
        xa, ya = np.asarray(x), np.asarray(y)
        assert xa.dtype == ya.dtype and xa.shape == ya.shape, f"{where}: {xa.dtype}{xa.shape} vs {ya.dtype}{ya.shape}"
        assert xa.tobytes() == ya.tobytes(), f"{where} differs:\n{xa}\n{ya}"
    elif isinstance(x, float) and isinstance(y, float):
        assert x == y or (math.isnan(x) and math.isnan(y)), f"{where}: {x!r} vs {y!r}"
        assert math.copysign(1, x) == math.copysign(1, y), f"{where}: sign of zero"
    else:
        assert type(x) is type(y) and x == y, f"{where}: {x!r} vs {y!r}"


def actions_for(env: gym.Env, n: int, seed: int) -> np.ndarray:
    """Random actions in the box, with some beyond it (clipped by the env)."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.0, 1.0, size=(n, *env.action_space.shape))
    a[::7] *= 3.0
    return a.astype(env.action_space.dtype)


def reward_terms(info: dict) -> dict[str, float]:
    return {k: v for k, v in info.items() if k.startswith("reward_")}


def force_blow_up(env: gym.Env) -> None:
    """An absurd torque, 1e15 N·m (N) on every degree of freedom, applied behind the env's back."""
    env.unwrapped.data.qfrc_applied[:] = 1e15


# ============================================================================= discovery
def test_discovery_finds_every_env():
    assert ENV_IDS, "no omni_gym/ env registered"
    assert set(omni_gym.ENV_IDS) <= set(ENV_IDS)
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        try:
            assert isinstance(env.unwrapped, gym.Env)
            assert env.spec.id == env_id
            _, info = env.reset(seed=0)
            assert info, "reset returns an empty info"
        finally:
            env.close()


# ============================================================================== checkers
@env_ids
@wheel_models
@action_modes
def test_checkers_with_mismatch(env_id, wheel_model, action_mode):
    """Both checkers, warnings as errors, on an env with every mismatch of the ``all`` scenario."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(env_id, wheel_model, "all", action_mode=action_mode)
        try:
            assert env.unwrapped.mismatch.active
            gym_check_env(env.unwrapped, skip_render_check=True)
            sb3_check_env(env, warn=True)
        finally:
            env.close()


@env_ids
@wheel_models
@pytest.mark.parametrize("frame_skip", [1, 2, 3, 4, 5])
def test_frame_skip(envs, env_id, wheel_model, frame_skip):
    """Checkers pass, dt scales, a step is exactly ``frame_skip`` mj_steps, episodes last simulated time."""
    physics_dt = 0.002
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(env_id, wheel_model, frame_skip=frame_skip, physics_dt=physics_dt)
        envs.append(env)
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env, warn=True)
    u = env.unwrapped
    assert u.model.opt.timestep == physics_dt
    assert u.dt == frame_skip * physics_dt and env.get_wrapper_attr("dt") == u.dt
    assert u.metadata["render_fps"] == round(1 / u.dt)

    # one step = frame_skip single mj_step calls on the control the env set, bit for bit
    env.reset(seed=0)
    for k, a in enumerate(actions_for(env, 4, seed=frame_skip), start=1):
        shadow = copy.copy(u.data)
        env.step(a)
        shadow.ctrl[:] = u.data.ctrl
        for _ in range(frame_skip):
            mujoco.mj_step(u.model, shadow)
        for name in ("qpos", "qvel", "act", "qacc_warmstart", "time"):
            assert np.asarray(getattr(shadow, name)).tobytes() == np.asarray(getattr(u.data, name)).tobytes(), \
                f"step {k}: data.{name}"
        assert u.data.time == pytest.approx(k * frame_skip * physics_dt, abs=1e-12)

    # with no torque the motion (from the same initial velocity) depends on simulated time only, not
    # on how the env chunks it
    single = make(env_id, wheel_model, frame_skip=1, physics_dt=physics_dt)
    envs.append(single)
    zero = np.zeros(env.action_space.shape, env.action_space.dtype)
    for e in (env, single):
        e.reset(seed=3)
        e.unwrapped.data.qvel[:] = 0.1
    for _ in range(6):
        env.step(zero)
        for _ in range(frame_skip):
            single.step(zero)
        for name in ("qpos", "qvel", "time"):
            assert np.asarray(getattr(single.unwrapped.data, name)).tobytes() == \
                np.asarray(getattr(u.data, name)).tobytes(), name
    assert np.abs(u.data.qvel).max() > 1e-3, "the robot did not move: not a test"

    # an episode lasts episode_duration of simulated time, whatever the frame_skip
    duration = 0.03
    env = make(env_id, wheel_model, frame_skip=frame_skip, physics_dt=physics_dt, episode_duration=duration)
    envs.append(env)
    n_steps = math.ceil(duration / (frame_skip * physics_dt) - 1e-6)
    env.reset(seed=0)
    for k in range(1, n_steps + 1):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated and truncated is (k == n_steps), f"step {k} of {n_steps}"
    assert info["time"] == pytest.approx(n_steps * frame_skip * physics_dt, abs=1e-12)


# ========================================================================== determinism
@env_ids
@wheel_models
@scenarios
def test_seeded_determinism(envs, env_id, wheel_model, scenario):
    """Two envs, same seed and actions: 100 steps (with unseeded resets in between) bit-identical in
    obs, reward, terminated, truncated, every info entry and every MjData array."""
    e1 = make(env_id, wheel_model, scenario, episode_duration=0.3)
    e2 = make(env_id, wheel_model, scenario, episode_duration=0.3)
    envs.extend([e1, e2])
    assert_same(e1.reset(seed=42), e2.reset(seed=42), "reset")
    resets = 0
    for k, a in enumerate(actions_for(e1, 100, seed=7)):
        out1, out2 = e1.step(a), e2.step(a)
        assert_same(out1, out2, f"step {k}")
        assert_same_arrays(data_arrays(e1), data_arrays(e2), f"step {k}: MjData")
        if out1[2] or out1[3]:
            assert_same(e1.reset(), e2.reset(), f"reset after step {k}")
            resets += 1
    assert resets >= 3  # the 0.3 s episodes ended and restarted


@env_ids
@wheel_models
@scenarios
def test_reset_restores_full_state(envs, env_id, wheel_model, scenario):
    """After two episodes, reset(seed) equals a fresh env's reset(seed): obs, info, generator state, every
    MjData array (qacc_warmstart, time, applied forces, warnings...) and every MjModel array (masses,
    frictions, damping the scenario redraws each episode); the two envs then stay identical."""
    used = make(env_id, wheel_model, scenario)
    fresh = make(env_id, wheel_model, scenario)
    envs.extend([used, fresh])
    for seed in (0, 1):
        used.reset(seed=seed)
        for a in actions_for(used, 30, seed=seed):
            used.step(a)
    assert np.abs(used.unwrapped.data.qvel).max() > 0
    assert_same(used.reset(seed=5), fresh.reset(seed=5), "reset(seed=5)")
    assert used.unwrapped.np_random.bit_generator.state == fresh.unwrapped.np_random.bit_generator.state
    assert_same_arrays(data_arrays(used), data_arrays(fresh), "MjData")
    assert_same_arrays(struct_arrays(used.unwrapped.model), struct_arrays(fresh.unwrapped.model), "MjModel")
    for k, a in enumerate(actions_for(used, 30, seed=9)):
        assert_same(used.step(a), fresh.step(a), f"step {k} after reset")


# ============================================================================= pickling
@env_ids
@wheel_models
@pytest.mark.parametrize("dumps", [pickle.dumps, cloudpickle.dumps], ids=["pickle", "cloudpickle"])
def test_pickle_roundtrip(envs, env_id, wheel_model, dumps):
    """A pickled env (every mismatch, non-default arguments) comes back with its arguments and behaves
    identically from the same seed."""
    env = make(env_id, wheel_model, "all", action_mode="wheel_torque", episode_duration=0.2, frame_skip=4)
    envs.append(env)
    env.reset(seed=0)
    for a in actions_for(env, 5, seed=0):
        env.step(a)
    clone = pickle.loads(dumps(env))
    envs.append(clone)
    u, c = env.unwrapped, clone.unwrapped
    assert (c.wheel_model, c.action_mode, c.frame_skip, c.episode_duration) == (wheel_model, "wheel_torque", 4, 0.2)
    assert c.mismatch == u.mismatch
    assert clone.action_space == env.action_space and clone.observation_space == env.observation_space
    assert_same(env.reset(seed=9), clone.reset(seed=9), "reset")
    for k, a in enumerate(actions_for(env, 25, seed=1)):
        assert_same(env.step(a), clone.step(a), f"step {k}")
    assert_same_arrays(data_arrays(env), data_arrays(clone), "MjData")


@env_ids
@wheel_models
def test_async_vector_env_matches_sync(env_id, wheel_model):
    """AsyncVectorEnv (sub-processes, the envs sent by cloudpickle) gives bit-identical results to
    SyncVectorEnv, across autoresets."""
    kwargs = dict(wheel_model=wheel_model, episode_duration=0.1, **load_scenario("all", env_id))
    sync = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", **kwargs)
    asyn = gym.make_vec(env_id, num_envs=2, vectorization_mode="async", **kwargs)
    try:
        assert_same(asyn.reset(seed=3), sync.reset(seed=3), "reset")
        rng = np.random.default_rng(0)
        ends = 0
        for k in range(25):
            a = rng.uniform(-1, 1, size=sync.action_space.shape).astype(sync.action_space.dtype)
            out_s, out_a = sync.step(a), asyn.step(a)
            assert_same(out_a, out_s, f"step {k}")
            obs, rew, term, trunc, _ = out_a
            assert obs.shape == (2, *sync.single_observation_space.shape) and np.isfinite(obs).all()
            ends += int(np.sum(term | trunc))
        assert ends >= 4  # the 10-step episodes ended and were reset automatically
    finally:
        asyn.close()
        sync.close()


# ============================================================================ reward terms
@env_ids
@wheel_models
@action_modes
def test_reward_terms_sum_to_reward(envs, env_id, wheel_model, action_mode):
    """Every step, the ``reward_*`` terms of info add up exactly to the reward (the same floating-point
    sum), always the same terms; on a physics blow-up too."""
    env = make(env_id, wheel_model, action_mode=action_mode)
    envs.append(env)
    _, info = env.reset(seed=0)
    keys = set(reward_terms(info))
    assert "reward_divergence" in keys and len(keys) >= 2
    for k, a in enumerate(actions_for(env, 100, seed=4)):
        _, reward, terminated, truncated, info = env.step(a)
        terms = reward_terms(info)
        assert set(terms) == keys, f"step {k}"
        assert all(isinstance(v, float) and math.isfinite(v) for v in terms.values()), terms
        assert reward == sum(terms.values()), (k, reward, terms)
        assert terms["reward_divergence"] == 0.0 and not terminated and not truncated
    assert len({v for v in terms.values()}) > 1, "all terms equal: not a real test"
    force_blow_up(env)
    _, reward, terminated, _, info = env.step(actions_for(env, 1, seed=5)[0])
    assert terminated and info["diverged"]
    terms = reward_terms(info)
    assert set(terms) == keys
    assert reward == sum(terms.values()) == terms["reward_divergence"] == -env.unwrapped.divergence_penalty


# ============================================================================= divergence
@env_ids
@wheel_models
@action_modes
def test_blow_up_ends_episode_and_reset_is_clean(envs, env_id, wheel_model, action_mode):
    """An absurd torque makes the physics blow up: the episode terminates with ``info["diverged"]``
    and a finite observation inside the space; the next reset is a fresh env's reset, bit for bit, and
    the episode after it runs clean."""
    env = make(env_id, wheel_model, action_mode=action_mode)
    fresh = make(env_id, wheel_model, action_mode=action_mode)
    envs.extend([env, fresh])
    env.reset(seed=0)
    for a in actions_for(env, 3, seed=0):
        obs_before, *_ = env.step(a)
    force_blow_up(env)
    obs, reward, terminated, truncated, info = env.step(actions_for(env, 1, seed=1)[0])
    assert terminated is True and truncated is False and info["diverged"] is True
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert obs.tobytes() == obs_before.tobytes(), "the last finite observation is returned"
    assert reward == -env.unwrapped.divergence_penalty
    assert_same(env.reset(seed=2), fresh.reset(seed=2), "reset after the blow-up")
    assert_same_arrays(data_arrays(env), data_arrays(fresh), "MjData after the blow-up's reset")
    assert not env.unwrapped.data.qfrc_applied.any()
    for k, a in enumerate(actions_for(env, 30, seed=2)):
        out = env.step(a)
        assert_same(out, fresh.step(a), f"step {k} after reset")
        obs, _, terminated, truncated, info = out
        assert not terminated and not truncated and not info["diverged"]
        assert env.observation_space.contains(obs)


# ============================================================================== rendering
@env_ids
@wheel_models
def test_every_render_mode(envs, env_id, wheel_model, monkeypatch):
    """Each render mode in ``metadata["render_modes"]`` does what it documents; a mode with no
    check here fails the test."""
    monkeypatch.setattr(sys, "platform", "linux")  # the display check is Linux's; run it on any host
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    plain = make(env_id, wheel_model)
    envs.append(plain)
    modes = plain.metadata["render_modes"]
    assert set(modes) >= {"rgb_array", "depth_array", "human"}
    for mode in modes:
        env = make(env_id, wheel_model, render_mode=mode, width=64, height=48)
        envs.append(env)
        env.reset(seed=0)
        if mode == "human":
            with pytest.raises(RuntimeError, match="DISPLAY"):
                env.render()
            continue
        first = env_render_passive_checker(env)  # declared modes and fps, warnings as errors
        a = np.zeros(env.action_space.shape, env.action_space.dtype)
        a[0] = 1.0  # full forward: the robot moves in the frame
        for _ in range(40):
            env.step(a)
        later = env.render()
        if mode == "rgb_array":
            for img in (first, later):
                assert isinstance(img, np.ndarray) and img.shape == (48, 64, 3) and img.dtype == np.uint8
                assert img.std() > 1.0, "uniform image"
        elif mode == "depth_array":
            for img in (first, later):
                assert isinstance(img, np.ndarray) and img.shape == (48, 64)
                assert np.issubdtype(img.dtype, np.floating) and np.isfinite(img).all() and img.max() > img.min()
        else:
            pytest.fail(f"render mode {mode!r} is declared but this suite has no check for it")
        assert not np.array_equal(first, later), f"{mode}: the frame did not change as the robot moved"
