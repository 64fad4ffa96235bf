"""The identification (omni_gym.identify, baselines.identify): the re-simulation machinery, the delay from
the currents, the rigid model against the simulated robot, and fits of injected parameters."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from omni_gym.control import make_baseline
from omni_gym.driver import SimulatedRobot, load_log
from omni_gym.identify import (
    NULL_SPACE,
    InverseDynamics,
    LogSignals,
    SlipTest,
    combinations,
    estimate_delay,
    floor_from_slip,
    identify,
    parameter_space,
    refinement_starts,
    slip_tests,
)

BASE, WB = "omni_gym/YoubotBaseTracking-v0", "omni_gym/YoubotWholeBodyTracking-v0"


def _record(tmp_path, name, scenario_yaml, seconds=20.0, seed=0, env=BASE, extra=()):
    from baselines import record

    sc = tmp_path / f"{name}.yaml"
    sc.write_text(scenario_yaml)
    out = tmp_path / f"{name}.npz"
    assert record.main(["--env", env, "--scenario", str(sc), "--seconds", str(seconds), "--seed", str(seed),
                        "--excitation", "0.1", "--out", str(out), *extra]) == 0
    data, meta = load_log(out)
    return LogSignals.from_log(data, meta), meta, out


def _recorded_velocities(monkeypatch) -> list[np.ndarray]:
    """The simulation's qvel after each ``SimulatedRobot.read`` of the test (reading k is the (k − 1)-th)."""
    states = []
    read = SimulatedRobot.read

    def recording_read(self):
        reading = read(self)
        states.append(self.env.data.qvel.copy())
        return reading

    monkeypatch.setattr(SimulatedRobot, "read", recording_read)
    return states


def test_a_stretch_of_a_run_replays_exactly_from_its_state():
    """set_state and set_scenario: a vector-env row put at a recorded state with the recorded mismatch and
    driven by the recorded torques retraces the run to rounding (1e-12 m after 0.4 s), on the rollers plant."""
    robot = SimulatedRobot(BASE, latency=0, reference="lissajous", payload_mass=8.0, payload_offset=(0.1, 0.05, 0.0),
                           wheel_friction=0.05)
    baseline = make_baseline(robot.env, kp=50.0, kd=30.0)
    robot.reset(seed=3)
    limits = robot.env.action_scale
    torques, poses = [], []
    for k in range(60):
        if k == 20:
            state = robot.env.data.qpos.copy(), robot.env.data.qvel.copy()
        tau = baseline(robot.observation) * limits
        robot.send(tau)
        poses.append(robot.read().base_pose)
        torques.append(tau)
    venv = gym.make_vec(BASE, num_envs=2, vectorization_mode="vector_entry_point", action_mode="wheel_torque",
                        episode_duration=math.inf, payload_mass=[0.0, 20.0], payload_offset=(0.1, 0.0, 0.0),
                        wheel_friction=[0.0, 0.2])
    core = venv.unwrapped.core
    venv.reset(seed=0)
    core.set_scenario(np.arange(2), [{"payload_mass": 8.0, "payload_offset": (0.1, 0.05, 0.0), "wheel_friction": 0.05},
                                     {"payload_mass": 0.0}])
    assert core.scenarios[1]["payload_mass"] == 0.0 and core.scenarios[0]["wheel_friction"] == 0.05
    core.set_state(np.arange(2), np.stack([state[0]] * 2), np.stack([state[1]] * 2))
    for k in range(20, 60):
        _, _, _, _, info = core.step(np.tile(torques[k] / limits, (2, 1)))
    np.testing.assert_allclose(info["base_pose"][0], poses[-1], rtol=0, atol=1e-12)
    assert np.abs(info["base_pose"][1] - poses[-1]).max() > 1e-4  # without the payload it goes elsewhere
    with pytest.raises(ValueError, match="unknown scenario values"):
        core.set_scenario(np.arange(1), [{"payload": 1.0}])
    plain = gym.make_vec(BASE, num_envs=1, vectorization_mode="vector_entry_point").unwrapped.core
    with pytest.raises(ValueError, match="payload_mass can be set only"):
        plain.set_scenario(np.arange(1), [{"payload_mass": 1.0}])


def test_the_delay_comes_out_exactly_from_the_currents(tmp_path):
    """The loop's delay (latency + action_delay) is the lag at which the currents match the commands."""
    for latency, delay in ((0, 0), (1, 2), (2, 3)):
        log, meta, _ = _record(tmp_path, f"d{latency}{delay}", f"action_delay: {delay}\nencoder_counts: 400\n"
                               "obs_noise_std: 0.002\n", seconds=3.0, extra=("--latency", str(latency)))
        assert estimate_delay(log)[0] == latency + delay == meta["total_delay_periods"]


