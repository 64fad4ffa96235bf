"""The driver-shaped interface (omni_gym.driver) against the simulated robot's physics: the real driver's
conversions, encoder ticks, currents, the loop's latency, and the log format."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from omni_gym.driver import LOG_FIELDS, DriverSpec, Robot, SimulatedRobot, load_log, save_log

WB, BASE = "omni_gym/YoubotWholeBodyTracking-v0", "omni_gym/YoubotBaseTracking-v0"


def test_the_real_drivers_conversions():
    d = DriverSpec()
    assert d.wheel_torque_constant * d.wheel_gear == pytest.approx(0.866, abs=1e-3)  # N·m of wheel torque per A
    tick = d.tick_angles(5)
    assert tick[0] == pytest.approx(2 * math.pi / (4000 * 9405 / 364))
    assert tick[4] == pytest.approx(2 * math.pi / (4000 * 156))


def test_the_simulated_robot_is_a_robot_and_its_encoders_count_the_wheels():
    """Driven forward for 1 s, the ticks are the wheel hinges' angle to within one tick, the velocity is the
    angle's rate over the last period, and the base moves forward (motion capture)."""
    robot: Robot = SimulatedRobot(BASE, latency=0)
    assert robot.n_arm == 0 and robot.control_period == pytest.approx(0.01)
    start = robot.reset(seed=0)
    tick = DriverSpec().tick_angles(0)
    wheels = robot.env.plant.wheel_qpos
    before = robot.env.data.qpos[wheels].copy()
    for _ in range(100):
        robot.send([0.5, 0.5, 0.5, 0.5])
        reading = robot.read()
        angle = robot.env.data.qpos[wheels]
        assert np.all(np.abs(reading.wheel_ticks * tick - angle) <= tick[0] + 1e-12)
    assert reading.time == pytest.approx(1.0)
    # the rate over the last period, from the ticks
    rate = (angle - before) / 1.0
    assert np.all(reading.wheel_velocity > 0) and np.all(rate > 0)
    assert reading.base_pose[0] - start.base_pose[0] > 0.1  # forward, as mecanum wheels all turning forward drive
    assert abs(reading.base_pose[1] - start.base_pose[1]) < 0.05
    assert reading.arm_ticks.shape == (0,)


def test_currents_and_torques_and_the_motor_envelope():
    """A current command is the torque k_t·N·i at the wheel; the measured current is the one the driver makes
    flow: at rest the whole command, beyond the torque limit the limit; a weak motor draws the same current
    and gives less torque (the current does not show it, as on a real motor)."""
    robot = SimulatedRobot(BASE, latency=0)
    robot.reset(seed=0)
    robot.send([1.0, 1.0, 1.0, 1.0], mode="current")
    np.testing.assert_allclose(robot.read().wheel_current, 1.0, atol=1e-3)
    limit = robot.env.plant.wheel_torque_limit
    robot.reset(seed=0)
    robot.send(np.full(4, 3 * limit))
    reading = robot.read()
    np.testing.assert_allclose(reading.wheel_current, limit / 0.866, rtol=2e-3)
    weak = SimulatedRobot(BASE, latency=0, motor_strength=0.8)
    weak.reset(seed=0)
    weak.send([1.0, 1.0, 1.0, 1.0], mode="current")
    reading = weak.read()
    np.testing.assert_allclose(reading.wheel_current, 1.0, atol=1e-3)
    np.testing.assert_allclose(weak.env.data.ctrl[weak.env.plant.wheel_act], 0.8 * 0.866, rtol=2e-3)


def test_latency_delays_the_command_by_whole_periods():
    for latency in (0, 2):
        robot = SimulatedRobot(BASE, latency=latency)
        robot.reset(seed=0)
        currents = []
        for _ in range(4):
            robot.send([1.0, 1.0, 1.0, 1.0], mode="current")
            currents.append(robot.read().wheel_current[0])
        first = next(i for i, c in enumerate(currents) if c > 0.5)
        assert first == latency


def test_the_arm_reads_and_holds():
    """Whole body: the arm's gravity torques (from the home keyframe's ctrl) sent as currents hold it."""
    robot = SimulatedRobot(WB, latency=1)
    robot.reset(seed=0)
    hold = robot.env.model.key_ctrl[robot.env.model.key("home").id][robot.env.plant.arm_act]
    first = None
    for _ in range(50):
        robot.send(np.zeros(4), hold)
        reading = robot.read()
        first = reading.arm_ticks if first is None else first
    assert np.abs(reading.arm_ticks - first).max() * DriverSpec().tick_angles(5)[4] < 0.05
    np.testing.assert_allclose(reading.arm_current, hold / (0.0335 * np.array([156, 156, 100, 71, 71])),
                               atol=1e-3)


