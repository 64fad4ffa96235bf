"""The native batched vector envs (omni_gym.envs.vector_env) against Gymnasium's own SyncVectorEnv.

The reference is ``gymnasium.make_vec(id, vectorization_mode="sync")``: N single envs stepped one by one
with Gymnasium's autoreset and info batching. The batched env must give the same observations, rewards,
terminations, truncations and info (values and ``_key`` masks) to 1e-9, in both autoreset modes, with
every kind of model mismatch (payload with mj_setConst, friction, motor strength, delay, encoders and
observation noise drawn from each sub-env's own generator).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import omni_gym
from omni_gym.config import load_scenario
from omni_gym.envs.vector_env import YoubotBaseTrackingVectorEnv, YoubotWholeBodyTrackingVectorEnv

BASE_ID, WB_ID = omni_gym.ENV_IDS
TOL = 1e-9


def make_pair(env_id: str, n: int, mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kw):
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    return native, sync


def assert_close_tree(a, b, where: str) -> None:
    if isinstance(b, dict):
        assert isinstance(a, dict), where
        assert set(a) == set(b), f"{where}: keys {sorted(set(a) ^ set(b))} differ"
        for k in b:
            assert_close_tree(a[k], b[k], f"{where}[{k!r}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, f"{where}: shape {a.shape} != {b.shape}"
    if b.dtype == object:
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if y is None:
                assert x is None, f"{where}[{i}]"
            else:
                assert_close_tree(x, y, f"{where}[{i}]")
        return
    if b.dtype == np.bool_ or np.issubdtype(b.dtype, np.integer):
        np.testing.assert_array_equal(a, b, err_msg=where)
        assert a.dtype == b.dtype, f"{where}: dtype {a.dtype} != {b.dtype}"
        return
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL, err_msg=where)


def run_both(native, sync, steps: int, seed: int = 11):
    obs_n, info_n = native.reset(seed=seed)
    obs_s, info_s = sync.reset(seed=seed)
    assert_close_tree(obs_n, obs_s, "reset obs")
    assert_close_tree(info_n, info_s, "reset info")
    rng = np.random.default_rng(seed)
    dones = 0
    for t in range(steps):
        a = rng.uniform(-1.0, 1.0, native.action_space.shape).astype(np.float32)
        out_n, out_s = native.step(a), sync.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out_n, out_s, strict=True):
            assert_close_tree(x, y, f"step {t} {name}")
        dones += int(np.sum(out_s[2] | out_s[3]))
    return dones


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
@pytest.mark.parametrize("wheel_model", ["rollers", "ideal"])
@pytest.mark.parametrize("scenario", ["nominal", "all"])
def test_equivalent_to_sync_vector_env(env_id, wheel_model, scenario):
    """Every sub-env matches the single env seeded s + i, through two autoresets."""
    kw = dict(wheel_model=wheel_model, episode_duration=0.25, **load_scenario(scenario, env_id))
    native, sync = make_pair(env_id, 3, **kw)
    assert run_both(native, sync, steps=60) == 6  # every sub-env finished twice


@pytest.mark.parametrize("scenario", ["nominal", "all"])
def test_base_frame_errors_equivalent(scenario):
    """The whole body's include_base_frame_errors entries match the single env's (79 entries)."""
    kw = dict(wheel_model="rollers", episode_duration=0.25, include_base_frame_errors=True,
              **load_scenario(scenario, WB_ID))
    native, sync = make_pair(WB_ID, 3, **kw)
    assert native.single_observation_space.shape == (79,)
    assert run_both(native, sync, steps=60) == 6


@pytest.mark.parametrize("base_frame", [False, True], ids=["world", "world+base"])
@pytest.mark.parametrize("scenario", ["nominal", "all"])
def test_reference_preview_equivalent(scenario, base_frame):
    """The preview entries match the single env's through the switch at regulation_end and autoresets."""
    kw = dict(wheel_model="rollers", episode_duration=0.25, regulation_end=0.12, reference_preview=0.05,
              include_base_frame_errors=base_frame, **load_scenario(scenario, WB_ID))
    native, sync = make_pair(WB_ID, 3, **kw)
    assert native.single_observation_space.shape == ((91,) if base_frame else (73,))
    assert run_both(native, sync, steps=60) == 6


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_same_step_autoreset_equivalent(env_id):
    kw = dict(wheel_model="ideal", episode_duration=0.1, **load_scenario("delay_noise", env_id))
    native, sync = make_pair(env_id, 2, AutoresetMode.SAME_STEP, **kw)
    assert run_both(native, sync, steps=25) == 4
    # the final observation of an episode is the one the episode ended on, the returned one a new start
    native.reset(seed=0)
    for _ in range(9):
        native.step(np.zeros(native.action_space.shape))
    obs, _, _, truncated, info = native.step(np.zeros(native.action_space.shape))
    assert truncated.all() and info["_final_obs"].all()
    assert (info["final_info"]["time"] > 0.09).all() and (info["time"] == 0).all()
    assert not np.allclose(np.stack(info["final_obs"]), obs)


