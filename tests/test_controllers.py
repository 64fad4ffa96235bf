"""The paper's controllers as policies, judged by what the simulated robot does.

- :func:`omni_gym.make_baseline` for every registered env, action mode, wrapper stack and vector
  env; actions lie in the action space and a batch of observations gives the single actions row by
  row.
- Closed loop: the vehicle controller tracks the §6 lemniscate on the ideal and the roller plant,
  the whole-body controller reaches the §5 setpoint; "wheel_torque" and "wrench" action modes give
  the same trajectory when nothing saturates; the wheels' spin inertia in the nominal model is what
  makes the base realise the commanded acceleration.
- Edge cases: non-finite observations, unreachable references, joint limits, singular arm poses and
  a 180° orientation error give finite actions inside the action space; a wrong shape is a
  ValueError.

Rollouts are short (3–16 s of simulated time, the ideal plant where the roller contact does not
matter) and cached per configuration; the whole file runs in a few seconds.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import ClipAction, RecordEpisodeStatistics, TimeLimit

import omni_gym
from omni_gym.control import (
    BaselinePolicy,
    VehicleComputedTorque,
    WholeBodyComputedTorque,
    make_baseline,
)
from omni_gym.control.nominal import NominalModel
from omni_gym.envs.base_tracking_v0 import BASE_OBSERVATION_STRUCTURE
from omni_gym.envs.whole_body_tracking_v0 import WHOLE_BODY_OBSERVATION_STRUCTURE
from omni_gym.robot.params import DEFAULT_PARAMS

pytestmark = pytest.mark.filterwarnings("error")

BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
ENV_IDS = tuple(omni_gym.ENV_IDS)
ACTION_MODES = ("wrench", "wheel_torque")


def _slices(structure: dict[str, int]) -> dict[str, slice]:
    out, i = {}, 0
    for name, n in structure.items():
        out[name] = slice(i, i + n)
        i += n
    return out


BS = _slices(BASE_OBSERVATION_STRUCTURE)
WS = _slices(WHOLE_BODY_OBSERVATION_STRUCTURE)


def in_space(space: gym.spaces.Box, a: np.ndarray) -> bool:
    return bool(space.contains(a)) and bool(np.isfinite(a).all())


# ----------------------------------------------------------------------------- rollouts
@functools.cache
def _rollout(env_id: str, seed: int = 0, gains: tuple = (), **env_kwargs) -> dict[str, np.ndarray]:
    """One episode with the baseline; per-step arrays (cached: treat the result as read-only)."""
    env = gym.make(env_id, **env_kwargs)
    policy = make_baseline(env, **dict(gains))
    obs, _ = env.reset(seed=seed)
    keys = ("time", "position_error", "orientation_error", "action_clipped", "diverged")
    rec: dict[str, list] = {k: [] for k in keys}
    rec.update(obs=[obs], action=[], desired_acceleration=[])
    while True:
        action = policy(obs)
        assert in_space(env.action_space, action), action
        rec["action"].append(action)
        rec["desired_acceleration"].append(
            policy.last_info.get("desired_acceleration", np.zeros(3)).copy()
        )
        obs, _, terminated, truncated, info = env.step(action)
        rec["obs"].append(obs)
        for k in keys:
            rec[k].append(info[k])
        if terminated or truncated:
            break
    env.close()
    out = {k: np.array(v) for k, v in rec.items()}
    out["dt"] = env.unwrapped.dt
    for v in out.values():
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    return out


def rollout(
    env_id: str, seed: int = 0, gains: dict | None = None, **env_kwargs
) -> dict[str, np.ndarray]:
    return _rollout(env_id, seed, tuple(sorted((gains or {}).items())), **env_kwargs)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# ----------------------------------------------------------------------------- make_baseline
@pytest.mark.parametrize("action_mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_baseline_through_gymnasium_make(env_id, action_mode):
    env = gym.make(env_id, wheel_model="ideal", action_mode=action_mode)
    policy = make_baseline(env)
    assert isinstance(policy, BaselinePolicy)
    assert isinstance(
        policy, VehicleComputedTorque if env_id == BASE_ID else WholeBodyComputedTorque
    )
    assert policy.n_obs == env.observation_space.shape[0]
    assert policy.n_act == env.action_space.shape[0]
    assert policy.action_mode == action_mode
    np.testing.assert_array_equal(policy.action_scale, env.unwrapped.action_scale)
    obs, _ = env.reset(seed=1)
    observations = [obs]
    for _ in range(30):
        action = policy(obs)
        assert action.dtype == np.float32 and action.shape == env.action_space.shape
        assert in_space(env.action_space, action)
        obs, _, terminated, truncated, info = env.step(action)
        assert not info["diverged"]
        observations.append(obs)
    # a batch gives the single actions row by row
    batch = np.stack(observations)
    actions = policy(batch)
    assert actions.shape == (len(batch), policy.n_act) and actions.dtype == np.float32
    np.testing.assert_array_equal(actions, np.stack([policy(o) for o in batch]))
    # the package-level alias is the same factory
    np.testing.assert_array_equal(omni_gym.make_baseline(env)(obs), policy(obs))
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_baseline_through_wrappers(env_id):
    """Any wrapper stack: the controller finds the omni_gym env underneath."""
    env = RecordEpisodeStatistics(TimeLimit(ClipAction(gym.make(env_id, wheel_model="ideal")), 50))
    policy = make_baseline(env)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        action = policy(obs)
        assert in_space(env.action_space, action)
        obs, *_ = env.step(action)
    env.close()


def test_make_baseline_passes_gains():
    env = gym.make(BASE_ID, wheel_model="ideal")
    policy = make_baseline(env, kp=(1.0, 2.0, 3.0), kd=4.0, include_wheel_inertia=False)
    np.testing.assert_array_equal(policy.kp, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(policy.kd, [4.0, 4.0, 4.0])
    assert not policy.model.include_wheel_inertia
    wb = make_baseline(gym.make(WB_ID, wheel_model="ideal"), kp_position=7.0, damping=0.1)
    assert wb.kp[0] == 7.0 and wb.damping == 0.1


def test_make_baseline_uses_the_envs_welded_arm_pose():
    arm_q = (0.3, 0.8, -0.5, 0.2, 0.1)
    env = gym.make(BASE_ID, wheel_model="ideal", arm_q=arm_q)
    policy = make_baseline(env)
    # the nominal vehicle inertia is the plant's (the arm pose moves the base's centre of mass)
    np.testing.assert_allclose(
        policy.model.inertia(np.zeros(3)), _plant_inertia(env), rtol=1e-12, atol=1e-12
    )
    assert not np.allclose(
        make_baseline(gym.make(BASE_ID, wheel_model="ideal")).model.inertia(np.zeros(3)),
        policy.model.inertia(np.zeros(3)),
    )


def _plant_inertia(env) -> np.ndarray:
    import mujoco

    m, d = env.unwrapped.model, env.unwrapped.data
    env.reset(seed=0)
    d.qpos[:3] = 0.0
    mujoco.mj_forward(m, d)
    H = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, H)
    return H


@pytest.mark.parametrize("action_mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_baseline_sync_vector_env(env_id, action_mode):
    venv = gym.make_vec(
        env_id, num_envs=2, vectorization_mode="sync", wheel_model="ideal", action_mode=action_mode
    )
    assert isinstance(venv, gym.vector.SyncVectorEnv)
    policy = make_baseline(venv)
    obs, _ = venv.reset(seed=0)
    for _ in range(10):
        actions = policy(obs)
        assert actions.shape == venv.action_space.shape and in_space(venv.action_space, actions)
        np.testing.assert_array_equal(actions, np.stack([policy(o) for o in obs]))
        obs, *_ = venv.step(actions)
    venv.close()


def test_sync_vector_env_with_single_env_policy():
    """What works today: a policy made from one sub-env acts on the vector env's batch."""
    venv = gym.make_vec(WB_ID, num_envs=2, vectorization_mode="sync", wheel_model="ideal")
    policy = make_baseline(venv.envs[0])
    obs, _ = venv.reset(seed=0)
    for _ in range(10):
        actions = policy(obs)
        assert in_space(venv.action_space, actions)
        np.testing.assert_array_equal(actions, np.stack([policy(o) for o in obs]))
        obs, *_ = venv.step(actions)
    venv.close()