def test_the_whole_bodys_slip_tests_wait_for_a_still_base_and_measure_the_floor(tmp_path, capsys):
    """On the whole body a due slip test waits until every wheel has been slower than 5 rad/s for 0.2 s, and
    runs without the excitation; re-simulated with the robot's true values the tests give back the floor
    within 5 % (0.6: +2.4 %, measured; the three tests +1.6 %, +6.9 % and −1.3 %). The payload is in the
    gripper, where the whole body's fit puts it; a simulated log with it elsewhere is refused by name. (This
    test had it on the base plate, by default, and re-simulated it in the gripper: the runs parted from the
    first period; a scratch run of the same session on a floor of 0.8 read +15 %, +5 % and +22 %.)"""
    from baselines.identify import truth_of
    from baselines.record import SLIP_STILL, SLIP_TEST

    mu = 0.6
    log, meta, path = _record(tmp_path, "wb_floor", f"floor_friction: {mu}\npayload_mass: 0.5\npayload_location: ee\n"
                              "encoder_counts: 400\nobs_noise_std: 0.002\n", seconds=24.0, env=WB)
    assert meta["excitation"]["slip_tests"]["still_below_rad_s"] == SLIP_STILL[0]
    data, _ = load_log(path)
    tests = slip_tests(log)
    assert len(tests) >= 2, tests
    wait = int(round(SLIP_STILL[1] / log.period))
    null = log.command[:, :4] @ NULL_SPACE
    for k, (a, _) in enumerate(tests):
        assert a >= int(round((SLIP_TEST[2] + k * SLIP_TEST[0]) / log.period)), tests  # not before it was due
        # the ramp's first command, zero along the null space (slip_tests finds the first above 0.05 N·m, two
        # periods on), was chosen on the reading before it, after every wheel had been still for 0.2 s
        first = a - 1
        while abs(null[first]) > 1e-6:
            first -= 1
        assert a - 3 <= first < a and np.all(np.abs(data["wheel_velocity"][first - wait: first]) < SLIP_STILL[0]), a
    test = SlipTest(log, WB, estimate_delay(log)[0])
    floor = floor_from_slip([test], truth_of(meta, WB, 5))
    assert floor["slipped"] == len(tests) and abs(floor["value"] / mu - 1) < 0.05, floor
    on_base = tmp_path / "on_base.yaml"
    on_base.write_text("payload_mass: 0.5\n")
    with pytest.raises(ValueError, match="payload_location='base'.*puts it at 'ee'"):
        truth_of({**meta, "scenario_name": str(on_base)}, WB, 5)
    # the command line refuses such a log before it fits anything
    from baselines import identify as cli

    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    moved = tmp_path / "on_base.npz"
    np.savez(moved, **{**arrays, "meta": np.array(json.dumps({**meta, "scenario_name": str(on_base)}))})
    assert cli.main(["--env", WB, "--log", str(moved), "--out", str(tmp_path / "refused")]) == 2
    assert "payload_location='base'" in capsys.readouterr().err and not (tmp_path / "refused").exists()


def test_the_rigid_model_explains_the_simulated_robot(tmp_path):
    """Physics against physics: on a log of the rollers plant (a payload off-centre, gearbox friction), the
    generalized force the motion needed (mj_inverse on the rigid model with the true payload) and the force
    the motors gave (the true strengths and friction through J_b) agree: correlation 0.993, 0.988, 0.979
    in x, y, yaw and their ratio 1.000, 0.966, 0.945 (measured; the rollers deliver a little less than the
    ideal operator, most in yaw). The same with the nominal robot's values is far off."""
    log, meta, _ = _record(tmp_path, "rigid", "payload_mass: 10.0\npayload_offset: [0.1, 0.05, 0.0]\n"
                           "wheel_friction: 0.1\n", seconds=20.0, extra=("--slip-every", "0"))
    model = InverseDynamics(log, BASE, estimate_delay(log)[0])
    truth = {**model.start_values(), "payload_mass": 10.0, "payload_offset_x": 0.1, "payload_offset_y": 0.05,
             "wheel_friction": 0.1, "wheel_viscous_friction": 0.0, **{f"motor_strength_{w}": 1.0 for w in
                                                                    ("fl", "fr", "rl", "rr")}}
    need, got = model.needed(truth), model.applied(truth)
    for j, (corr, ratio) in enumerate(((0.97, 0.05), (0.97, 0.05), (0.97, 0.08))):
        assert np.corrcoef(need[:, j], got[:, j])[0, 1] > corr, j
        assert abs(np.dot(need[:, j], got[:, j]) / np.dot(got[:, j], got[:, j]) - 1) < ratio, j
    nominal = {**truth, "payload_mass": 0.0, "wheel_friction": 0.0}
    assert np.sum(model.residual(nominal) ** 2) > 3 * np.sum(model.residual(truth) ** 2)


def test_weak_motors_and_gearbox_friction_are_identified(tmp_path):
    """From 20 s of log (400 ticks, 2 mm motion capture, 2 periods of delay), the rigid-model fit alone
    recovers per-wheel motor strengths within 5 % (3.6 % measured, worst wheel) and the gearbox Coulomb
    friction within 10 %."""
    log, meta, _ = _record(tmp_path, "weak", "motor_strength: [0.8, 0.95]\nwheel_friction: 0.1\n"
                           "action_delay: 1\nencoder_counts: 400\nobs_noise_std: 0.002\n", seconds=20.0)
    fit, _, _ = identify([log], BASE, refine=False, fixed={"payload_mass": 0.0, "payload_offset_x": 0.0,
                                                          "payload_offset_y": 0.0})
    truth = meta["scenario"]
    assert fit.delay == [2]
    strengths = [fit.values[f"motor_strength_{w}"] for w in ("fl", "fr", "rl", "rr")]
    np.testing.assert_allclose(strengths, truth["motor_strength"], rtol=0.05)
    assert abs(fit.values["wheel_friction"] / 0.1 - 1) < 0.1
    assert fit.sensitivity["motor_strength_fl"] > 0.05


