"""References other than the paper's (``reference=``): the built-in random families and user objects.

Checked by what the simulated robot does: the paper's controller follows every smooth family to a
fraction of a millimetre (vehicle) or centimetres (whole body), and settles at each setpoint; a bad
user reference fails at reset, by name. About 40 s.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import omni_gym
from baselines import evaluate
from omni_gym.references import VEHICLE_WIDTH, Lissajous, Paths, PoseSetpoints, Waypoints, WholeBodySetpoints
from omni_gym.rollout import run_episode

BASE_ID, WB_ID = omni_gym.ENV_IDS


class Circle:
    """A user reference unlike any family: a circle of radius 1 m about (0, 1), the heading turning with
    the tangent, 20 s a lap (the robot starts on it)."""

    def __init__(self, period: float = 20.0) -> None:
        self.w = 2 * np.pi / period

    def at(self, t):
        a = self.w * np.asarray(t)
        x, y, psi = np.sin(a), 1 - np.cos(a), a
        dx, dy, dpsi = self.w * np.cos(a), self.w * np.sin(a), np.full_like(a, self.w)
        ddx, ddy = -self.w**2 * np.sin(a), self.w**2 * np.cos(a)
        return np.stack([x, y, psi, dx, dy, dpsi, ddx, ddy, np.zeros_like(a)], axis=1)


def test_families_are_listed_and_unknown_ones_refused():
    assert omni_gym.reference_families(BASE_ID) == ["paper", "lissajous", "waypoints", "setpoints", "mixed",
                                                     "smooth"]
    assert omni_gym.reference_families(WB_ID) == ["paper", "setpoints", "paths", "mixed", "paper_mixed"]
    with pytest.raises(ValueError, match=r"unknown reference 'circle' .*built-in: paper, lissajous"):
        gym.make(BASE_ID, reference="circle")
    with pytest.raises(TypeError, match=r"reference must be a name .* or an object with an at\(t\) method"):
        gym.make(BASE_ID, reference=3)


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_the_paper_is_the_default(env_id):
    a, b = gym.make(env_id, wheel_model="ideal"), gym.make(env_id, wheel_model="ideal", reference="paper")
    zero = np.zeros(a.action_space.shape, np.float32)
    oa, ob = a.reset(seed=4)[0], b.reset(seed=4)[0]
    for _ in range(30):
        np.testing.assert_array_equal(oa, ob)
        oa, ob = a.step(zero)[0], b.step(zero)[0]


@pytest.mark.parametrize("env_id, family, wheel_model, tolerance", [
    (BASE_ID, "lissajous", "rollers", 2e-3), (BASE_ID, "waypoints", "rollers", 2e-3),
    (BASE_ID, "lissajous", "ideal", 1e-3), (WB_ID, "paths", "ideal", 0.15),
])
def test_the_baseline_follows_the_smooth_families(env_id, family, wheel_model, tolerance):
    """Physics, not formulas: the paper's controller tracks each drawn path (RMS error after 2 s), so the
    paths are ones the robot can follow; and each seed draws its own path."""
    first = []
    for seed in (0, 1):
        env = gym.make(env_id, wheel_model=wheel_model, reference=family, episode_duration=20.0)
        ep = run_episode(env, omni_gym.make_baseline(env), seed=seed, record=("position_error", "reference",
                                                                               "stage"))
        assert np.sqrt(np.mean(ep["position_error"][200:] ** 2)) < tolerance, (seed, ep["position_error"].max())
        assert (ep["stage"] == 0).all() and not ep.last_info["diverged"]
        first.append(ep["reference"][100])
    assert not np.allclose(first[0], first[1])


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_the_baseline_settles_at_every_setpoint(env_id):
    """Every setpoint the family draws is reachable: at the end of each hold the robot is there."""
    env = gym.make(env_id, wheel_model="ideal", reference="setpoints", episode_duration=40.0)
    ep = run_episode(env, omni_gym.make_baseline(env), seed=2, record=("position_error", "time"))
    source = env.unwrapped.reference_rows.rows[0]
    ends = [s for s in source.starts[1:] if s < 40.0]
    assert ends, "no setpoint ended within the episode"
    for end in ends:
        k = int(np.searchsorted(ep["time"], end)) - 2  # the last steps before the jump
        assert ep["position_error"][k] < 0.02, (end, ep["position_error"][k])


def test_vehicle_families_keep_to_their_limits():
    t = np.linspace(0.0, 60.0, 6001)
    for family in (Lissajous(), Waypoints()):
        for seed in range(20):
            family.reset(np.random.default_rng(seed))
            r = family.at(t)
            assert r.shape == (t.size, VEHICLE_WIDTH)
            assert np.hypot(r[:, 3], r[:, 4]).max() <= family.max_speed + 1e-9
            assert np.hypot(r[:, 6], r[:, 7]).max() <= family.max_accel + 1e-9
            assert np.abs(r[:, 5]).max() <= family.max_yaw_rate + 1e-9
            np.testing.assert_allclose(r[0, :3], 0.0, atol=1e-12)  # it starts where the robot does
            # velocity and acceleration are the derivatives of the pose (central differences)
            np.testing.assert_allclose(np.gradient(r[:, :3], t, axis=0)[1:-1], r[1:-1, 3:6], atol=2e-3)
            np.testing.assert_allclose(np.gradient(r[:, 3:6], t, axis=0)[1:-1], r[1:-1, 6:9], atol=2e-2)
    s = PoseSetpoints()
    s.reset(np.random.default_rng(0))
    assert (s.at(t)[:, 3:] == 0).all()


def test_whole_body_paths_are_consistent():
    """Quaternions of unit norm; the angular velocity integrates the orientation (q̇ = ½ ω ⊗ q)."""
    t = np.linspace(0.0, 30.0, 30001)
    setpoints = WholeBodySetpoints()
    setpoints.reset(np.random.default_rng(3))
    np.testing.assert_allclose(np.linalg.norm(setpoints.at(t)[:, 3:7], axis=1), 1.0, atol=1e-12)
    for seed in range(3):
        family = Paths()
        family.reset(np.random.default_rng(seed))
        r = family.at(t)
        np.testing.assert_allclose(np.linalg.norm(r[:, 3:7], axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.gradient(r[:, :3], t, axis=0)[1:-1], r[1:-1, 7:10], atol=2e-3)
        assert np.linalg.norm(r[:, 7:10], axis=1).max() <= family.max_speed + 1e-9
        assert np.linalg.norm(r[:, 10:13], axis=1).max() <= family.max_rate + 1e-9
        q, w = r[:, 3:7], r[:, 10:13]
        wq = np.stack([-(w * q[:, 1:]).sum(1), w[:, 0] * q[:, 0] + w[:, 1] * q[:, 3] - w[:, 2] * q[:, 2],
                       w[:, 1] * q[:, 0] + w[:, 2] * q[:, 1] - w[:, 0] * q[:, 3],
                       w[:, 2] * q[:, 0] + w[:, 0] * q[:, 2] - w[:, 1] * q[:, 1]], axis=1)
        moving = np.abs(np.diff(q, axis=0)).max(axis=1) < 1e-3  # away from the setpoints' jumps
        dq = np.gradient(q, t, axis=0)
        np.testing.assert_allclose(dq[1:-1][moving[1:]], 0.5 * wq[1:-1][moving[1:]], atol=2e-3)


def test_a_user_reference_is_followed_and_each_row_draws_its_own():
    env = gym.make(BASE_ID, wheel_model="rollers", reference=Circle(), episode_duration=20.0)
    ep = run_episode(env, omni_gym.make_baseline(env), seed=0, record=("position_error",))
    assert np.sqrt(np.mean(ep["position_error"][200:] ** 2)) < 2e-3
    # with reset(rng), every row of a vector env has its own instance, as the single env seeded s + i
    venv = gym.make_vec(BASE_ID, num_envs=3, vectorization_mode="vector_entry_point", wheel_model="ideal",
                        reference="lissajous")
    obs_v, _ = venv.reset(seed=10)
    for i in range(3):
        single = gym.make(BASE_ID, wheel_model="ideal", reference="lissajous")
        np.testing.assert_array_equal(single.reset(seed=10 + i)[0], obs_v[i])
    assert not np.allclose(venv.unwrapped.core.reference_rows.rows[0].a, venv.unwrapped.core.reference_rows.rows[1].a)
    venv.close()


def _documented_examples():
    path = Path(__file__).resolve().parents[1] / "docs" / "examples" / "user_references.py"
    spec = importlib.util.spec_from_file_location("user_references_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["VehicleCircle", "VehicleSlalom"])
def test_the_documented_vehicle_references_are_derivatives_and_followed(name):
    """docs/examples/user_references.py (the held-out user references of docs/references.md): the velocity and
    acceleration are the pose's derivatives, and the paper's controller follows the reference on the rollers."""
    reference = getattr(_documented_examples(), name)()
    if hasattr(reference, "reset"):
        reference.reset(np.random.default_rng(1))
    t = np.linspace(0.0, 20.0, 4001)
    r = reference.at(t)
    np.testing.assert_allclose(r[0, :3], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.gradient(r[:, :3], t, axis=0)[1:-1], r[1:-1, 3:6], atol=2e-3)
    np.testing.assert_allclose(np.gradient(r[:, 3:6], t, axis=0)[1:-1], r[1:-1, 6:9], atol=2e-2)
    env = gym.make(BASE_ID, wheel_model="rollers", reference=reference, episode_duration=10.0)
    ep = run_episode(env, omni_gym.make_baseline(env), seed=0, record=("position_error",))
    assert np.sqrt(np.mean(ep["position_error"][200:] ** 2)) < 2e-3


class _Bad:
    def __init__(self, value):
        self.value = value

    def at(self, t):
        return self.value


@pytest.mark.parametrize("env_id, value, match", [
    (BASE_ID, np.zeros((1, 8)), r"returned shape \(1, 8\); expected \(1, 9\)"),
    (BASE_ID, np.full((1, 9), np.nan), r"non-finite entries at \[0, 1, 2"),
    (BASE_ID, "far", r"not an array of numbers"),
    (BASE_ID, np.r_[1e4, 0, 0, 0, 0, 0, 0, 0, 0][None], r"outside the world"),
    (WB_ID, np.r_[1, 2, 0.5, 1, 1, 0, 0, np.zeros(12)][None], r"the quaternion \(entries 3–6\) has norm 1.41421"),
    (WB_ID, np.zeros((2, 19)), r"returned shape \(2, 19\); expected \(1, 19\)"),
])
def test_a_bad_user_reference_fails_at_reset_by_name(env_id, value, match):
    env = gym.make(env_id, wheel_model="ideal", reference=_Bad(value))
    with pytest.raises(ValueError, match=r"reference _Bad\.at\(\[0\]\).*" + match):
        env.reset(seed=0)


class _Warns(Circle):
    """The circle, with a floating-point warning (log 0) in every call, as NumPy code near a singularity gives."""

    def at(self, t):
        np.log(np.zeros(1))
        return super().at(t)


def test_a_user_references_floating_point_warnings_are_silenced_as_at_reset():
    """The observation's NumPy runs with its warnings off, at reset and at every step: a warning inside
    ``at`` neither floods the log nor, under ``np.errstate(all="raise")``, stops the episode."""
    env = gym.make(BASE_ID, wheel_model="ideal", reference=_Warns())
    with np.errstate(all="raise"):
        env.reset(seed=0)
        for _ in range(3):
            assert not env.step(np.zeros(3, dtype=np.float32))[2]


def test_evaluate_on_a_family_and_on_a_user_reference(tmp_path, monkeypatch):
    module = types.ModuleType("my_references")
    module.Circle = Circle
    monkeypatch.setitem(sys.modules, "my_references", module)
    for spec in ("waypoints", "my_references:Circle"):
        out = tmp_path / spec.replace(":", "_")
        rc = evaluate.main(["--env", BASE_ID, "--policies", "baseline", "--reference", spec, "--episodes", "2",
                            "--workers", "1", "--no-plots", "--out", str(out),
                            "--env-kwargs", '{"wheel_model": "ideal", "episode_duration": 4.0}'])
        assert rc == 0
        data = __import__("json").loads((out / "results.json").read_text())
        assert data["reference"] == spec
        for r in data["episodes"]:
            assert set(r["phase_rms_position_error"]) == {"start", "tracking"} and r["rms_position_error"] < 2e-3
    rc = evaluate.main(["--env", BASE_ID, "--reference", "nowhere:Nothing", "--episodes", "1", "--out",
                        str(tmp_path / "x")])
    assert rc == 2


@pytest.mark.parametrize(("env_id", "name", "families"), [
    (BASE_ID, "mixed", {"Lissajous", "Waypoints", "PoseSetpoints"}), (BASE_ID, "smooth", {"Lissajous", "Waypoints"}),
    (WB_ID, "paper_mixed", {"WholeBodyPaper", "WholeBodySetpoints", "Paths"})])
def test_mixtures_draw_each_of_their_families(env_id, name, families):
    env = gym.make(env_id, wheel_model="ideal", reference=name)
    drawn = []
    for seed in range(40):
        env.reset(seed=seed)
        drawn.append(type(env.unwrapped.reference_rows.rows[0].current).__name__)
    assert set(drawn) == families
    if name == "paper_mixed":  # the paper's in half the episodes
        assert 12 <= drawn.count("WholeBodyPaper") <= 28


def test_the_whole_body_paper_reference_as_an_object_is_the_envs_own():
    """WholeBodyPaper (what paper_mixed draws) gives the env's own paper reference, through its stage switch."""
    from omni_gym.control import make_baseline
    from omni_gym.references import WholeBodyPaper

    envs = [gym.make(WB_ID, wheel_model="ideal", reference=r) for r in ("paper", WholeBodyPaper())]
    obs = [e.reset(seed=5)[0] for e in envs]
    policy = make_baseline(envs[0])
    for _ in range(1600):  # past the 15 s switch to the lemniscate
        np.testing.assert_array_equal(obs[0], obs[1])
        obs = [e.step(policy(o))[0] for e, o in zip(envs, obs, strict=True)]
    assert envs[1].unwrapped.reference_rows is not None