def test_make_baseline_rejects_other_envs():
    with pytest.raises(TypeError, match="no baseline"):
        make_baseline(gym.make("CartPole-v1"))


def test_predict_is_sb3_style():
    env = gym.make(WB_ID, wheel_model="ideal")
    policy = make_baseline(env)
    obs, _ = env.reset(seed=0)
    out = policy.predict(obs)
    assert isinstance(out, tuple) and len(out) == 2 and out[1] is None
    np.testing.assert_array_equal(out[0], policy(obs))
    action, state = policy.predict(
        np.stack([obs, obs]), state=None, episode_start=np.ones(2, bool), deterministic=True
    )
    assert state is None and action.shape == (2, env.action_space.shape[0])


# ----------------------------------------------------------------------------- closed loop: vehicle
def test_vehicle_tracks_lemniscate_on_ideal_plant():
    """§6 stage 1 on the ideal plant (nominal model = plant): mm errors after the catch-up.

    The reference starts at 1 m/s from rest; the error decays with the slow pole −1.36 s⁻¹ of
    ë + 150ė + 200e = 0, so the RMS over [2, 10] s is dominated by that transient (~17 mm at
    t = 2 s).
    """
    r = rollout(BASE_ID, wheel_model="ideal", reset_noise_scale=0.0, episode_duration=10.0)
    after = r["time"] > 2.0
    assert not r["diverged"].any()
    assert rms(r["position_error"][after]) < 5e-3, rms(r["position_error"][after])
    assert rms(r["orientation_error"][after]) < 5e-3, rms(r["orientation_error"][after])
    assert not r["action_clipped"][after].any()  # saturation only in the first tenths of a second
    late = r["time"] > 6.0
    assert r["position_error"][late].max() < 1.5e-3