def test_identify_writes_a_scenario_the_envs_load(tmp_path):
    """baselines.identify: identified.yaml is a scenario file (gym.make(scenario=...) takes it), the report
    names truth and errors of a simulated log; bad input is refused by name."""
    from baselines import identify as cli
    from baselines.identify import IDENTIFIABLE

    _, _, path = _record(tmp_path, "cli", "payload_mass: 6.0\npayload_offset: [0.1, 0.05, 0.0]\naction_delay: 1\n",
                         seconds=8.0)
    out = tmp_path / "id"
    assert cli.main(["--env", BASE, "--log", str(path), "--out", str(out), "--no-refine", "--no-plots"]) == 0
    scenario = yaml.safe_load((out / "identified.yaml").read_text())
    assert scenario["action_delay"] == 1 and scenario["payload_location"] == "base"
    env = gym.make(BASE, scenario=str(out / "identified.yaml"))
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(info["scenario"]["motor_strength"], scenario["motor_strength"])  # one per motor
    assert len(scenario["motor_strength"]) == 4
    randomized = yaml.safe_load((out / "identified_randomized.yaml").read_text())
    low, high = randomized["payload_mass"]
    assert low == pytest.approx(0.9 * scenario["payload_mass"], rel=1e-3) and high == pytest.approx(
        1.1 * scenario["payload_mass"], rel=1e-3)
    assert randomized["motor_strength"][0] < min(scenario["motor_strength"]) < max(scenario["motor_strength"]) \
        < randomized["motor_strength"][1]
    assert randomized["encoder_counts"] == 400 and randomized["action_delay"] == 1  # sensing from --prior all
    gym.make(BASE, scenario=str(out / "identified_randomized.yaml")).reset(seed=0)
    report = (out / "report.md").read_text()
    assert "truth" in report and "payload_mass" in report
    payload = json.loads((out / "fit.json").read_text())["parameters"][0]
    assert payload["name"] == "payload_mass"  # its interval, and that over its value
    assert f"| {payload['interval']:.3g} ({100 * payload['interval'] / payload['value']:.1f} %) |" in report
    assert "What the logs pin down" in report
    pinned = json.loads((out / "fit.json").read_text())["pinned"]
    assert len(pinned) == len(parameter_space(BASE, "ideal", 0))  # one per fitted parameter (the rigid fit's)
    for c in pinned:
        assert np.linalg.norm(list(c["weights"].values())) == pytest.approx(1.0)
        assert math.isfinite(c["error"]) and c["identified"] == (c["sensitivity"] >= IDENTIFIABLE)
    refined = tmp_path / "refined"
    assert cli.main(["--env", BASE, "--log", str(path), "--out", str(refined), "--window", "0.3", "--max-windows",
                     "3", "--starts", "2", "--start-fits", "2"]) == 0
    assert (refined / "windows.png").stat().st_size > 0 and (refined / "forces.png").stat().st_size > 0
    assert "re-simulated windows" in (refined / "report.md").read_text()
    assert "started from 2 points" in (refined / "report.md").read_text()
    assert "start velocities were fitted to its signals" in (refined / "report.md").read_text()
    assert len(json.loads((refined / "fit.json").read_text())["refinement_minima"]) == 2
    start_fits = json.loads((refined / "fit.json").read_text())["start_fits"]
    assert len(start_fits) == 2 and all(f["after"] <= f["before"] for f in start_fits)  # each only ever lowers it
    slipping = json.loads((refined / "fit.json").read_text())["slipping_windows"]
    assert len(slipping) == 1 and slipping[0]["windows"] >= 1 and isinstance(slipping[0]["starts_s"], list)
    assert cli.main(["--env", WB, "--log", str(path), "--out", str(out)]) == 2  # recorded on the vehicle
    assert cli.main(["--env", BASE, "--log", str(tmp_path / "none.npz"), "--out", str(out)]) == 2
    with pytest.raises(SystemExit):
        cli.parse_args(["--env", BASE, "--log", "x", "--out", "y", "--fix", "payload_mass"])
    with pytest.raises(SystemExit):
        cli.parse_args(["--env", BASE, "--log", "x", "--out", "y", "--spread", "1.5"])
    with pytest.raises(SystemExit):
        cli.parse_args(["--env", BASE, "--log", "x", "--out", "y", "--starts", "0"])
    with pytest.raises(SystemExit):
        cli.parse_args(["--env", BASE, "--log", "x", "--out", "y", "--start-fits", "-1"])
    with pytest.raises(ValueError, match="starts must be at least 1"):
        identify([LogSignals.from_log(*load_log(path))], BASE, starts=0)
    with pytest.raises(ValueError, match="start_fits must be a whole number"):
        identify([LogSignals.from_log(*load_log(path))], BASE, start_fits=-1)


def test_the_refinement_starts_from_the_rigid_fit_the_prior_and_a_fixed_sobol_sequence():
    """refinement_starts: the rigid fit first, the search range's start values second, then quasi-random
    points inside the box, the same on every call; a fixed parameter keeps its value in all of them."""
    space = parameter_space(WB, "rollers", 5)
    rigid = {k: v[1] + 0.3 * (v[2] - v[1]) for k, v in space.items()}
    fixed = {"floor_friction": 0.7}
    starts = refinement_starts(space, fixed, rigid, 5)
    assert len(starts) == 5 and refinement_starts(space, fixed, rigid, 5) == starts
    assert starts[0] == {**rigid, **fixed} and starts[1] == {**{k: v[0] for k, v in space.items()}, **fixed}
    assert all(s["floor_friction"] == 0.7 for s in starts)
    for s in starts[2:]:
        assert all(space[k][1] <= s[k] <= space[k][2] for k in space)
    assert len({s["payload_mass"] for s in starts}) == 5
    assert refinement_starts(space, fixed, rigid, 1) == [{**rigid, **fixed}]