def test_make_vec_gives_the_batched_env():
    base = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point")
    wb = gym.make_vec(WB_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(base.unwrapped, YoubotBaseTrackingVectorEnv)
    assert isinstance(wb.unwrapped, YoubotWholeBodyTrackingVectorEnv)
    single = gym.make(BASE_ID)
    assert base.single_observation_space == single.observation_space
    assert base.single_action_space == single.action_space
    assert base.observation_space.shape == (2, 28) and base.action_space.shape == (2, 3)
    assert base.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = base.reset(seed=0)
    assert base.observation_space.contains(obs)
    assert info["_position_error"].all() and info["_scenario"].all()


def test_seeding_contract():
    env = gym.make_vec(WB_ID, num_envs=3, vectorization_mode="vector_entry_point", wheel_model="ideal")
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(o1, o2)
    single = gym.make(WB_ID, wheel_model="ideal")
    np.testing.assert_allclose(o1[2], single.reset(seed=7)[0], rtol=0, atol=TOL)
    o3, _ = env.reset()  # unseeded: the generators go on, so a new start
    assert not np.array_equal(o1, o3)
    with pytest.raises(ValueError, match="3 sub-environments"):
        env.reset(seed=[1, 2])


def test_reset_mask_and_disabled_autoreset():
    env = gym.make_vec(BASE_ID, num_envs=3, vectorization_mode="vector_entry_point", wheel_model="ideal",
                       autoreset_mode="disabled", episode_duration=0.05)
    obs0, _ = env.reset(seed=1)
    zero = np.zeros(env.action_space.shape)
    for _ in range(5):
        obs, _, _, truncated, _ = env.step(zero)
    assert truncated.all()
    with pytest.raises(gym.error.ResetNeeded, match="reset_mask"):
        env.step(zero)
    obs_r, info = env.reset(options={"reset_mask": np.array([True, False, True])})
    np.testing.assert_array_equal(obs_r[1], obs[1])  # untouched
    assert info["_scenario"].tolist() == [True, False, True]
    assert info["time"][0] == 0.0
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": [1, 0, 1]})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"bogus": 1})


def test_bad_input_is_named():
    env = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal")
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((2, 3)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\); expected \(2, 3\)"):
        env.step(np.zeros(3))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"non-finite entries at \(env, index\) \[\[1, 2\]\]"):
        env.step(bad)
    with pytest.raises(ValueError, match="real numbers"):
        env.step([["0.5"] * 3] * 2)
    with pytest.raises(ValueError, match="real numbers"):
        env.step(np.zeros((2, 3)) + 1j)
    with pytest.raises(ValueError, match="float64 range"):
        env.step([[10**400, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match="num_envs"):
        YoubotBaseTrackingVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        YoubotBaseTrackingVectorEnv(num_envs=1, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="unknown wheel_model"):
        YoubotBaseTrackingVectorEnv(num_envs=1, wheel_model="tracks")
    with pytest.raises(ValueError, match="human"):
        YoubotBaseTrackingVectorEnv(num_envs=1, render_mode="human")


@pytest.mark.parametrize("wheel_model", ["rollers", "ideal"])
def test_divergence_ends_one_sub_env_and_it_restarts_clean(wheel_model):
    env = gym.make_vec(WB_ID, num_envs=3, vectorization_mode="vector_entry_point", wheel_model=wheel_model,
                       action_mode="wheel_torque")
    u = env.unwrapped
    env.reset(seed=2)
    zero = np.zeros(env.action_space.shape)
    obs_prev, *_ = env.step(zero)
    dof = u.model.joint(u.plant.params.arm.joints[0].name).dofadr[0]
    u.core.physics.qvel[1, dof] = 1e12  # MuJoCo auto-resets sub-env 1's simulation
    obs, reward, terminated, truncated, info = env.step(zero)
    assert terminated.tolist() == [False, True, False] and not truncated.any()
    assert info["diverged"].tolist() == [False, True, False]
    assert reward[1] == -u.divergence_penalty == info["reward_divergence"][1]
    np.testing.assert_array_equal(obs[1], obs_prev[1])  # the last finite observation
    assert np.isfinite(obs).all()
    obs, reward, terminated, _, info = env.step(zero)  # next-step autoreset: a clean start
    assert reward[1] == 0.0 and not terminated.any() and info["time"][1] == 0.0
    fresh = gym.make(WB_ID, wheel_model=wheel_model, action_mode="wheel_torque")
    fresh.reset(seed=2)  # sub-env 1's generator went on from seed 3: compare the state, not the noise
    assert np.isfinite(obs[1]).all() and abs(obs[1][3:8] - fresh.unwrapped.params.arm.home_q).max() < 0.011


def test_scenario_per_sub_env():
    kw = dict(wheel_model="rollers", payload_mass=[5.0, 15.0], payload_offset=[0.1, 0.0, 0.0],
              motor_strength=[0.8, 1.0], floor_friction=[0.5, 0.8])
    env = gym.make_vec(BASE_ID, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    _, info = env.reset(seed=4)
    masses = info["scenario"]["payload_mass"]
    assert len(set(masses.tolist())) == 3
    batch = env.unwrapped.batch
    body = env.unwrapped.model.body("payload_base").id
    np.testing.assert_array_equal(batch.expanded("body_mass")[:, body], masses)
    for i in range(3):
        single = gym.make(BASE_ID, **kw)
        sc = single.reset(seed=4 + i)[1]["scenario"]
        assert sc["payload_mass"] == masses[i]
        np.testing.assert_array_equal(sc["motor_strength"], info["scenario"]["motor_strength"][i])
        m_i = batch.get_model(i)
        assert m_i.body_subtreemass[0] == pytest.approx(single.unwrapped.model.body_subtreemass[0], abs=1e-12)


def test_render_one_frame_per_sub_env():
    env = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal",
                       render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    env.close()


def test_batched_baseline_matches_one_at_a_time():
    for env_id in omni_gym.ENV_IDS:
        env = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", wheel_model="ideal")
        policy = omni_gym.make_baseline(env)
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            obs, *_ = env.step(policy(obs))
        obs[2, 0] = np.nan
        batched = policy(obs)
        single = np.stack([policy(o) for o in obs])
        np.testing.assert_allclose(batched, single, atol=1e-6)  # float32 actions
        assert (batched[2] == 0).all()


def test_residual_vector_wrapper_and_sb3_adapter():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from omni_gym.sb3 import SB3VecEnv
    from omni_gym.wrappers import ResidualVectorWrapper

    with pytest.raises(ValueError, match="same_step"):
        SB3VecEnv(gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point"))
    venv = gym.make_vec(BASE_ID, num_envs=4, vectorization_mode="vector_entry_point", wheel_model="ideal",
                        autoreset_mode="same_step", episode_duration=0.2)
    venv = ResidualVectorWrapper(venv, alpha=0.2, residual_penalty=0.1)
    sb3_env = SB3VecEnv(venv, info_keys=("position_error",))
    sb3_env.seed(3)
    obs = sb3_env.reset()
    assert obs.shape == (4, 31)
    for _ in range(20):
        obs, reward, dones, infos = sb3_env.step(np.zeros((4, 3)))
        assert reward.dtype == np.float32 and "position_error" in infos[0]
    assert dones.all()
    assert infos[0]["TimeLimit.truncated"] is True
    terminal = infos[0]["terminal_observation"]
    assert terminal.shape == (31,) and not np.allclose(terminal, obs[0])
    model = PPO("MlpPolicy", VecNormalize(sb3_env), n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64


# ============================================================================ review regressions
def test_sb3_infos_of_finished_episodes_are_their_last_step():
    from omni_gym.sb3 import SB3VecEnv

    venv = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal",
                        autoreset_mode="same_step", episode_duration=0.02)
    env = SB3VecEnv(venv, info_keys=("time", "base_pose"))
    env.reset()
    env.step(np.zeros((2, 3)))
    _, _, dones, infos = env.step(np.zeros((2, 3)))
    assert dones.all()
    assert infos[0]["time"] == pytest.approx(0.02) and env.reset_infos[0]["time"] == 0.0
    assert infos[1]["base_pose"].shape == (3,)


def test_max_episode_steps_as_sync():
    native, sync = make_pair(BASE_ID, 2, wheel_model="ideal", max_episode_steps=3)
    assert run_both(native, sync, steps=8) == 4


def test_residual_penalty_not_charged_on_restart():
    from omni_gym.wrappers import ResidualVectorWrapper

    venv = gym.make_vec(BASE_ID, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal",
                        episode_duration=0.02)
    env = ResidualVectorWrapper(venv, residual_penalty=1.0)
    env.reset(seed=0)
    ones = np.ones((2, 3))
    env.step(ones)
    _, _, _, truncated, _ = env.step(ones)
    assert truncated.all()
    _, reward, _, _, info = env.step(ones)  # the restart step
    assert (reward == 0.0).all() and not info["_reward_residual"].any()


@pytest.mark.parametrize("wheel_model", ["rollers", "ideal"])
def test_divergence_with_noise_stays_equivalent(wheel_model):
    """A diverged sub-env draws no observation noise, as the single env, so the next episode matches."""
    kw = dict(wheel_model=wheel_model, action_mode="wheel_torque", obs_noise_std=0.01, episode_duration=0.1)
    native, sync = make_pair(WB_ID, 2, **kw)
    native.reset(seed=3)
    sync.reset(seed=3)
    zero = np.zeros(native.action_space.shape)
    native.step(zero)
    sync.step(zero)
    u = native.unwrapped
    dof = u.model.joint(u.plant.params.arm.joints[0].name).dofadr[0]
    u.core.physics.qvel[0, dof] = 1e12
    sync.envs[0].unwrapped.data.qvel[dof] = 1e12
    for t in range(6):
        out_n, out_s = native.step(zero), sync.step(zero)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out_n, out_s, strict=True):
            assert_close_tree(x, y, f"step {t} {name}")
    assert out_n[4]["time"][0] > 0  # sub-env 0 restarted and went on


def test_returned_info_is_not_kept():
    env = gym.make_vec(WB_ID, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal",
                       action_mode="wheel_torque")
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    _, _, _, _, info = env.step(zero)
    truth = info["base_pose"][1].copy()
    info["base_pose"][:] = 999.0
    u = env.unwrapped
    u.core.physics.qvel[1, u.model.joint(u.plant.params.arm.joints[0].name).dofadr[0]] = 1e12
    _, _, terminated, _, info2 = env.step(zero)
    assert terminated[1] and np.array_equal(info2["base_pose"][1], truth)


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_action_layout_does_not_matter(env_id):
    """A Fortran-ordered action batch (which the step's kernel bound for C-ordered ones does not take)
    gives the same steps as the same actions C-ordered."""
    a, b = (gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", wheel_model="ideal")
            for _ in range(2))
    a.reset(seed=4), b.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        act = rng.uniform(-1, 1, a.action_space.shape)
        out_c, out_f = a.step(np.ascontiguousarray(act)), b.step(np.asfortranarray(act))
        for x, y in zip(out_c[:4], out_f[:4], strict=True):
            np.testing.assert_array_equal(x, y)