def test_vehicle_tracks_lemniscate_on_roller_plant():
    """The same controller on the roller-contact plant (unknown to the nominal model)."""
    r = rollout(BASE_ID, wheel_model="rollers", reset_noise_scale=0.0, episode_duration=8.0)
    after = r["time"] > 2.0
    assert not r["diverged"].any()
    assert rms(r["position_error"][after]) < 1e-2, rms(r["position_error"][after])
    assert rms(r["orientation_error"][after]) < 1e-2, rms(r["orientation_error"][after])


def _regulation(action_mode: str, seed: int) -> dict[str, np.ndarray]:
    # tracking_end=0: regulation to the origin from the reset noise; a tolerance the base never
    # reaches keeps the circle stage (and its 1 m reference jump) from starting
    return rollout(
        BASE_ID,
        seed,
        wheel_model="ideal",
        action_mode=action_mode,
        tracking_end=0.0,
        origin_tolerance=1e-12,
        reset_noise_scale=0.03,
        episode_duration=3.0,
    )


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_wheel_torque_mode_equals_wrench_mode_without_saturation(seed):
    wrench, wheel = _regulation("wrench", seed), _regulation("wheel_torque", seed)
    for r in (wrench, wheel):  # nothing saturates
        assert not r["action_clipped"].any() and np.abs(r["action"]).max() < 0.9
    assert np.abs(wrench["obs"][0, :3]).max() > 0.01  # the robot really moves
    assert np.abs(wrench["obs"][-1, :3]).max() < 2e-3  # ... back to the origin
    np.testing.assert_allclose(wheel["obs"], wrench["obs"], rtol=0, atol=1e-6)