def test_vehicle_base_frame_errors():
    """``include_base_frame_errors``: the pose and velocity errors turned by −ψ (what a heading-invariant
    residual needs once the reference turns); the baseline ignores the extra entries."""
    env = gym.make(BASE_ID, wheel_model="ideal", include_base_frame_errors=True, reference="waypoints")
    assert env.observation_space.shape == (34,)
    obs, _ = env.reset(seed=0)
    policy = omni_gym.make_baseline(env)
    for _ in range(400):
        obs, _, _, _, info = env.step(policy(obs))
    c, s = np.cos(obs[2]), np.sin(obs[2])
    for world, base in ((obs[22:25], obs[28:31]), (obs[25:28], obs[31:34])):
        np.testing.assert_allclose([c * base[0] - s * base[1], s * base[0] + c * base[1], base[2]], world, atol=1e-12)
    assert abs(obs[2]) > 0.1 and info["position_error"] < 2e-3  # the heading turned; still tracking
    with pytest.raises(TypeError, match="include_base_frame_errors must be True or False"):
        gym.make(BASE_ID, include_base_frame_errors="yes")


def _held(q: np.ndarray, payload: float, torques: np.ndarray, seconds: float = 0.5) -> float:
    """How far (rad, the largest arm joint) the nominal arm drifts from ``q`` in ``seconds`` with ``payload``
    kg at the tool, the arm's joints driven by ``torques`` (the base's by what holds it) from rest."""
    import mujoco

    from omni_gym.control.nominal import NominalModel

    model = NominalModel().model
    model.body_mass[model.body("payload_ee").id] = payload
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    base = data.qfrc_bias[:3].copy()  # the base held in place: this test is about the arm
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_forward(model, data)
        data.qfrc_applied[:3] = base
        data.qfrc_applied[3:] = torques
        mujoco.mj_step(model, data)
    return float(np.abs(data.qpos[3:] - q[3:]).max())