def test_randomization_takes_the_prior_where_the_log_cannot_tell():
    """scenario_of: a parameter whose residual does not rise (sensitivity below IDENTIFIABLE) takes the
    prior's range, the others ±spread around their fit; spread 0 is the identified point."""
    from baselines.identify import IDENTIFIABLE, scenario_of

    values = {"payload_mass": 10.0, "payload_offset_x": 0.1, "payload_offset_y": 0.0, "floor_friction": 1.3,
              "wheel_friction": 0.1, "wheel_viscous_friction": 0.002, "motor_strength_fl": 0.8,
              "motor_strength_fr": 0.9, "motor_strength_rl": 1.0, "motor_strength_rr": 0.85}
    sensitivity = {k: 1.0 for k in values} | {"floor_friction": IDENTIFIABLE / 2}
    prior = {"floor_friction": [0.5, 0.8], "encoder_counts": 400, "obs_noise_std": 0.002}
    sc = scenario_of(values, BASE, [2], 0.2, prior, sensitivity)
    assert sc["floor_friction"] == [0.5, 0.8] and sc["payload_mass"] == [8.0, 12.0]
    assert sc["motor_strength"] == [pytest.approx(0.64), pytest.approx(1.2)] and sc["action_delay"] == 2
    point = scenario_of(values, BASE, [2], 0.0, prior, sensitivity)
    assert point["floor_friction"] == 1.3 and point["motor_strength"] == [0.8, 0.9, 1.0, 0.85]


def test_close_loop_tunes_around_identified_and_true_and_compares_on_the_true_plant(tmp_path):
    """baselines.close_loop, a tiny run: the true plant's files hold the drawn truth, both fine-tunings
    start from the policy and run their steps on their own scenario, each keeps the best of the start and its
    checkpoints on its own model, the ratio is the gains' ratio from the evaluation's episodes, and a
    second run of the same command redoes nothing."""
    import json
    import zipfile

    from baselines import close_loop
    from omni_gym.config import load_yaml

    root = Path(__file__).resolve().parents[1]
    argv = ["--draws", "3", "--seconds", "6", "--steps", "4096", "--episodes", "1", "--select-episodes", "1",
            "--no-refine", "--learning-rate", "3e-5",
            "--policy", str(root / "omni_gym/pretrained/base_residual_ppo_errors"),
            "--config", str(root / "configs/base_residual_ppo_errors_all.yaml"), "--out", str(tmp_path / "cl")]
    assert close_loop.main(argv) == 0
    d = tmp_path / "cl" / "draw3"
    _, meta = load_log(d / "log.npz")
    truth = yaml.safe_load((d / "true.yaml").read_text())
    np.testing.assert_allclose(truth["motor_strength"], meta["scenario"]["motor_strength"], rtol=1e-4)
    assert truth["payload_mass"] == pytest.approx(meta["scenario"]["payload_mass"], rel=1e-4)
    for name, scenario in (("tuned_identified", d / "id" / "identified_randomized.yaml"),
                           ("tuned_true", d / "true_randomized.yaml")):
        info = json.loads((d / name / "train_info.json").read_text())
        assert 2_000_000 + 4096 <= info["env_steps"] < 2_000_000 + 2 * 4096
        cfg = load_yaml(d / f"{name}.yaml")  # the package's loader: 3e-05 is a number
        assert cfg["scenario"] == str(scenario.resolve()) and cfg["hyperparams"]["learning_rate"] == 3e-5
        with zipfile.ZipFile(next((d / name / "checkpoints").glob("rl_model_*_steps.zip"))) as z:
            assert json.loads(z.read("data"))["learning_rate"] == 3e-5  # the rate PPO trained at
    summary = json.loads((tmp_path / "cl" / "summary.json").read_text())
    episodes = json.loads((d / "eval" / "results.json").read_text())["episodes"]
    err = {e["policy"]: e["rms_position_error"] for e in episodes}
    assert set(err) == {"baseline", "start", "identified", "true"}
    gain_true = err["baseline"] - err["true"]
    if gain_true > 0:
        kept = (err["baseline"] - err["identified"]) / gain_true
        assert summary["draws"][0]["kept"] == pytest.approx(kept) and summary["kept_worst"] == pytest.approx(kept)
    else:  # the truth's run gains nothing: no share, the draw listed apart
        assert summary["draws"][0]["kept"] is None and summary["kept_worst"] is None
        assert summary["undefined_draws"] == [3]
    for name in ("start", "identified", "true"):
        assert (3 in summary["worse_than_baseline"][name]) == (err[name] > err["baseline"])
    for name in ("identified", "true"):  # the kept policy is the best of the start and the checkpoints
        picked, scores = summary["draws"][0]["selected"][name], summary["draws"][0]["selection_mm"][name]
        assert "start" in scores and len(scores) >= 2 and scores[picked] == min(scores.values())
    stamp = (d / "tuned_true" / "train_info.json").stat().st_mtime_ns
    assert close_loop.main(argv) == 0
    assert (d / "tuned_true" / "train_info.json").stat().st_mtime_ns == stamp
    assert "gain kept" in (tmp_path / "cl" / "summary.md").read_text()