def test_wheel_inertia_makes_the_base_realise_the_desired_acceleration():
    """Ideal plant, one physics step per control step: with the wheels' spin inertia the base's
    acceleration is exactly the controller's ë_d (float32 action rounding aside); without it the
    plant realises H⁻¹ H_nominal ë_d, ~8 % short."""
    kw = dict(wheel_model="ideal", reset_noise_scale=0.0, episode_duration=3.0, frame_skip=1)
    r_with = rollout(BASE_ID, **kw)
    r_without = rollout(BASE_ID, gains={"include_wheel_inertia": False}, **kw)
    with_w, without = (
        NominalModel(arm="fixed"),
        NominalModel(arm="fixed", include_wheel_inertia=False),
    )
    shortfall = []
    for r, nominal in ((r_with, with_w), (r_without, without)):
        ok = ~r["action_clipped"]
        assert ok.sum() > 1000
        v = r["obs"][:, BS["base_velocity"]]
        realised = (v[1:] - v[:-1])[ok] / r["dt"]
        desired = r["desired_acceleration"][ok]
        q = r["obs"][:-1, BS["base_pose"]][ok]
        expected = np.stack(
            [
                np.linalg.solve(with_w.inertia(qi), nominal.inertia(qi) @ a)
                for qi, a in zip(q, desired, strict=True)
            ]
        )
        np.testing.assert_allclose(realised, expected, rtol=0, atol=1e-5 * np.abs(desired).max())
        shortfall.append(
            float(np.median(np.abs(realised - desired).max(axis=1) / np.abs(desired).max(axis=1)))
        )
    assert shortfall[0] < 1e-6, shortfall
    assert 0.05 < shortfall[1] < 0.12, shortfall


def test_wheel_inertia_improves_vehicle_tracking():
    """include_wheel_inertia=False (the paper's model) tracks measurably worse on the ideal plant,
    which has the spin inertia, once the start-up transient has died out (t > 6 s).

    Position: at the default 2 ms physics step the semi-implicit integrator's O(dt) error (amplified
    by K_D/K_P = 0.75 s, ~0.5 mm) hides the model error; with a 0.25 ms physics step (same 10 ms
    control period) the model error shows. Yaw: ψ_d = 0 and only the inertia coupling excites it.
    """
    kw = dict(wheel_model="ideal", reset_noise_scale=0.0, episode_duration=16.0)
    fine = dict(kw, physics_dt=0.00025, frame_skip=40)
    off = {"include_wheel_inertia": False}
    late = rollout(BASE_ID, **kw)["time"] > 6.0
    pos = {
        g: rms(rollout(BASE_ID, gains=gg, **fine)["position_error"][late])
        for g, gg in (("with", {}), ("without", off))
    }
    yaw = {
        g: rms(rollout(BASE_ID, gains=gg, **kw)["orientation_error"][late])
        for g, gg in (("with", {}), ("without", off))
    }
    assert pos["without"] > 2.0 * pos["with"], pos
    assert yaw["without"] > 10.0 * yaw["with"], yaw
    assert pos["without"] < 1e-3 and yaw["without"] < 1e-3  # a small effect: PD absorbs most of it


