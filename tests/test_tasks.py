"""The paper's references and errors (omni_gym.tasks), and why §5's tracking stage cannot be exact."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from omni_gym.control.nominal import NominalModel
from omni_gym.robot.params import DEFAULT_PARAMS as P
from omni_gym.tasks import BaseTrackingTask, WholeBodyTask, pose_errors, quat_errors, to_heading_frame


def _fd(f, t, h=1e-5):
    return (np.asarray(f(t + h)) - np.asarray(f(t - h))) / (2 * h)


def _base(t, stage: int) -> np.ndarray:
    """The vehicle reference (9,) at times t (N,) held in one stage (the origin far away: no switch)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return BaseTrackingTask().references(t, np.full(t.shape, stage), np.full((t.size, 2), np.inf))


@pytest.mark.parametrize("stage", [1, 2, 3])
def test_base_reference_derivatives(stage):
    """ẋ_d and ẍ_d are the time derivatives of x_d in every stage (§6)."""
    t = np.array([0.3, 4.0, 17.2, 30.5])
    ref = _base(t, stage)
    np.testing.assert_allclose(ref[:, 3:6], _fd(lambda s: _base(s, stage)[:, :3], t), atol=1e-8)
    np.testing.assert_allclose(ref[:, 6:9], _fd(lambda s: _base(s, stage)[:, 3:6], t), atol=1e-8)


def test_base_reference_is_the_papers():
    t = 1.7
    np.testing.assert_allclose(_base(t, 1)[0, :3], [2 * math.sin(t / 2), math.sin(t), 0])
    np.testing.assert_allclose(_base(t, 3)[0, :3], [math.cos(t), math.sin(t), 0])
    np.testing.assert_array_equal(_base(t, 2)[0], np.zeros(9))


def test_base_stages_switch_on_time_then_on_position():
    """Each robot switches on its own: 1 → 2 at tracking_end, 2 → 3 within origin_tolerance, 3 stays."""
    task = BaseTrackingTask(tracking_end=25.0, origin_tolerance=0.005)
    t = np.array([24.9, 25.0, 26.0, 26.1, 26.2, 0.0])
    position = np.array([[1.0, 1.0], [1.0, 1.0], [0.01, 0.0], [0.004, 0.0], [5.0, 5.0], [0.0, 0.0]])
    stage = np.array([1, 1, 2, 2, 3, 1])
    ref = task.references(t, stage, position)
    np.testing.assert_array_equal(stage, [1, 2, 2, 3, 3, 1])  # 1 cm away: not yet; the circle stays
    np.testing.assert_allclose(ref[3, :3], [math.cos(26.1), math.sin(26.1), 0.0])  # the circle at once
    assert task.references(np.zeros(0), np.zeros(0, dtype=int), np.zeros((0, 2))).shape == (0, 9)
    with pytest.raises(ValueError):
        BaseTrackingTask(origin_tolerance=0.0)


@pytest.mark.parametrize("stages", [[1] * 4, [2] * 4, [3] * 4, [1, 2, 3, 1]])
def test_base_references_of_a_batch_are_each_robots_own(stages):
    """A batch in one stage (the fast path) and a mixed one: row i is robot i's reference alone."""
    task = BaseTrackingTask(tracking_end=100.0)
    t = np.array([0.3, 0.9, 4.2, 7.7])
    got = task.references(t, np.array(stages), np.full((4, 2), 5.0))
    for i in range(4):
        np.testing.assert_array_equal(got[i], _base(t[i], stages[i])[0])


def test_whole_body_reference_is_the_papers():
    task = WholeBodyTask()
    t = np.array([3.0, 15.0, 15.5, 20.0])
    pos, quat, vel, acc, stage = task.references(t)
    np.testing.assert_array_equal(stage, [1, 1, 2, 2])
    np.testing.assert_allclose(pos[:2], [[5, 3, 0.4]] * 2)
    np.testing.assert_allclose(quat[0], np.array([0.7065, 0, 0.7065, 0]) / math.hypot(0.7065, 0.7065))
    np.testing.assert_array_equal(vel[:2], 0.0)
    np.testing.assert_allclose(pos[3], [4 + 2 * math.sin(20 / 2), 4 + math.sin(20), 0.4])
    np.testing.assert_allclose(quat[3], [1, 0, 0, 0])
    late = t[2:]
    np.testing.assert_allclose(vel[2:, :3], _fd(lambda s: task.references(s)[0], late), atol=1e-8)
    np.testing.assert_allclose(acc[2:, :3], _fd(lambda s: task.references(s)[2][:, :3], late), atol=1e-8)
    pos[0, 0] = 99.0  # the returned arrays are the caller's own
    assert task.references(t)[0][0, 0] != 99.0
    with pytest.raises(ValueError):
        WholeBodyTask(setpoint_quat=(0, 0, 0, 0))


def test_quat_errors_are_rotation_vectors():
    """log(q ⊗ q_d⁻¹) of random pairs: q built as a known rotation (MuJoCo's mju_axisAngle2Quat,
    mju_mulQuat) of q_d; the sign of q irrelevant."""
    rng = np.random.default_rng(0)
    n = 20
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0, math.pi * 0.99, n)
    q_d = rng.normal(size=(n, 4))
    q_d /= np.linalg.norm(q_d, axis=1, keepdims=True)
    q = np.empty((n, 4))
    for i in range(n):
        dq = np.empty(4)
        mujoco.mju_axisAngle2Quat(dq, axis[i], angle[i])
        mujoco.mju_mulQuat(q[i], dq, q_d[i])
    np.testing.assert_allclose(quat_errors(q, q_d), angle[:, None] * axis, atol=1e-9)
    np.testing.assert_allclose(quat_errors(-q, q_d), angle[:, None] * axis, atol=1e-9)
    assert np.abs(quat_errors(q_d, q_d)).max() < 1e-12
    assert np.abs(quat_errors(q_d, -q_d)).max() < 1e-12  # the same rotation, the other sign


def test_pose_errors_wrap_the_yaw():
    e = pose_errors(np.array([[1.0, 2.0, 3 * math.pi / 2], [0.0, 0.0, -0.1]]), np.zeros((2, 3)))
    np.testing.assert_allclose(e, [[1.0, 2.0, -math.pi / 2], [0.0, 0.0, -0.1]])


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
            assert np.linalg.norm(quat_errors(quat[None], np.array([[1.0, 0, 0, 0]]))) < 1e-9  # tool up
            best = min(best, pos[2])
    assert 0.425 < best < 0.44
    # without the q4 limit the height is reachable
    pos, _ = model.ee_pose(np.array([0, 0, 0, 0, math.pi / 2, 0.5, -math.pi / 2 - 0.5, 0.0]))
    assert pos[2] < 0.4


def test_to_heading_frame_is_the_inverse_yaw_rotation():
    rng = np.random.default_rng(2)
    v, yaw = rng.normal(size=(5, 4, 3)), rng.uniform(-4.0, 4.0, size=(5, 1))
    out = to_heading_frame(v, yaw)
    for i in range(5):
        c, s = np.cos(yaw[i, 0]), np.sin(yaw[i, 0])
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # R_z(yaw)
        np.testing.assert_allclose(out[i], v[i] @ R, atol=1e-12)  # rows: R_z(yaw)ᵀ v
    np.testing.assert_allclose(to_heading_frame(np.array([1.0, 0.0, 0.5]), np.pi / 2), [0.0, -1.0, 0.5], atol=1e-15)