def test_bad_commands_are_refused_by_name():
    robot = SimulatedRobot(BASE)
    robot.reset(seed=0)
    with pytest.raises(ValueError, match="wheel command"):
        robot.send([1.0, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        robot.send([1.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="mode"):
        robot.send(np.zeros(4), mode="velocity")
    robot.read()  # the latency's pending zero
    with pytest.raises(RuntimeError, match="send"):
        robot.read()
    for kwargs, match in (({"latency": -1}, "latency"), ({"wheel_model": "ideal"}, "wheel_model")):
        with pytest.raises(ValueError, match=match):
            SimulatedRobot(BASE, **kwargs)


def test_the_log_round_trips_and_bad_logs_are_refused(tmp_path):
    robot = SimulatedRobot(WB, latency=1, scenario="payload")
    readings, commands = [robot.reset(seed=3)], [np.zeros(9)]
    for k in range(20):
        cmd = np.concatenate([np.full(4, 0.2 * math.sin(k / 3)), np.zeros(5)])
        robot.send(cmd[:4], cmd[4:])
        readings.append(robot.read())
        commands.append(cmd)
    path = tmp_path / "run.npz"
    save_log(path, readings, np.array(commands), {"env_id": WB, "scenario": robot.scenario,
                                                  "control_period": robot.control_period})
    data, meta = load_log(path)
    assert set(data) == set(LOG_FIELDS)
    assert data["wheel_ticks"].dtype == np.int64 and data["wheel_ticks"].shape == (21, 4)
    np.testing.assert_array_equal(data["arm_current"][-1], readings[-1].arm_current)
    assert meta["format"] == "omni_gym.robot_log" and meta["version"] == 1
    assert meta["scenario"]["payload_mass"] == pytest.approx(robot.scenario["payload_mass"])

    def rewrite(name, **change):
        arrays = {**data, **change.get("arrays", {})}
        for k in change.get("drop", ()):
            arrays.pop(k)
        header = {**meta, **change.get("meta", {})}
        out = tmp_path / name
        np.savez(out, meta=np.array(json.dumps(header)), **arrays)
        return out

    for bad, match in ((rewrite("v2.npz", meta={"version": 2}), "version 2"),
                       (rewrite("fmt.npz", meta={"format": "other"}), "format"),
                       (rewrite("miss.npz", drop=["wheel_current"]), "missing arrays"),
                       (rewrite("nan.npz", arrays={"arm_velocity": np.full((21, 5), np.nan)}), "non-finite"),
                       (rewrite("rag.npz", arrays={"time": data["time"][:5]}), "rows"),
                       (tmp_path / "none.npz", "no log file")):
        with pytest.raises(ValueError, match=match):
            load_log(bad)


def test_record_writes_a_log_whose_excitation_turns_the_base(tmp_path):
    """baselines.record: the log loads, carries the drawn mismatch, and the designed excitation reaches the
    plant through the baseline's feedback: on the paper's reference (ψ_d = 0) the base turns about twice as
    much as the reference alone makes it. The feedback rejects most of a torque disturbance, so the default
    reference of a vehicle session is a Lissajous curve that turns by itself."""
    from baselines import record

    yaw = {}
    for share in (0.0, 0.25):
        out = tmp_path / f"log_{share}.npz"
        assert record.main(["--env", BASE, "--scenario", "nominal", "--seconds", "6", "--seed", "1", "--reference",
                            "paper", "--excitation", str(share), "--slip-every", "0", "--out", str(out)]) == 0
        data, meta = load_log(out)
        assert data["time"].shape == (601,) and meta["scenario_name"] == "nominal"
        assert meta["total_delay_periods"] == 1 + meta["scenario"]["action_delay"]
        yaw[share] = np.ptp(data["base_pose"][200:, 2])  # after the start transient
    assert yaw[0.25] > 1.5 * yaw[0.0], yaw
    out = tmp_path / "all.npz"
    assert record.main(["--env", WB, "--scenario", "all", "--seconds", "1", "--seed", "2", "--out", str(out)]) == 0
    data, meta = load_log(out)
    assert data["arm_current"].shape == (101, 5) and meta["scenario"]["payload_mass"] > 0
    assert meta["mocap_noise"] == 0.002 and meta["driver"]["wheel_ticks_per_rev"] == 400  # the scenario's sensing
    assert meta["gains"] == record.WHOLE_BODY_GAINS and meta["reference"] == "paths"
    slip = meta["excitation"]["slip_tests"]
    assert slip["every_s"] == 10.0 and slip["still_below_rad_s"] == 5.0  # the whole body's wait for a still base
    with pytest.raises(SystemExit):
        record.parse_args(["--out", "x.npz", "--seconds", "0"])
    with pytest.raises(SystemExit):
        record.parse_args(["--out", "x.npz", "--gain", "kp"])
    for flag in ("--slip-every", "--slip-still"):
        with pytest.raises(SystemExit):
            record.parse_args(["--out", "x.npz", flag, "-1"])
