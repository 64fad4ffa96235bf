"""The paper's references and errors (omni_gym.tasks), and why §5's tracking stage cannot be exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_gym.control.nominal import NominalModel
from omni_gym.robot.params import DEFAULT_PARAMS as P
from omni_gym.tasks import BaseTrackingTask, WholeBodyTask, quat_error, quat_mul, to_heading_frame, wrap_angle


def _fd(f, t, h=1e-5):
    return (np.asarray(f(t + h)) - np.asarray(f(t - h))) / (2 * h)


@pytest.mark.parametrize("stage", [1, 2, 3])
def test_base_reference_derivatives(stage):
    """ẋ_d and ẍ_d are the time derivatives of x_d in every stage (§6)."""
    for t in (0.3, 4.0, 17.2, 30.5):
        ref = BaseTrackingTask.reference_at(t, stage)
        np.testing.assert_allclose(ref.velocity, _fd(lambda s: BaseTrackingTask.reference_at(s, stage).position, t),
                                   atol=1e-8)
        np.testing.assert_allclose(ref.acceleration,
                                   _fd(lambda s: BaseTrackingTask.reference_at(s, stage).velocity, t), atol=1e-8)


def test_base_reference_is_the_papers():
    t = 1.7
    np.testing.assert_allclose(BaseTrackingTask.reference_at(t, 1).position, [2 * math.sin(t / 2), math.sin(t), 0])
    np.testing.assert_allclose(BaseTrackingTask.reference_at(t, 3).position, [math.cos(t), math.sin(t), 0])
    assert BaseTrackingTask.reference_at(t, 2).position == (0.0, 0.0, 0.0)


def test_base_stages_switch_on_time_then_on_position():
    task = BaseTrackingTask(tracking_end=25.0, origin_tolerance=0.005)
    assert task.reference(24.9, (1.0, 1.0)).stage == 1
    assert task.reference(25.0, (1.0, 1.0)).stage == 2
    assert task.reference(26.0, (0.01, 0.0)).stage == 2  # 1 cm away: not yet
    assert task.reference(26.1, (0.004, 0.0)).stage == 3
    assert task.reference(26.2, (5.0, 5.0)).stage == 3  # stays in the circle stage
    task.reset()
    assert task.reference(0.0).stage == 1
    with pytest.raises(ValueError):
        BaseTrackingTask(origin_tolerance=0.0)


def test_whole_body_reference_is_the_papers():
    task = WholeBodyTask()
    r = task.reference(3.0)
    assert r.stage == 1
    np.testing.assert_allclose(r.position, [5, 3, 0.4])
    np.testing.assert_allclose(r.quat, np.array([0.7065, 0, 0.7065, 0]) / math.hypot(0.7065, 0.7065))
    t = 20.0
    r = task.reference(t)
    assert r.stage == 2
    np.testing.assert_allclose(r.position, [4 + 2 * math.sin(t / 2), 4 + math.sin(t), 0.4])
    np.testing.assert_allclose(r.velocity[:3], _fd(lambda s: task.reference(s).position, t), atol=1e-8)
    np.testing.assert_allclose(r.acceleration[:3], _fd(lambda s: task.reference(s).velocity[:3], t), atol=1e-8)
    with pytest.raises(ValueError):
        WholeBodyTask(setpoint_quat=(0, 0, 0, 0))


def test_quat_error_is_a_rotation_vector():
    rng = np.random.default_rng(0)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0, math.pi * 0.99)
        q_d = rng.normal(size=4)
        q_d /= np.linalg.norm(q_d)
        dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
        q = quat_mul(dq, q_d)
        np.testing.assert_allclose(quat_error(q, q_d), angle * axis, atol=1e-9)
        np.testing.assert_allclose(quat_error(-q, q_d), angle * axis, atol=1e-9)  # sign of q irrelevant
    assert np.allclose(quat_error(q_d, q_d), 0.0)


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-0.1) == pytest.approx(-0.1)


def test_tracking_stage_of_section5_is_infeasible_within_the_joint_limits():
    """Why the paper's tracking stage keeps a constant offset (§5), and so does the baseline here.

    θ_d = [1, 0, 0, 0] asks for the tool pointing straight up, which needs q2 + q3 + q4 = 0 with
    the pitch joints 2–4, while p_z = 0.4 m asks for the tip below the candle height. Scanning q2, q3
    (q4 = −q2 − q3) over the joint ranges: the lowest reachable tip with the tool up is 0.434 m, with
    q2 at its +90° stop and q4 at its −102.5° stop. z = 0.4 m would need |q4| ≈ 116° or more: the
    reference is infeasible by ~3.4 cm, whatever the controller.
    """
    model = NominalModel(P)
    ranges = P.arm.ranges
    best = math.inf
    for q2 in np.linspace(*ranges[1], 80):
        for q3 in np.linspace(*ranges[2], 120):
            q4 = -(q2 + q3)
            if not ranges[3, 0] <= q4 <= ranges[3, 1]:
                continue
            pos, quat = model.ee_pose(np.array([0, 0, 0, 0, q2, q3, q4, 0.0]))
            assert np.linalg.norm(quat_error(quat, np.array([1.0, 0, 0, 0]))) < 1e-9  # tool up
            best = min(best, pos[2])
    assert 0.425 < best < 0.44
    # without the q4 limit the height is reachable
    pos, _ = model.ee_pose(np.array([0, 0, 0, 0, math.pi / 2, 0.5, -math.pi / 2 - 0.5, 0.0]))
    assert pos[2] < 0.4


# ------------------------------------------------------------ batched versions (the vector envs use them)
def _base_scalar(task: BaseTrackingTask, t: float, stage: int, position) -> tuple[np.ndarray, int]:
    task.stage = stage
    ref = task.reference(t, position)
    return np.array([*ref.position, *ref.velocity, *ref.acceleration]), task.stage


@pytest.mark.parametrize("tracking_end", [1.0, 100.0])
@pytest.mark.parametrize("stages", [[1] * 6, [2] * 6, [3] * 6, [1, 2, 3, 1, 2, 3], [2, 2, 2, 2, 2, 3]])
def test_batched_base_references_match_the_scalar_ones(stages, tracking_end):
    """Every stage, every robot in one stage (the fast path) and mixed batches; switches included."""
    task = BaseTrackingTask(tracking_end=tracking_end, origin_tolerance=0.1)
    t = np.array([0.3, 0.9, 1.0, 4.2, 7.7, 12.5])
    position = np.array([[0.5, 0.2], [0.01, 0.02], [0.0, 0.3], [0.05, -0.05], [1.0, 1.0], [0.0, 0.0]])
    stage = np.array(stages)
    got = task.references(t, stage, position)
    for i in range(t.size):
        want, want_stage = _base_scalar(BaseTrackingTask(tracking_end, 0.1), float(t[i]), stages[i], position[i])
        np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-12, err_msg=f"robot {i}")
        assert stage[i] == want_stage, f"robot {i}"
    empty = np.zeros(0, dtype=int)
    assert task.references(np.zeros(0), empty, np.zeros((0, 2))).shape == (0, 9)


@pytest.mark.parametrize("times", [[0.0, 3.0, 15.0], [15.01, 20.0, 31.4], [1.0, 15.0, 15.5, 29.0]])
def test_batched_whole_body_references_match_the_scalar_ones(times):
    """All regulating, all tracking (the fast paths) and a batch across the switch at 15 s."""
    task = WholeBodyTask()
    t = np.array(times)
    pos, quat, vel, acc, stage = task.references(t)
    assert stage.dtype == np.array([1]).dtype
    for i, ti in enumerate(times):
        ref = task.reference(ti)
        for name, got, want in (("position", pos[i], ref.position), ("quat", quat[i], ref.quat),
                                ("velocity", vel[i], ref.velocity), ("acceleration", acc[i], ref.acceleration)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"{name} at t = {ti}")
        assert stage[i] == ref.stage
    pos[0, 0] = 99.0  # the returned arrays are the caller's own
    assert task.references(t)[0][0, 0] != 99.0


def test_batched_quat_errors_match_the_scalar_ones():
    from omni_gym.tasks import quat_errors

    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q_d = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q_d /= np.linalg.norm(q_d, axis=1, keepdims=True)
    q_d[0] = q[0]  # zero error
    q_d[1] = -q[1]  # the same rotation, the other sign
    got = quat_errors(q, q_d)
    for i in range(q.shape[0]):
        np.testing.assert_allclose(got[i], quat_error(q[i], q_d[i]), rtol=0, atol=1e-12, err_msg=f"pair {i}")
    assert np.abs(got[:2]).max() < 1e-12


def test_to_heading_frame_is_the_inverse_yaw_rotation():
    rng = np.random.default_rng(2)
    v, yaw = rng.normal(size=(5, 4, 3)), rng.uniform(-4.0, 4.0, size=(5, 1))
    out = to_heading_frame(v, yaw)
    for i in range(5):
        c, s = np.cos(yaw[i, 0]), np.sin(yaw[i, 0])
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # R_z(yaw)
        np.testing.assert_allclose(out[i], v[i] @ R, atol=1e-12)  # rows: R_z(yaw)ᵀ v
    np.testing.assert_allclose(to_heading_frame(np.array([1.0, 0.0, 0.5]), np.pi / 2), [0.0, -1.0, 0.5], atol=1e-15)