def test_holdable_poses_are_held_by_the_torques_the_arm_has():
    """``payload=``: the holding torques are physics. Applied to the simulated arm (the nominal model with
    1 kg at the tool), they keep it where it is; a pose drawn without the check whose joint 4 would need
    more than its 2 N·m sinks when joint 4 gives only its limit."""
    from omni_gym.references import ReachablePoses
    from omni_gym.robot.params import DEFAULT_PARAMS

    limits = np.array([j.torque_limit for j in DEFAULT_PARAMS.arm.joints])
    loaded = ReachablePoses(2.0, 0.15, 0.2, payload=1.0)
    free = ReachablePoses(2.0, 0.15, 0.2)
    rng = np.random.default_rng(3)
    q_ok = q_bad = None
    for q in free.configurations(rng, 200):  # one configuration of each kind
        tau = loaded.holding_torques(q, 1.0)
        if np.all(np.abs(tau) <= 0.8 * limits):
            q_ok = q_ok if q_ok is not None else q
        elif abs(tau[3]) > 1.3 * limits[3]:
            q_bad = q_bad if q_bad is not None else q
    assert np.all([np.all(np.abs(loaded.holding_torques(q, 1.0)) <= 0.8 * limits)
                   for q in loaded.configurations(rng, 20)])
    assert _held(q_ok, 1.0, loaded.holding_torques(q_ok, 1.0)) < 1e-3
    assert _held(q_ok, 1.0, np.zeros(5)) > 0.05  # the torques do the holding, not the joints' damping
    tau = loaded.holding_torques(q_bad, 1.0)
    assert _held(q_bad, 1.0, tau) < 1e-3
    assert _held(q_bad, 1.0, np.clip(tau, -limits, limits)) > 0.05


def test_the_payload_option_keeps_the_default_draws_and_refuses_bad_values():
    for cls in (WholeBodySetpoints, Paths):
        a, b = cls(), cls(payload=None)
        a.reset(np.random.default_rng(5))
        b.reset(np.random.default_rng(5))
        assert np.array_equal(a.pos, b.pos) and np.array_equal(a.quat, b.quat)
        c = cls(payload=1.0)
        c.reset(np.random.default_rng(5))
        assert not np.array_equal(a.pos, c.pos)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="payload must be a mass"):
            WholeBodySetpoints(payload=bad)
    with pytest.raises(ValueError, match="holds 1000.0 kg within 0.8 of every arm joint's torque limit"):
        Paths(payload=1000.0)  # more than any pose allows: an error, not an endless draw
