"""Model-mismatch and sensing keyword arguments of the environments (omni_gym.envs.mismatch).

Physics checks push the base with a fixed wrench from rest (``reset_noise_scale=0``) and compare the
velocity it reaches: on the ideal plant F = m·a holds exactly, so payload and motor strength checks
are tight; the rollers plant is checked for direction only. Warnings are errors throughout. The whole file
runs in a few seconds.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import omni_gym
from omni_gym.envs.mismatch import MISMATCH_KEYS
from omni_gym.robot.params import DEFAULT_PARAMS

pytestmark = pytest.mark.filterwarnings("error")

BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"

DEFAULTS = dict(payload_mass=0.0, payload_location="base", payload_offset=(0.0, 0.0, 0.0), floor_friction=None,
                wheel_friction=0.0, wheel_viscous_friction=0.0, motor_strength=1.0, obs_noise_std=0.0,
                encoder_counts=None, action_delay=0)




def push(wheel_model: str = "ideal", action=(0.1, 0.0, 0.0), steps: int = 1, env_id: str = BASE_ID, **mismatch):
    """Base velocity (ẋ, ẏ, ψ̇, true state) after ``steps`` control steps of a constant action from rest."""
    env = gym.make(env_id, wheel_model=wheel_model, reset_noise_scale=0.0, **mismatch)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    a[: len(action)] = action
    for _ in range(steps):
        env.step(a)
    u = env.unwrapped
    v = u.plant.planar_states(u.data.qpos[None], u.data.qvel[None])[0, 3:]
    env.close()
    return v


def test_keys_documented():
    assert set(DEFAULTS) == set(MISMATCH_KEYS)


# ==================================================================== defaults change nothing
@pytest.mark.parametrize("env_id, wheel_model", [(BASE_ID, "rollers"), (BASE_ID, "ideal"), (WB_ID, "rollers"),
                                                 (WB_ID, "ideal")])
def test_defaults_change_nothing(env_id, wheel_model):
    plain = gym.make(env_id, wheel_model=wheel_model)
    explicit = gym.make(env_id, wheel_model=wheel_model, **DEFAULTS)
    nominal_mu = gym.make(env_id, wheel_model=wheel_model, floor_friction=DEFAULT_PARAMS.contact.friction)
    assert not explicit.unwrapped.mismatch.active
    policy = omni_gym.make_baseline(plain)
    obs = [e.reset(seed=2)[0] for e in (plain, explicit, nominal_mu)]
    for _ in range(15):
        np.testing.assert_array_equal(obs[1], obs[0])
        np.testing.assert_array_equal(obs[2], obs[0])
        a = policy(obs[0])
        out = [e.step(a) for e in (plain, explicit, nominal_mu)]
        obs = [o[0] for o in out]
        assert out[0][1] == out[1][1] == out[2][1]


# ============================================================================ payload
def test_payload_mass_changes_simulated_mass():
    m0 = gym.make(BASE_ID, wheel_model="ideal").unwrapped.model
    for loc, env_id, dm in (("base", BASE_ID, 10.0), ("base", WB_ID, 3.0), ("ee", WB_ID, 0.7)):
        env = gym.make(env_id, wheel_model="ideal", payload_mass=dm, payload_location=loc)
        ref = gym.make(env_id, wheel_model="ideal")
        env.reset(seed=0)
        ref.reset(seed=0)
        m, mr = env.unwrapped.model, ref.unwrapped.model
        base = m.body("base_link").id
        assert m.body_subtreemass[base] == pytest.approx(mr.body_subtreemass[base] + dm, abs=1e-6)
        assert m.body(f"payload_{loc}").mass[0] == pytest.approx(dm)
    assert m0.body("payload_base").mass[0] < 1e-6


@pytest.mark.parametrize("dm", [5.0, 15.0])
def test_payload_reduces_acceleration_by_mass_ratio(dm):
    """Ideal plant, a fixed body force Fx from rest: a ∝ 1/m_eff, m_eff = robot mass + wheel armature."""
    model = gym.make(BASE_ID, wheel_model="ideal").unwrapped.model
    m_eff = model.body_subtreemass[model.body("base_link").id] + model.dof_armature[0]
    v0 = push()
    v1 = push(payload_mass=dm)
    assert v1[0] / v0[0] == pytest.approx(m_eff / (m_eff + dm), rel=1e-3)
    # and F = m·a itself, the action scale being 4·τ_max/r
    env = gym.make(BASE_ID, wheel_model="ideal").unwrapped
    assert v0[0] == pytest.approx(0.1 * env.wrench_scale[0] / m_eff * env.dt, rel=1e-3)


def test_payload_slows_rollers_too():
    v0 = push("rollers", steps=5)
    v1 = push("rollers", steps=5, payload_mass=15.0)
    assert 0 < v1[0] < 0.8 * v0[0]


# ===================================================================== per-episode draws
RANGES = dict(payload_mass=[5.0, 15.0], wheel_friction=[0.0, 0.1], wheel_viscous_friction=[0.0, 0.01],
              motor_strength=[0.8, 1.0], action_delay=[0, 3], floor_friction=[0.4, 0.9])


def _scenario(env, seed=None):
    _, info = env.reset(seed=seed)
    return info["scenario"]


def _same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a)


def test_ranges_drawn_per_episode_from_the_seed():
    env = gym.make(BASE_ID, wheel_model="ideal", **RANGES)
    other = gym.make(BASE_ID, wheel_model="ideal", **RANGES)
    s0 = _scenario(env, 0)
    assert set(s0) >= {"payload_mass", "floor_friction", "wheel_friction", "wheel_viscous_friction",
                       "motor_strength", "action_delay"}
    for key, (lo, hi) in RANGES.items():
        v = np.asarray(s0[key])
        assert ((lo <= v) & (v <= hi)).all(), key
    assert np.asarray(s0["motor_strength"]).shape == (4,)
    assert len(set(np.asarray(s0["motor_strength"]).tolist())) == 4, "one draw per motor"
    assert isinstance(s0["action_delay"], int)
    assert _same(_scenario(other, 0), s0)  # same seed, same draw
    s1 = _scenario(env, 1)
    for key in ("payload_mass", "wheel_friction", "wheel_viscous_friction", "floor_friction"):
        assert s1[key] != s0[key], key
    assert not np.array_equal(s1["motor_strength"], s0["motor_strength"])
    s_next = _scenario(env)  # next episode, no new seed: a new draw
    assert s_next["payload_mass"] != s1["payload_mass"]
    assert _same(_scenario(env, 0), s0)  # reseeding repeats the sequence
    # the drawn payload is the simulated one
    m = env.unwrapped.model
    assert m.body("payload_base").mass[0] == pytest.approx(s0["payload_mass"])
    # whole-body env: one strength per wheel and arm motor
    wb = gym.make(WB_ID, wheel_model="ideal", motor_strength=[0.8, 1.0])
    assert np.asarray(_scenario(wb, 0)["motor_strength"]).shape == (9,)


def test_action_delay_range_covers_all_values():
    env = gym.make(BASE_ID, wheel_model="ideal", action_delay=[1, 2])
    seen = {_scenario(env, s)["action_delay"] for s in range(20)}
    assert seen == {1, 2}


def test_constant_values_reported():
    env = gym.make(BASE_ID, wheel_model="ideal", payload_mass=3.0, motor_strength=0.9)
    s = _scenario(env, 0)
    assert s["payload_mass"] == 3.0 and s["floor_friction"] is None and s["action_delay"] == 0
    np.testing.assert_array_equal(s["motor_strength"], 0.9)


# ============================================================================== friction
def test_floor_friction_lets_rollers_slip():
    """A full-force push: on a slippery floor the wheels spin and the base accelerates less."""
    slippery = push("rollers", action=(1.0, 0.0, 0.0), steps=20, floor_friction=0.2)
    grippy = push("rollers", action=(1.0, 0.0, 0.0), steps=20, floor_friction=1.0)
    assert 0 < slippery[0] < 0.5 * grippy[0]
    # μ·g bounds the acceleration on the slippery floor (1.2 for margin: contact softness, wheel spin-up)
    assert slippery[0] / 0.2 <= 1.2 * 0.2 * 9.81


def test_floor_friction_accepted_and_inert_on_ideal():
    a = push("ideal", action=(1.0, 0.0, 0.0), steps=20, floor_friction=0.2)
    b = push("ideal", action=(1.0, 0.0, 0.0), steps=20)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("wheel_model", ["ideal", "rollers"])
def test_wheel_coulomb_friction_slows_a_small_wrench(wheel_model):
    v0 = push(wheel_model, steps=20)
    v1 = push(wheel_model, steps=20, wheel_friction=0.1)
    assert 0 < v1[0] < 0.9 * v0[0]
    if wheel_model == "ideal":
        # the four gearboxes resist with 4·c/r along x once the wheels turn (tanh-smoothed at rest)
        model = gym.make(BASE_ID, wheel_model="ideal").unwrapped.model
        m_eff = model.body_subtreemass[model.body("base_link").id] + model.dof_armature[0]
        expected = 4 * 0.1 / DEFAULT_PARAMS.base.wheel_radius / m_eff * 0.2
        assert v0[0] - v1[0] == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("wheel_model", ["ideal", "rollers"])
def test_wheel_viscous_friction_slows(wheel_model):
    v0 = push(wheel_model, steps=20)
    v1 = push(wheel_model, steps=20, wheel_viscous_friction=0.05)
    assert 0 < v1[0] < 0.99 * v0[0]


@pytest.mark.parametrize("wheel_model", ["ideal", "rollers"])
def test_nominal_wheel_damping_survives_reset(wheel_model):
    params = dataclasses.replace(DEFAULT_PARAMS, base=dataclasses.replace(DEFAULT_PARAMS.base, wheel_damping=0.05))
    env = gym.make(BASE_ID, wheel_model=wheel_model, params=params)
    env.reset(seed=0)
    u = env.unwrapped
    plant = u.plant
    if not plant.ideal:  # MuJoCo's own damping at the wheel hinges
        np.testing.assert_allclose(plant.model.dof_damping[plant.wheel_dof], 0.05)
        return
    # the ideal plant applies it: with zero torque, the wrench MuJoCo gets is J_b (−0.05 ω)
    a = np.zeros(env.action_space.shape, np.float32)
    a[0] = 0.5
    for _ in range(20):
        obs, *_ = env.step(a)
    omega = obs[9:13]  # wheel speeds, J_bᵀ ν
    env.step(np.zeros(env.action_space.shape, np.float32))
    np.testing.assert_allclose(u.data.ctrl[plant.wrench_act], plant.mapping.J_b @ (-0.05 * omega), rtol=1e-9)


# ========================================================================= motor strength
def test_motor_strength_scales_acceleration_on_ideal():
    v1 = push()
    v_half = push(motor_strength=0.5)
    assert v_half[0] / v1[0] == pytest.approx(0.5, rel=0.01)
    v_rng = push(motor_strength=[0.5, 0.5])
    np.testing.assert_allclose(v_rng, v_half)
    # a rotation too: all four wheels weakened alike
    w1 = push(action=(0.0, 0.0, 0.1))
    w_half = push(action=(0.0, 0.0, 0.1), motor_strength=0.5)
    assert w_half[2] / w1[2] == pytest.approx(0.5, rel=0.01)


def test_motor_strength_per_motor():
    """One value per motor (FL, FR, RL, RR): all alike is the scalar; with the left wheels weak the right
    ones push harder and a straight push turns left (yaw rate > 0, as a tracked vehicle steers); with the
    right ones weak it turns right as fast to within 5 %; a wrong count is refused."""
    v_half = push(motor_strength=0.5)
    np.testing.assert_allclose(push(motor_strength=[0.5, 0.5, 0.5, 0.5]), v_half)
    left_weak = push(steps=5, motor_strength=[0.5, 1.0, 0.5, 1.0])
    right_weak = push(steps=5, motor_strength=[1.0, 0.5, 1.0, 0.5])
    assert left_weak[2] > 1e-3 and right_weak[2] == pytest.approx(-left_weak[2], rel=0.05)
    assert 0.5 * push(steps=5)[0] < left_weak[0] < push(steps=5)[0]
    wb = gym.make(WB_ID, wheel_model="ideal", motor_strength=[0.9] * 4 + [0.5, 0.6, 0.7, 0.8, 1.0])
    np.testing.assert_array_equal(_scenario(wb, 0)["motor_strength"], [0.9] * 4 + [0.5, 0.6, 0.7, 0.8, 1.0])
    with pytest.raises(ValueError, match="one value per motor \\(4: the 4 wheels\\); got 3"):
        gym.make(BASE_ID, motor_strength=[0.9, 0.9, 0.9])
    with pytest.raises(ValueError, match="9: the 4 wheels then the arm joints"):
        gym.make(WB_ID, motor_strength=[0.9] * 4)
    with pytest.raises(ValueError, match="each motor.*finite"):
        gym.make(BASE_ID, motor_strength=[0.9, 0.9, float("nan"), 0.9])


# ============================================================================ action delay
def _pose_trajectory(delay, wheel_model, n=14):
    env = gym.make(BASE_ID, wheel_model=wheel_model, reset_noise_scale=0.0, action_delay=delay)
    obs, _ = env.reset(seed=0)
    poses = [obs[:3].copy()]
    for i in range(n):
        a = np.array([0.3, -0.2, 0.1], np.float32) if i < 2 else np.zeros(3, np.float32)
        obs, *_ = env.step(a)
        poses.append(obs[:3].copy())
    return np.array(poses)


@pytest.mark.parametrize("k", [1, 3])
def test_action_delay_shifts_response_ideal(k):
    p0 = _pose_trajectory(0, "ideal")
    pk = _pose_trajectory(k, "ideal")
    assert np.abs(p0[-1] - p0[0]).max() > 1e-3  # the pulse moved the robot
    np.testing.assert_array_equal(pk[: k + 1], np.repeat(p0[:1], k + 1, axis=0))  # nothing for k steps
    np.testing.assert_allclose(pk[k:], p0[: len(p0) - k], atol=1e-12)


def test_action_delay_shifts_response_rollers():
    k = 2
    p0 = _pose_trajectory(0, "rollers")
    pk = _pose_trajectory(k, "rollers")
    moved = np.abs(p0[-1] - p0[0]).max()
    assert moved > 1e-2
    assert np.abs(pk[: k + 1] - pk[0]).max() < 1e-4  # at rest (µm settling drift) until the delayed pulse
    assert np.abs(pk[k:] - p0[: len(p0) - k]).max() < 0.03 * moved


# ======================================================================= sensing: noise
@pytest.mark.parametrize("env_id, noisy", [
    (BASE_ID, np.r_[0:6, 9:13]),  # pose, velocity, wheel speeds (then body twist and errors from them)
    (WB_ID, np.r_[0:16, 19:23]),  # q, q̇, wheel speeds
])
def test_obs_noise(env_id, noisy):
    std = 0.01
    clean = gym.make(env_id, wheel_model="ideal")
    noisy_env = gym.make(env_id, wheel_model="ideal", obs_noise_std=std)
    zero = np.zeros(clean.action_space.shape, np.float32)
    diffs = []
    oc, _ = clean.reset(seed=4)
    on, _ = noisy_env.reset(seed=4)
    diffs.append(on - oc)
    for _ in range(30):  # zero action: the true states stay identical
        oc, *_ = clean.step(zero)
        on, *_ = noisy_env.step(zero)
        diffs.append(on - oc)
    np.testing.assert_array_equal(noisy_env.unwrapped.plant.data.qpos, clean.unwrapped.plant.data.qpos)
    d = np.array(diffs)[:, noisy]
    assert (d != 0).all()
    assert d.std() == pytest.approx(std, rel=0.15)
    assert abs(d.mean()) < 4 * std / math.sqrt(d.size)


@pytest.mark.parametrize("wheel_model", ["ideal", "rollers"])
def test_obs_noise_is_the_rows_own_normal_draws(wheel_model):
    """Each step's noise is Generator.normal(0, σ) of the env's own generator, drawn in the order planar
    state, arm joints, joint rates, wheel speeds: the observation of a noisy env minus that of a clean one
    in the same state is exactly those draws (the whole body: q = base pose and joints, q̇, wheel speeds)."""
    std = 0.01
    clean = gym.make(WB_ID, wheel_model=wheel_model)
    noisy = gym.make(WB_ID, wheel_model=wheel_model, obs_noise_std=std)
    zero = np.zeros(clean.action_space.shape, np.float32)
    clean.reset(seed=5)
    noisy.reset(seed=5)
    for _ in range(3):
        twin = copy.deepcopy(noisy.unwrapped.core.rngs[0])
        oc, *_ = clean.step(zero)
        on, *_ = noisy.step(zero)
        d = twin.normal(0.0, std, 6 + 2 * 5 + 4)  # planar (pose, velocity), joints, joint rates, wheel speeds
        expected = np.concatenate([d[0:3], d[6:11], d[3:6], d[11:16], d[16:20]])
        np.testing.assert_allclose((on - oc)[np.r_[0:16, 19:23]], expected, rtol=0, atol=1e-12)
        assert twin.bit_generator.state == noisy.unwrapped.core.rngs[0].bit_generator.state  # nothing else drawn


def test_whole_body_task_entries_follow_the_measured_q():
    clean = gym.make(WB_ID, wheel_model="ideal")
    noisy = gym.make(WB_ID, wheel_model="ideal", obs_noise_std=0.01)
    oc, _ = clean.reset(seed=4)
    on, _ = noisy.reset(seed=4)
    assert not np.allclose(on[23:26], oc[23:26]), "ee_position identical to the noiseless env"


# ==================================================================== sensing: encoders
def test_encoder_counts_quantise_arm_joints():
    n = 400
    env = gym.make(WB_ID, wheel_model="ideal", encoder_counts=n)
    gears = np.array([j.gear for j in env.unwrapped.params.arm.joints])
    res = 2 * np.pi / (n * gears)
    res_w = 2 * np.pi / (n * DEFAULT_PARAMS.base.wheel_gear_ratio)
    obs, _ = env.reset(seed=0)
    plant = env.unwrapped.plant
    rng = np.random.default_rng(0)
    for step in range(8):
        k = obs[3:8] / res
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)
        true = env.unwrapped.data.qpos[plant.arm_qpos]
        assert (np.abs(obs[3:8] - true) <= res + 1e-12).all()  # within one count of the truth
        if step:
            kw = obs[19:23] * env.unwrapped.dt / res_w  # wheel rates: differenced counts
            np.testing.assert_allclose(kw, np.round(kw), atol=1e-6)
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, env.action_space.shape).astype(np.float32))
    assert np.abs(obs[19:23]).max() > 0


def test_encoder_counts_base_wheels():
    n = 400
    env = gym.make(BASE_ID, wheel_model="rollers", encoder_counts=n)
    res_w = 2 * np.pi / (n * DEFAULT_PARAMS.base.wheel_gear_ratio)
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, 0.0, 0.0], np.float32))
        kw = obs[9:13] * env.unwrapped.dt / res_w
        np.testing.assert_allclose(kw, np.round(kw), atol=1e-6)
    assert np.abs(obs[9:13]).max() > 0


# ============================================================================= bad values
@pytest.mark.parametrize("kwargs, exc, pattern", [
    (dict(payload_mas=1.0), TypeError, r"payload_mas\b.*payload_mass.*action_delay"),
    (dict(payload_mass=-1.0), ValueError, "payload_mass"),
    (dict(payload_mass=[5.0, 1.0]), ValueError, "payload_mass.*low.*high"),
    (dict(payload_mass=float("nan")), ValueError, "payload_mass.*finite"),
    (dict(payload_mass="heavy"), ValueError, "payload_mass"),
    (dict(payload_mass=[1.0, 2.0, 3.0]), ValueError, "payload_mass"),
    (dict(floor_friction=-0.1), ValueError, "floor_friction"),
    (dict(wheel_friction=float("inf")), ValueError, "wheel_friction"),
    (dict(wheel_viscous_friction=-1.0), ValueError, "wheel_viscous_friction"),
    (dict(motor_strength=[1.0, 0.5]), ValueError, "motor_strength"),
    (dict(motor_strength=float("nan")), ValueError, "motor_strength"),
    (dict(action_delay=1.5), ValueError, "action_delay"),
    (dict(action_delay=-1), ValueError, "action_delay"),
    (dict(action_delay=[2, 1]), ValueError, "action_delay"),
    (dict(action_delay=True), ValueError, "action_delay"),
    (dict(payload_location="ee"), ValueError, "payload_location"),
    (dict(payload_location="roof"), ValueError, "payload_location.*roof"),
    (dict(payload_offset=[1.0, 2.0]), ValueError, "payload_offset"),
    (dict(obs_noise_std=-1.0), ValueError, "obs_noise_std"),
    (dict(obs_noise_std=float("nan")), ValueError, "obs_noise_std"),
    (dict(encoder_counts=0), ValueError, "encoder_counts"),
    (dict(encoder_counts=2.5), ValueError, "encoder_counts"),
    (dict(encoder_counts=True), ValueError, "encoder_counts"),
])
def test_bad_values_raise_naming_the_argument(kwargs, exc, pattern):
    with pytest.raises(exc, match=pattern):
        gym.make(BASE_ID, wheel_model="ideal", **kwargs)


def test_ee_payload_accepted_on_whole_body():
    env = gym.make(WB_ID, wheel_model="ideal", payload_location="ee", payload_mass=0.5)
    env.reset(seed=0)


@pytest.mark.parametrize("offset", ["abc", [1.0, "x", 2.0]])
def test_bad_payload_offset_message(offset):
    with pytest.raises(ValueError) as err:
        gym.make(BASE_ID, wheel_model="ideal", payload_offset=offset)
    assert "payload_offset" in str(err.value)


def test_numpy_scalars_accepted():
    gym.make(BASE_ID, wheel_model="ideal", obs_noise_std=np.float32(0.01), motor_strength=np.float32(0.9),
             action_delay=np.int64(1), encoder_counts=np.int64(400))


@pytest.mark.parametrize("wheel_model", ["rollers", "ideal"])
def test_weak_motors_are_not_reported_as_clipping(wheel_model):
    """motor_strength < 1 scales what the motors deliver; only the motor envelope counts as clipping."""
    env = gym.make(BASE_ID, wheel_model=wheel_model, motor_strength=0.9)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(3, 1e-3, np.float32))
    assert info["action_clipped"] is False
    a = float(np.float32(1e-3))  # the action as the env receives it
    requested = env.unwrapped.plant.mapping.wheel_torques(a * env.unwrapped.action_scale[:3])
    np.testing.assert_allclose(info["wheel_torques"], 0.9 * requested, rtol=1e-12)
    _, _, _, _, info = env.step(np.ones(3, np.float32))
    assert info["action_clipped"] is True


@pytest.mark.parametrize("value", [["0.3", 0.5], [True, 1.0], [0.3, None]])
def test_a_range_of_strings_or_booleans_is_refused(value):
    with pytest.raises(ValueError, match="floor_friction must be a number or \\[low, high\\] of numbers"):
        gym.make(BASE_ID, floor_friction=value)