def test_close_loop_from_scratch_trains_the_config_on_each_randomization(tmp_path):
    """``--from-scratch``: each randomization gets the config's own run from nothing (its n_timesteps, no
    init_from), keeps the best of its final model and checkpoints, and the evaluation has no start."""
    import json

    from baselines import close_loop
    from omni_gym.config import load_yaml

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "configs" / "base_residual_ppo_errors.yaml").read_text())
    cfg.update(n_timesteps=4096, n_envs=2, hyperparams={**cfg["hyperparams"], "n_steps": 1024, "batch_size": 512})
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(cfg))
    argv = ["--draws", "2", "--seconds", "6", "--episodes", "1", "--select-episodes", "1", "--no-refine",
            "--from-scratch", "--config", str(config), "--out", str(tmp_path / "cl")]
    assert close_loop.main(argv) == 0
    d = tmp_path / "cl" / "draw2"
    for name, scenario in (("tuned_identified", d / "id" / "identified_randomized.yaml"),
                           ("tuned_true", d / "true_randomized.yaml")):
        info = json.loads((d / name / "train_info.json").read_text())
        assert 4096 <= info["env_steps"] < 2 * 4096  # from nothing, not from a policy's 2M steps
        run_cfg = load_yaml(d / f"{name}.yaml")
        assert run_cfg["scenario"] == str(scenario.resolve()) and "init_from" not in run_cfg
    summary = json.loads((tmp_path / "cl" / "summary.json").read_text())
    row = summary["draws"][0]
    assert row["start"] is None and row["kept_of_tuning"] is None
    for name in ("identified", "true"):
        scores = row["selection_mm"][name]
        assert "final" in scores and "start" not in scores and scores[row["selected"][name]] == min(scores.values())
    episodes = json.loads((d / "eval" / "results.json").read_text())["episodes"]
    assert {e["policy"] for e in episodes} == {"baseline", "identified", "true"}
    for phase, v in row["phases"].items():  # the vehicle's phases on the paper's path, each a gain kept
        base = [e["phase_rms_position_error"][phase] for e in episodes if e["policy"] == "baseline"]
        if None in base:  # a phase the episode never reached (or the skip took whole)
            continue
        assert v["baseline_mm"] == pytest.approx(1e3 * np.mean(base))
        gain = v["baseline_mm"] - v["true_mm"]
        assert v["kept"] is None if gain <= 0 else v["kept"] == pytest.approx(
            (v["baseline_mm"] - v["identified_mm"]) / gain)
    assert {"start", "lemniscate"} <= set(row["phases"])
    assert "from scratch" in (tmp_path / "cl" / "summary.md").read_text()


def test_slip_tests_measure_the_floor_friction(tmp_path):
    """Physics against physics: torques along the wheels' null space (no wrench under J_b) raised until the
    wheels slip. On a grippier floor they slip later (0.84 s against 1.18 s, measured); re-simulating the
    tests on the rollers plant with the robot's true values gives back each floor within 3 % (0.6: −2.4 %,
    0.9: −1.3 %, measured), and identify() takes the floor from them (the rigid model has none) within 5 %
    (−0.5 % with the rigid fit's payload and strengths) and calls it identifiable."""
    from baselines.identify import IDENTIFIABLE, truth_of

    jb = gym.make(BASE).unwrapped.plant.mapping.J_b
    np.testing.assert_allclose(jb @ NULL_SPACE, 0.0, atol=1e-12)
    onsets = {}
    for mu in (0.6, 0.9):
        log, meta, _ = _record(tmp_path, f"floor{mu}", f"floor_friction: {mu}\npayload_mass: 5.0\n"
                               "encoder_counts: 400\nobs_noise_std: 0.002\n", seconds=23.0)
        tests = slip_tests(log)
        assert len(tests) == 3 and 100 < tests[0][0] < 105, tests  # from 1 s on, one every 10 s
        test = SlipTest(log, BASE, estimate_delay(log)[0])
        floor = floor_from_slip([test], truth_of(meta, BASE, 0))
        assert floor["slipped"] == 3 and abs(floor["value"] / mu - 1) < 0.03, floor
        assert floor["sensitivity"] > 10 * IDENTIFIABLE
        onsets[mu] = np.mean(floor["onset_s"])
        if mu == 0.6:
            # a controller's first commands along the null space (as on one study's log) are no test
            command = log.command.copy()
            command[1:25, :4] += 0.5 * NULL_SPACE
            start = dataclasses.replace(log, command=command)
            assert slip_tests(start)[0] == (1, 24) and len(slip_tests(start)) == 4
            assert SlipTest(start, BASE, estimate_delay(log)[0]).tests == test.tests
            fit, _, _ = identify([log], BASE, refine=False)
            assert "floor_friction" in fit.names and fit.floor["tests"] == 3
            assert abs(fit.values["floor_friction"] / mu - 1) < 0.05, fit.values
    assert onsets[0.9] > 1.2 * onsets[0.6], onsets


class _Tests:
    """Stands in for a SlipTest in floor_from_slip: fixed per-test estimates and onsets."""

    lo, hi, grid, period = 0.3, 1.2, 27, 0.01

    def __init__(self, estimates):
        self._e = np.asarray(estimates, dtype=float)
        self.measured = np.where(np.isnan(self._e), np.nan, 100.0)

    def estimates(self, values):
        return self._e


def test_the_floors_sensitivity_is_the_rise_of_the_tests_disagreement():
    """The mean of the tests' estimates minimises their disagreement Σ (μ_i − μ)² (plus each estimate's grid
    resolution); a tenth of the range away it rises by n s². Never negative: the re-simulated onsets'
    misfit, used before, fell by 99.6 % below the mean on a whole-body draw and marked a floor found within
    3 % as not identifiable. Tests that agree give a large rise, scattered ones a small one, none 0."""
    from baselines.identify import IDENTIFIABLE

    step, delta = 0.09, 4 * 0.9 / 26 / 26
    tight = floor_from_slip([_Tests([0.60, 0.61, 0.59])], {})
    assert tight["value"] == pytest.approx(0.60)
    assert tight["sensitivity"] == pytest.approx(3 * step**2 / (2e-4 + 3 * delta**2 / 12))
    loose = floor_from_slip([_Tests([0.35, 0.9]), _Tests([0.6, np.nan])], {})
    assert loose["value"] == pytest.approx(0.6166666) and loose["slipped"] == 3
    assert IDENTIFIABLE < loose["sensitivity"] < tight["sensitivity"] / 100
    none = floor_from_slip([_Tests([np.nan, np.nan])], {})
    assert none["value"] is None and none["sensitivity"] == 0.0