# ------------------------------------------------------------------------- closed loop: whole body
def test_whole_body_reaches_setpoint_on_ideal_plant():
    """§5 stage 1 from the candle pose (singular J at t = 0): at t = 12 s within 1 cm, 0.05 rad."""
    r = rollout(WB_ID, wheel_model="ideal", reset_noise_scale=0.0, episode_duration=12.0)
    assert not r["diverged"].any()
    assert math.isclose(r["time"][-1], 12.0, abs_tol=1e-9)
    assert r["position_error"][-1] < 1e-2, r["position_error"][-1]
    assert r["orientation_error"][-1] < 0.05, r["orientation_error"][-1]
    # independently of the env's error terms: the observed end-effector pose against the setpoint
    obs = r["obs"][-1]
    np.testing.assert_allclose(obs[WS["ee_position"]], (5.0, 3.0, 0.4), atol=1e-2)
    qd = np.array([0.7065, 0.0, 0.7065, 0.0]) / math.hypot(0.7065, 0.7065)
    assert abs(float(obs[WS["ee_quat"]] @ qd)) > math.cos(0.05 / 2)
    # ... and it gets there at rest, arm inside its joint ranges
    assert np.abs(obs[WS["qdot"]]).max() < 0.05
    ranges = DEFAULT_PARAMS.arm.ranges
    assert ((obs[WS["q"]][3:] >= ranges[:, 0]) & (obs[WS["q"]][3:] <= ranges[:, 1])).all()


@pytest.mark.parametrize(
    "setpoint, quat",
    [
        ((1.0, 0.0, 5.0), (0.7065, 0.0, 0.7065, 0.0)),  # 5 m high: out of reach
        ((100.0, 0.0, 0.4), (0.7065, 0.0, 0.7065, 0.0)),  # 100 m away
        ((0.2, 0.0, 0.75), (0.0, 1.0, 0.0, 0.0)),  # tool turned upside down (180°)
    ],
)
def test_whole_body_infeasible_reference_stays_bounded(setpoint, quat):
    r = rollout(
        WB_ID,
        wheel_model="ideal",
        reset_noise_scale=0.0,
        episode_duration=3.0,
        setpoint=setpoint,
        setpoint_quat=quat,
    )
    assert not r["diverged"].any()
    assert np.isfinite(r["obs"]).all() and np.abs(r["action"]).max() <= 1.0
    # bounded approach: the base speed stays below the youBot's top speed of 0.8 m/s
    assert np.abs(r["obs"][:, WS["qdot"]][:, :2]).max() < 0.8


# ----------------------------------------------------------------------------- edge cases
@pytest.fixture(scope="module")
def wb():
    env = gym.make(WB_ID, wheel_model="ideal")
    obs, _ = env.reset(seed=0)
    return env, make_baseline(env), obs


@pytest.fixture(scope="module")
def vehicle():
    env = gym.make(BASE_ID, wheel_model="ideal")
    obs, _ = env.reset(seed=0)
    return env, make_baseline(env), obs


def check_bounded(env, policy, obs) -> np.ndarray:
    action = policy(obs)
    assert in_space(env.action_space, action), action
    return action


@pytest.mark.parametrize("fixture", ["wb", "vehicle"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_observation_gives_zero_action(fixture, bad, request):
    env, policy, obs = request.getfixturevalue(fixture)
    for i in (0, 5, len(obs) - 1):
        o = obs.copy()
        o[i] = bad
        np.testing.assert_array_equal(
            check_bounded(env, policy, o), np.zeros(env.action_space.shape)
        )
        assert policy.last_info.get("invalid_observation")
    # one bad row in a batch zeroes only that row
    batch = np.stack([obs, obs])
    batch[1, 2] = np.nan
    actions = policy(batch)
    np.testing.assert_array_equal(actions[1], 0.0)
    np.testing.assert_array_equal(actions[0], policy(obs))


@pytest.mark.parametrize("fixture", ["wb", "vehicle"])
def test_wrong_observation_shape_is_a_value_error(fixture, request):
    env, policy, obs = request.getfixturevalue(fixture)
    n = env.observation_space.shape[0]
    for bad in (
        obs[:-1],
        np.concatenate([obs, [0.0]]),
        np.zeros((2, n + 1)),
        np.zeros((2, 3, n)),
        np.float64(1.0),
    ):
        with pytest.raises(ValueError, match=rf"\({n},\)"):
            policy(bad)


def test_empty_batch(wb):
    env, policy, obs = wb
    assert policy(np.zeros((0, obs.size))).shape == (0, env.action_space.shape[0])


def test_vehicle_huge_errors_are_bounded(vehicle):
    env, policy, obs = vehicle
    for scale in (1e2, 1e4):
        o = obs.copy()
        o[BS["pose_error"]] = (scale, -scale, 3.0)
        o[BS["velocity_error"]] = (-scale, scale, scale)
        o[BS["base_velocity"]] = (scale, scale, scale)
        a = check_bounded(env, policy, o)
        assert np.abs(a).max() == 1.0  # saturated, not wrapped around


@pytest.mark.parametrize(
    "ref", [(100.0, 0.0, 0.4), (-100.0, 50.0, 0.4), (0.2, 0.0, 5.0), (0.2, 0.0, -5.0)]
)
def test_unreachable_reference_is_bounded(wb, ref):
    env, policy, obs = wb
    o = obs.copy()
    o[WS["reference_position"]] = ref
    check_bounded(env, policy, o)
    # the task error is clamped: a far target gives a bounded approach, not a step
    assert np.linalg.norm(policy.last_info["task_error"][:3]) <= policy.max_position_error + 1e-12


def _arm_state(obs: np.ndarray, arm_q, arm_qd=None, base=(0.0, 0.0, 0.0)) -> np.ndarray:
    o = obs.copy()
    o[WS["q"]] = (*base, *arm_q)
    o[WS["qdot"]] = 0.0 if arm_qd is None else (0.0, 0.0, 0.0, *arm_qd)
    return o


@pytest.mark.parametrize("where", ["lower", "upper", "below", "above", "mixed"])
def test_arm_at_joint_limits_is_bounded(wb, where):
    env, policy, obs = wb
    ranges = env.unwrapped.params.arm.ranges
    q = {
        "lower": ranges[:, 0],
        "upper": ranges[:, 1],
        "below": ranges[:, 0] - 0.3,
        "above": ranges[:, 1] + 0.3,
        "mixed": np.where(np.arange(5) % 2, ranges[:, 0], ranges[:, 1]),
    }[where]
    for qd in (None, np.full(5, 2.0), np.full(5, -2.0)):
        check_bounded(env, policy, _arm_state(obs, q, qd))


SINGULAR_POSES = {
    "candle": (0.0, 0.0, 0.0, 0.0, 0.0),  # arm fully stretched upwards
    "candle-turned": (0.7, 0.0, 0.0, 0.0, -1.0),  # joints 2–4 aligned, vertical
    "wrist-vertical": (0.3, 0.5, -1.0, 0.5, 0.2),  # q2 + q3 + q4 = 0: joint 5 ∥ joint 1
}


@pytest.mark.parametrize("pose", list(SINGULAR_POSES))
def test_singular_jacobian_is_bounded(wb, pose):
    env, policy, obs = wb
    q = SINGULAR_POSES[pose]
    sigma = np.linalg.svd(
        policy.model.geometric_jacobian(np.r_[0.0, 0.0, 0.0, q]), compute_uv=False
    )
    assert sigma[-1] < 1e-3 * sigma[0], f"{pose} is not singular: {sigma}"
    check_bounded(env, policy, _arm_state(obs, q))
    # ... also with the reference demanding motion along the lost directions
    for ref_quat in ((0.7065, 0.0, 0.7065, 0.0), (0.0, 0.0, 0.0, 1.0)):
        o = _arm_state(obs, q)
        o[WS["reference_position"]] = (0.2, 0.0, 1.2)
        o[WS["reference_quat"]] = ref_quat
        o[WS["reference_velocity"]] = (0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
        check_bounded(env, policy, o)


def test_stretched_sideways_is_bounded(wb):
    """Joints 2–4 aligned with the arm horizontal (the arm's own Jacobian loses rank)."""
    env, policy, obs = wb
    q = (0.3, 1.2, 0.0, 0.0, 0.2)
    J = policy.model.geometric_jacobian(np.r_[0.0, 0.0, 0.0, q])
    sigma = np.linalg.svd(J[:, 3:], compute_uv=False)
    assert sigma[-1] < 1e-4 * sigma[0], sigma  # (not exactly 0: [D]'s candle angles are rounded)
    check_bounded(env, policy, _arm_state(obs, q))


@pytest.mark.parametrize(
    "ref_quat",
    [
        (0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 1.0, 0.0),
        (0.0, 0.0, 0.0, 1.0),
        (0.0, -1.0, 0.0, 0.0),
        (1e-9, 0.0, 0.0, 1.0),
    ],
)
def test_opposite_orientation_is_finite(wb, ref_quat):
    """Reference orientation 180° away from the end effector's (the candle's identity)."""
    env, policy, obs = wb
    o = _arm_state(obs, (0.0, 0.0, 0.0, 0.0, 0.0))
    ee_quat = policy.model.ee_pose(o[WS["q"]])[1]
    ref = np.asarray(ref_quat) / np.linalg.norm(ref_quat)
    assert abs(float(ee_quat @ ref)) < 1e-6  # really opposite
    o[WS["reference_quat"]] = ref
    check_bounded(env, policy, o)
    assert np.isfinite(policy.last_info["generalized_force"]).all()
    assert (
        np.linalg.norm(policy.last_info["task_error"][3:]) <= policy.max_orientation_error + 1e-12
    )


def test_degenerate_reference_quaternion_is_finite(wb):
    env, policy, obs = wb
    for ref_quat in ((0.0, 0.0, 0.0, 0.0), (1e-300, 0.0, 0.0, 0.0), (3.0, 0.0, 3.0, 0.0)):
        o = obs.copy()
        o[WS["reference_quat"]] = ref_quat
        check_bounded(env, policy, o)


def test_extreme_but_finite_state_is_bounded(wb):
    env, policy, obs = wb
    bound = env.observation_space.high[0]
    for value in (bound, -bound):
        o = obs.copy()
        o[WS["qdot"]] = value
        check_bounded(env, policy, o)
        o = obs.copy()
        o[WS["q"]][:3] = value
        check_bounded(env, policy, o)


# ============================================================================ batched evaluation
def test_batched_whole_body_law_equals_one_at_a_time(wb):
    """One call on a batch of hard cases (joint limits, singular poses, unreachable and opposite
    references, NaN, extreme rates) gives, row by row, the single-observation law's action."""
    env, policy, obs = wb
    ranges = env.unwrapped.params.arm.ranges
    rows = [obs]
    for q in (ranges[:, 0], ranges[:, 1] + 0.3, *SINGULAR_POSES.values(), (0.3, 1.2, 0.0, 0.0, 0.2)):
        rows.append(_arm_state(obs, q, np.full(5, 2.0)))
    for ref, quat in (((100.0, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0)), ((0.2, 0.0, 5.0), (0.0, 0.0, 0.0, 1.0))):
        o = obs.copy()
        o[WS["reference_position"]], o[WS["reference_quat"]] = ref, quat
        rows.append(o)
    o = obs.copy()
    o[WS["qdot"]] = 50.0
    rows.append(o)
    o = obs.copy()
    o[WS["q"].start + 2] = np.nan
    rows.append(o)
    batch = np.stack(rows)
    batched = policy(batch)
    single = np.stack([policy(r) for r in batch])
    np.testing.assert_allclose(batched, single, rtol=0, atol=1e-6)  # float32 actions
    assert in_space(env.action_space, batched[0]) and (batched[-1] == 0).all()


def test_batched_vehicle_law_equals_one_at_a_time(vehicle):
    env, policy, obs = vehicle
    rng = np.random.default_rng(3)
    batch = obs + rng.normal(0.0, [0.5] * 3 + [1.0] * 3 + [0.0] * 22, (16, obs.size))
    batch[:, BS["pose_error"]] = rng.normal(0.0, 0.2, (16, 3))
    batch[4, 0] = np.inf
    np.testing.assert_allclose(policy(batch), np.stack([policy(r) for r in batch]), rtol=0, atol=1e-6)


def test_batched_law_never_passes_nan_on(vehicle):
    env, policy, obs = vehicle
    o = obs.copy()
    o[BS["pose_error"].start] = 1e306  # finite, but the law overflows
    assert (policy(o) == 0).all()
    assert (policy(np.stack([obs, o]))[1] == 0).all()


# ------------------------------------------------------------------ anticipation (the imitation expert)
ANTICIPATION_ENV = dict(wheel_model="ideal", reset_noise_scale=0.0, regulation_end=8.0, episode_duration=10.0,
                        reference_preview=0.5)  # near the setpoint (within 3 cm) before the jump at 8 s


def test_anticipation_sets_off_before_the_jump_and_tracks_better():
    """With ``anticipate`` the robot heads for the lemniscate h = 0.5 s before the reference jumps there
    (1.87 m); until the preview sees the jump it acts exactly as the paper's law."""
    base = rollout(WB_ID, **ANTICIPATION_ENV)
    ahead = rollout(WB_ID, gains={"anticipate": True}, **ANTICIPATION_ENV)
    t = base["time"] - base["dt"]  # the time at which each action was taken
    before = t < 8.0 - 0.5 - 1e-9
    # equal to rounding: the anticipating law reads the env's error, the plain law its own kinematics of q
    np.testing.assert_allclose(ahead["action"][before], base["action"][before], rtol=0, atol=1e-9)
    assert not np.array_equal(ahead["action"][~before & (t <= 8.0)], base["action"][~before & (t <= 8.0)])
    # at the switch it is already on its way: nearer the lemniscate's start than the waiting baseline
    i = int(np.flatnonzero(base["time"] <= 8.0 + 1e-9)[-1])  # the last observation before the jump
    start = np.array([4 + 2 * math.sin(4.0), 4 + math.sin(8.0), 0.4])
    gap_base = np.linalg.norm(base["obs"][i][WS["ee_position"]] - start)
    gap_ahead = np.linalg.norm(ahead["obs"][i][WS["ee_position"]] - start)
    assert gap_ahead < gap_base - 0.15, (gap_ahead, gap_base)
    assert np.linalg.norm(base["obs"][i][WS["position_error"]]) < 0.05  # the baseline waited at the setpoint
    after = base["time"] > 8.0
    assert rms(ahead["position_error"][after]) < 0.85 * rms(base["position_error"][after])
    assert not ahead["diverged"].any()


def test_anticipation_batch_equals_single():
    r = rollout(WB_ID, gains={"anticipate": True}, **ANTICIPATION_ENV)
    env = gym.make(WB_ID, **ANTICIPATION_ENV)
    policy = make_baseline(env, anticipate=True, max_position_error=1.0)
    obs = np.asarray(r["obs"][::20])
    np.testing.assert_allclose(policy(obs), np.stack([policy(o) for o in obs]), atol=1e-5)


def test_anticipation_errors():
    with pytest.raises(ValueError, match="reference_preview"):
        make_baseline(gym.make(WB_ID, wheel_model="ideal"), anticipate=True)
    env = gym.make(WB_ID, wheel_model="ideal", reference_preview=0.5)
    with pytest.raises(ValueError, match="anticipate must be true or false"):
        make_baseline(env, anticipate="yes")
    with pytest.raises(ValueError, match="preview_at"):
        make_baseline(env, preview_at=3)
    with pytest.raises(ValueError, match="whole-body"):
        make_baseline(gym.make(BASE_ID, wheel_model="ideal"), anticipate=True)
    assert make_baseline(env, anticipate=True).preview_at == env.unwrapped.preview_at == 67