def test_combinations_find_what_the_residual_cannot_tell():
    """combinations: on a residual that sees only the product a·b and c (so a heavier payload and a weaker
    motor would look alike), the two stiff combinations are log(a·b) and log(c), measured to rise, and the
    ratio a/b shows no rise at all; the weights are in units of each parameter's value."""
    space = {"a": (1.0, 0.5, 2.0), "b": (1.0, 0.5, 2.0), "c": (0.1, 0.0, 0.3)}
    truth = {"a": 1.2, "b": 0.8, "c": 0.12}

    def residual(p: dict[str, float]) -> np.ndarray:
        return np.array([100 * math.log(p["a"] * p["b"] / 0.96), 30 * math.log(p["c"] / 0.12), 1.0])

    names = list(space)
    jac = np.stack([(residual({**truth, n: truth[n] + 1e-6}) - residual({**truth, n: truth[n] - 1e-6})) / 2e-6
                    for n in names], axis=1)
    combos = combinations(space, truth, names, jac, lambda vs: np.stack([residual(v) for v in vs]), width=2)
    assert [c["curvature"] for c in combos] == sorted((c["curvature"] for c in combos), reverse=True)
    ab, c_, ratio = (np.array([c["weights"][n] for n in names]) for c in combos)
    np.testing.assert_allclose(ab, [0.5**0.5, 0.5**0.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(c_, [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(np.abs(ratio), [0.5**0.5, 0.5**0.5, 0.0], atol=1e-6)
    assert ratio[0] * ratio[1] < 0
    # moved a tenth along a·b: log(a·b) changes by about 0.1·√2, the cost from 1 to 1 + (100·0.14)²
    assert combos[0]["sensitivity"] > 100 and combos[1]["sensitivity"] > 5
    assert abs(combos[2]["sensitivity"]) < 0.01
    assert combos[0]["scale"] == {"a": 1.2, "b": 0.8, "c": 0.12}
    # off the minimum along c, moving c down by the factor exp(-0.1) lowers the residual: a fall, as measured
    off = {**truth, "c": 0.13}
    down = next(c for c in combinations(space, off, names, jac, lambda vs: np.stack([residual(v) for v in vs]), 3)
                if abs(c["weights"]["c"]) > 0.99)
    cost = np.sum(residual(off) ** 2)
    assert down["sensitivity"] == pytest.approx(np.sum(residual({**off, "c": 0.13 * math.exp(-0.1)}) ** 2) / cost - 1)
    assert down["sensitivity"] < 0


def test_windows_that_would_start_where_the_wheels_slip_are_left_out(tmp_path, monkeypatch):
    """Physics against physics: where the wheels roll, J_bᵀ⁺ of their encoders' rates (eq. 33) gives the base's
    twist far better than the rate of the motion capture's local fit; where they slip (the base setting off
    towards the reference, on a floor of friction 0.6), it is far off. The largest error of a window's
    starting base velocity (ẋ or ẏ) against the simulation's true one, on a whole-body log of 10 s with 2 mm
    motion capture, measured: the wheels' at most 0.012 m/s in the 36 windows where they roll, 0.059 and
    1.5 m/s in the two where they slip; the motion capture's up to 0.065 m/s. Those two windows are left
    out by default (``slipping="drop"``), or start from the motion capture's twist (``"mocap"``). The session
    runs at the controller's own stiffness (25), not the sessions' gentler default
    (``baselines.record.WHOLE_BODY_GAINS``), so that its wheels slip as the base sets off."""
    from omni_gym.identify import Resimulator

    states = []
    read = SimulatedRobot.read

    def recording_read(self):
        reading = read(self)
        states.append(self.env.plant.planar_states(self.env.data.qpos[None], self.env.data.qvel[None])[0])
        return reading

    monkeypatch.setattr(SimulatedRobot, "read", recording_read)
    log, _, _ = _record(tmp_path, "twist", "payload_mass: 0.5\nfloor_friction: 0.6\nencoder_counts: 400\n"
                        "obs_noise_std: 0.002\n", seconds=10.0, seed=7, env=WB,
                        extra=("--slip-every", "0", "--gain", "kp_position=25", "--gain", "kp_orientation=25"))
    truth = np.array([np.zeros(6)] + states)  # the planar state at each reading (the first at rest)
    delay = estimate_delay(log)[0]
    sims = {mode: Resimulator(log, WB, delay, window=0.25, skip=0.3, slipping=mode)
            for mode in ("keep", "mocap", "drop")}
    keep = sims["keep"]
    for sim in sims.values():  # found from the log alone, whatever becomes of those windows
        np.testing.assert_array_equal(sim.slip_starts, keep.slip_starts)
    slips = np.isin(keep.starts, keep.slip_starts)
    assert 0 < slips.sum() <= 4, keep.slip_starts

    def error(sim):  # the largest error of each window's starting ẋ, ẏ
        est = sim.plant.planar_states(sim._qpos, sim._qvel)
        return np.abs(est[:, 3:5] - truth[sim.starts, 3:5]).max(axis=1)

    wheels, mocap = error(keep), error(sims["mocap"])
    assert wheels[~slips].max() < 0.02 < 0.05 < wheels[slips].min(), wheels
    np.testing.assert_array_equal(mocap[~slips], wheels[~slips])
    assert mocap[slips].max() < 0.05, mocap
    motion_capture = np.array([np.abs(keep._twists(k)[2][:2] - truth[k, 3:5]).max() for k in keep.starts])
    assert 0.03 < motion_capture.max() < 0.1, motion_capture  # the motion capture's own twist: noisier
    drop = sims["drop"]
    np.testing.assert_array_equal(drop.starts, keep.starts[~slips])
    np.testing.assert_array_equal(error(drop), wheels[~slips])
    with pytest.raises(ValueError, match="unknown slipping"):
        Resimulator(log, WB, 1, window=0.25, slipping="mocap capture")


def test_the_whole_bodys_sessions_keep_its_wheels_rolling(tmp_path):
    """baselines.record.WHOLE_BODY_GAINS: at the controller's own task-space stiffness (25), the tracking of
    two of the identification study's draws (``all``, seeds 2 and 3) asks the wheels for more than the
    floor holds, and they slip in bursts; at the sessions' default (10) they roll. Counted as the fit counts
    them: quarter-second windows, outside the slip tests, that would start where the wheels' twist and the
    motion capture's disagree. Measured over 20 s: 24 and 39 of about 65 at 25, 0 and 4 at 10."""
    from baselines import record
    from omni_gym.identify import Resimulator, slip_spans

    for seed in (2, 3):
        slipping = {}
        for stiffness in (10, 25):
            out = tmp_path / f"s{seed}_{stiffness}.npz"
            assert record.main(["--env", WB, "--scenario", "all", "--seconds", "20", "--seed", str(seed),
                                "--excitation", "0.1", "--out", str(out)]
                               + ([] if stiffness == 10 else ["--gain", "kp_position=25", "--gain",
                                                             "kp_orientation=25"])) == 0
            data, meta = load_log(out)
            assert meta["gains"] == ({"kp_position": 25.0, "kp_orientation": 25.0} if stiffness == 25
                                     else record.WHOLE_BODY_GAINS)
            log = LogSignals.from_log(data, meta)
            sim = Resimulator(log, WB, estimate_delay(log)[0], window=0.25, exclude=slip_spans(log),
                              slipping="keep")
            slipping[stiffness] = sim.slip_starts.size / sim.n_windows
        assert slipping[25] > 0.3 and slipping[10] < 0.1, (seed, slipping)


def test_the_fit_takes_each_window_off_its_estimated_start_twist(tmp_path, monkeypatch):
    """Physics against physics: a window's start twist comes from the wheels' encoders (eq. 33), a few mm/s
    off the simulation's true base velocity, and that error carries through the window. Re-simulated at the
    truth, on a vehicle log of 8 s (400 ticks, 2 mm motion capture), the windows started from the estimate
    and from the true twist differ by 3.5 times what a 20 % heavier payload changes (measured: 38.3 against
    10.9). Taken off the directions :meth:`Resimulator.start_errors` finds (linearised at the truth), 4.4 %
    of that difference is left, and 24 % of the payload's: over a quarter second an acceleration's t² looks
    much like a start velocity's t, and what is kept is the part unlike it (for a constant acceleration,
    √(1 − 15/16) = 25 %)."""
    from omni_gym.identify import Resimulator

    states = _recorded_velocities(monkeypatch)
    log, _, _ = _record(tmp_path, "twist0", "payload_mass: 5.0\nfloor_friction: 0.9\nwheel_friction: 0.05\n"
                        "wheel_viscous_friction: 0.002\nmotor_strength: 0.95\nencoder_counts: 400\n"
                        "obs_noise_std: 0.002\n", seconds=8.0, seed=3)
    sim = Resimulator(log, BASE, estimate_delay(log)[0], window=0.25, max_windows=12)
    values = {k: v[0] for k, v in sim.space.items()}  # the recorded scenario, as written above
    scale = np.maximum(np.sqrt(((sim.simulate([values])[0] - sim.measured) ** 2).mean(axis=(0, 1))), sim.noise())
    basis = sim.start_errors(values, scale)
    assert basis.shape == (sim.n_windows, sim.W * sim.measured.shape[2], 3)
    np.testing.assert_allclose(np.einsum("wmi,wmj->wij", basis, basis),
                               np.broadcast_to(np.eye(3), (sim.n_windows, 3, 3)), atol=1e-9)
    estimated, estimated_off = sim.residuals([values], scale), sim.residuals([values], scale, basis)
    heavier = {**values, "payload_mass": 6.0}
    payload = sim.residuals([heavier], scale) - estimated
    payload_off = sim.residuals([heavier], scale, basis) - estimated_off
    qvel = sim._qvel.copy()
    twist = sim.twist_dofs
    qvel[:, twist] = np.array(states)[sim.starts - 1][:, twist]  # reading k is the (k − 1)-th read
    monkeypatch.setattr(sim, "_qvel", qvel)
    true, true_off = sim.residuals([values], scale), sim.residuals([values], scale, basis)
    kept_error = np.linalg.norm(estimated_off - true_off) / np.linalg.norm(estimated - true)
    kept_payload = np.linalg.norm(payload_off) / np.linalg.norm(payload)
    assert np.linalg.norm(estimated - true) > 0.3 * np.linalg.norm(payload)  # the start twist's error matters
    assert kept_error < 0.15 and kept_payload > 0.15


def test_the_whole_bodys_windows_fit_their_start_velocities(tmp_path, monkeypatch):
    """Physics against physics: a whole-body window's start velocities (the base twist and the arm's rates,
    :attr:`Resimulator.start_dofs`) come from local fits of the encoders, and the arm's are far off (at
    100 Hz joint 5's encoder steps by 0.022 rad/s a period). On an 8 s log (400 ticks, 2 mm motion capture)
    re-simulated at the truth, the windows started from the estimate miss the log by 3.1 times what they
    miss started from the simulation's true velocities (measured: 3,600 against 1,177); with the start
    velocities fitted (:meth:`Resimulator.fit_start_velocities`) by 0.89 times (1,045), each of the eight
    velocities nearer the simulation's (joint 5's 0.108 → 0.069 rad/s rms, the twist's 2-7 → 0.3-3 mm/s,
    mrad/s). The fit does not explain the payload away: fitted at a 20 % heavier payload, the windows miss
    by 23 times what they miss fitted at the truth (23,727 against 1,045)."""
    from omni_gym.identify import Resimulator

    states = _recorded_velocities(monkeypatch)
    log, _, _ = _record(tmp_path, "starts", "payload_mass: 0.5\npayload_location: ee\nfloor_friction: 0.9\n"
                        "wheel_friction: 0.05\nwheel_viscous_friction: 0.002\nmotor_strength: 0.95\n"
                        "encoder_counts: 400\nobs_noise_std: 0.002\n", seconds=8.0, seed=3, env=WB)
    sim = Resimulator(log, WB, estimate_delay(log)[0], window=0.25, max_windows=12)
    values = {k: v[0] for k, v in sim.space.items()}  # the recorded scenario, as written above
    heavier = {**values, "payload_mass": 0.6}
    scale = np.maximum(np.sqrt(((sim.simulate([values])[0] - sim.measured) ** 2).mean(axis=(0, 1))), sim.noise())
    dofs = sim.start_dofs
    assert len(dofs) == 3 + 5 and dofs[:3] == sim.twist_dofs
    estimated = sim._qvel.copy()
    true = estimated.copy()
    true[:, dofs] = np.array(states)[sim.starts - 1][:, dofs]  # reading k is the (k − 1)-th read

    def misfit(start, at):
        monkeypatch.setattr(sim, "_qvel", start.copy())
        return float(np.sum(sim.residuals([at], scale) ** 2))

    from_truth, from_estimate = misfit(true, values), misfit(estimated, values)  # the windows start estimated
    before, after = sim.fit_start_velocities(values, scale)
    fitted = sim._qvel.copy()
    assert before == pytest.approx(from_estimate) and after == pytest.approx(misfit(fitted, values))
    assert from_estimate > 2 * from_truth  # the estimated start velocities' error matters
    assert after < 1.1 * from_truth
    off = lambda start: np.sqrt(np.mean((start[:, dofs] - true[:, dofs]) ** 2, axis=0))  # noqa: E731
    assert np.all(off(fitted) < off(estimated)), (off(estimated), off(fitted))
    monkeypatch.setattr(sim, "_qvel", estimated.copy())
    sim.fit_start_velocities(heavier, scale)
    assert float(np.sum(sim.residuals([heavier], scale) ** 2)) > 10 * after


def test_the_study_tables_each_parameters_error_and_how_often_its_interval_held_the_truth(tmp_path, capsys):
    """baselines.identify_study --summarize over a gathered study.json: per parameter the mean and worst
    error and the draws within 5 %, and, where the draws kept their fits' 95 % intervals, in how many the
    interval held the truth and the error over the half-width (median / worst). Three made-up draws."""
    from baselines import identify_study

    draws = [  # payload errors 0.1, 0.4 and 1.0 kg against intervals of 0.5 kg: the third misses, twice over
        ({"payload_mass": 10.1, "floor_friction": 0.61}, {"payload_mass": 0.5, "floor_friction": 0.02}),
        ({"payload_mass": 10.4, "floor_friction": 0.59}, {"payload_mass": 0.5, "floor_friction": 0.02}),
        ({"payload_mass": 9.0, "floor_friction": 0.60}, {"payload_mass": 0.5, "floor_friction": 0.02}),
    ]
    results = [{"seconds": 60.0, "noise": 1.0, "seed": k, "fit_s": 1.0, "delay": 2, "true_delay": 2 if k else 3,
                "values": v, "truth": {"payload_mass": 10.0, "floor_friction": 0.6},
                "sensitivity": {"payload_mass": 0.5, "floor_friction": 3.0}, "interval": i, "combinations": []}
               for k, (v, i) in enumerate(draws)]
    (tmp_path / "study.json").write_text(json.dumps({"env_id": WB, "scenario": "all", "results": results}))
    assert identify_study.main(["--env", WB, "--summarize", "--out", str(tmp_path)]) == 0
    table = (tmp_path / "study.md").read_text()
    assert table == capsys.readouterr().out.rstrip("\n") + "\n"
    rows = [line for line in table.splitlines() if line.startswith("| 60 s")]
    assert rows[0] == "| 60 s, noise ×1 | 3 | 2/3 | 5.0 / 10.0 / 2 | 1.1 / 1.7 / 3 |"
    assert rows[1] == "| 60 s, noise ×1 | 2/3; 0.8 / 2.0 | 3/3; 0.5 / 0.5 |"  # 0.2, 0.8, 2.0; 0.5, 0.5, 0
    for r in results:  # a study from before the intervals were kept: the first table only
        del r["interval"]
    (tmp_path / "study.json").write_text(json.dumps({"env_id": WB, "scenario": "all", "results": results}))
    assert identify_study.main(["--env", WB, "--summarize", "--out", str(tmp_path)]) == 0
    assert [line for line in (tmp_path / "study.md").read_text().splitlines() if line.startswith("| 60 s")] == rows[:1]
