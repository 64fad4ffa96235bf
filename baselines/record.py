"""Record a log of the simulated robot as a real session would give it: a stand-in for the real youBot.

    python -m baselines.record --env omni_gym/YoubotWholeBodyTracking-v0 --scenario all --seconds 60 \\
        --seed 0 --out runs/logs/wb_all_0.npz

The robot (:class:`omni_gym.driver.SimulatedRobot`, the rollers plant behind the driver's interface)
tracks the env's reference with the paper's controller, plus a designed excitation added to its
torques: a multisine of the base wrench (Fx, Fy, Mz, mapped to the wheels by J_b⁺, eq. 34) and of each
arm joint, 8 frequencies from 0.2 to 3 Hz with phases drawn from the seed. Turning and sideways motion
(Mz, Fy) load the wheels differently from driving forward, and the arm's swings load its joints through
gravity and the payload, which is meant to keep apart what a straight run confounds (a heavier robot
and weaker motors). The amplitude is ``--excitation`` of each torque limit (default 0.25). The paper's
controller rejects much of a torque disturbance: on the vehicle the base turns about twice as much as
without it (``tests/test_driver.py``); a reference that turns would excite more.

On the vehicle the session also runs slip tests (``--slip-every``, :data:`SLIP_TEST`): torques along the
wheels' null space, which J_b maps to no wrench, raised until the floor gives. Tracking alone never
makes the wheels slip, and the floor friction is what the onset of slip measures
(:class:`omni_gym.identify.SlipTest`). Off by default on the whole body: there the arm's swings and the
base's tracking already load the contacts, and one log's tests gave frictions from 0.31 to 1.24 for 0.78.

Writes the log (:func:`omni_gym.driver.save_log`, format ``omni_gym.robot_log`` v1) with the drawn
mismatch in its ``meta`` (the truth an identification is checked against) and prints a summary. The
loop's delay is ``--latency`` plus the scenario's ``action_delay`` (``meta["total_delay_periods"]``).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from omni_gym.config import ConfigError, load_scenario
from omni_gym.control import make_baseline
from omni_gym.driver import DriverSpec, SimulatedRobot, save_log
from omni_gym.identify import NULL_SPACE, SLIP_ANGLE

FREQUENCIES = np.geomspace(0.2, 3.0, 8)
"""Hz of the excitation's sines."""

VEHICLE_GAINS = {"kp": 50.0, "kd": 30.0}
"""The vehicle controller's gains in a session (the paper's are 200 and 150): with the paper's gains and
one period of loop delay the rollers chatter (wheel speeds jumping by 30 rad/s from period to period) and
slip, and a log of slip is not the rigid-body dynamics an identification fits; with these, the motion is
(the force it needs and the force the motors gave correlate at 0.996 in x and y)."""


SLIP_TEST = (10.0, 3.0, 1.0)
"""The vehicle's slip tests: one every 10 s (from 1 s on), the torque along the wheels' null space
(:data:`omni_gym.identify.NULL_SPACE`) raised from zero to the wheels' limit over 3 s, in alternating sign, and
dropped as soon as the encoders show the wheels have slipped by twice :data:`omni_gym.identify.SLIP_ANGLE` along
it, as a driver would on the real robot; the first test starts 1 s into the session."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="omni_gym/YoubotWholeBodyTracking-v0", help="env id")
    p.add_argument("--scenario", default="nominal", help="mismatch scenario (name or YAML)")
    p.add_argument("--seconds", type=float, default=60.0, help="length of the session (s)")
    p.add_argument("--seed", type=int, default=0, help="scenario draw, start pose and excitation phases")
    p.add_argument("--latency", type=int, default=1, help="control periods from command to effect")
    p.add_argument("--excitation", type=float, default=0.25, help="multisine amplitude, share of the torque limit")
    p.add_argument("--slip-every", type=float, default=None,
                   help="seconds between slip tests (0: none; default 10 on the vehicle, 0 on the whole body: see "
                        "SLIP_TEST)")
    p.add_argument("--gain", action="append", default=[], metavar="KEY=VALUE",
                   help="a gain of the paper's controller during the session (repeatable; vehicle default: kp=50 "
                        "kd=30, see the module docstring)")
    p.add_argument("--reference", default=None,
                   help="the env's reference family (default: lissajous on the vehicle, which turns and drives "
                        "sideways; paths on the whole body)")
    p.add_argument("--ticks-per-rev", type=int, default=None,
                   help="encoder ticks per motor revolution (default: the scenario's encoder_counts, else the "
                        "driver's 4000)")
    p.add_argument("--mocap-noise", type=float, default=None,
                   help="motion-capture noise, m and rad (default: the scenario's obs_noise_std, else 0)")
    p.add_argument("--out", required=True, help="the log file (.npz)")
    args = p.parse_args(argv)
    if not (args.seconds > 0 and math.isfinite(args.seconds)):
        p.error("--seconds must be a positive number")
    if not 0 <= args.excitation <= 1:
        p.error("--excitation must be between 0 and 1")
    gains = dict(VEHICLE_GAINS) if args.env.endswith("BaseTracking-v0") else {}
    for item in args.gain:
        key, sep, value = item.partition("=")
        try:
            gains[key] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key:
            p.error(f"--gain takes KEY=VALUE with a number, got {item!r}")
    args.gains = gains
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        sensing = load_scenario(args.scenario, args.env)
        ticks = args.ticks_per_rev or sensing.get("encoder_counts") or DriverSpec.wheel_ticks_per_rev
        noise = sensing.get("obs_noise_std", 0.0) if args.mocap_noise is None else args.mocap_noise
        reference = args.reference or ("lissajous" if args.env.endswith("BaseTracking-v0") else "paths")
        robot = SimulatedRobot(args.env, latency=args.latency, scenario=args.scenario, mocap_noise=noise,
                               driver=DriverSpec(wheel_ticks_per_rev=ticks, arm_ticks_per_rev=ticks),
                               reference=reference)
    except (ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    env = robot.env
    try:
        baseline = make_baseline(env, **args.gains)
    except TypeError as err:
        print(f"error: --gain: {err}", file=sys.stderr)
        return 2
    limits = env.action_scale  # N·m: the four wheels, then the joints
    jb_pinv = env.plant.mapping.J_b_pinv
    rng = np.random.default_rng(args.seed)
    n_arm = robot.n_arm
    phases = rng.uniform(0, 2 * np.pi, size=(3 + n_arm, FREQUENCIES.size))
    wrench_max = env.wrench_scale  # what the wheels give along each axis alone

    readings, commands = [robot.reset(seed=args.seed)], [np.zeros(4 + n_arm)]
    every = args.slip_every if args.slip_every is not None else (SLIP_TEST[0] if n_arm == 0 else 0.0)
    slipped: set[float] = set()
    began: dict[float, np.ndarray] = {}  # the wheels' angles at each test's start
    tick = robot.driver.tick_angles(n_arm)[:4]
    steps = int(round(args.seconds / robot.control_period))
    for k in range(steps):
        t = k * robot.control_period
        wave = np.sin(2 * np.pi * FREQUENCIES * t + phases).mean(axis=1) * np.sqrt(2)  # unit RMS per channel
        wrench = args.excitation * wave[:3] * wrench_max
        tau = baseline(robot.observation) * limits
        tau[:4] += jb_pinv @ wrench
        tau[4:] += args.excitation * wave[3:] * limits[4:]
        u = t - SLIP_TEST[2]
        if every > 0 and u >= 0:
            test, u = divmod(u, every)
            if u < SLIP_TEST[1] and test not in slipped:
                angle = readings[-1].wheel_ticks * tick
                if test not in began:
                    began[test] = angle
                if abs((angle - began[test]) @ NULL_SPACE) >= 2 * SLIP_ANGLE:
                    slipped.add(test)  # the floor gave: the test is over
                else:
                    tau[:4] += (-1) ** int(test) * u / SLIP_TEST[1] * 2 * limits[:4] * NULL_SPACE
        robot.send(tau[:4], tau[4:])
        readings.append(robot.read())
        commands.append(tau)
    meta = {"env_id": args.env, "scenario_name": args.scenario, "scenario": robot.scenario, "seed": args.seed,
            "seconds": args.seconds, "latency": args.latency, "control_period": robot.control_period,
            "mocap_noise": robot.mocap_noise, "reference": reference, "gains": args.gains,
            "total_delay_periods": args.latency + int(robot.scenario.get("action_delay", 0)),
            "driver": asdict(robot.driver), "excitation": {"share_of_limit": args.excitation,
                                                           "frequencies_hz": FREQUENCIES.tolist(),
                                                           "slip_tests": {"every_s": every, "ramp_s": SLIP_TEST[1],
                                                                          "first_s": SLIP_TEST[2]}},
            "wheel_model": "rollers", "command": "python -m baselines.record " + " ".join(argv or sys.argv[1:])}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_log(out, readings, np.array(commands), meta)
    last = readings[-1]
    print(f"{len(readings)} readings over {last.time:.1f} s of {args.env} under {args.scenario} → {out}")
    print("  drawn: " + ", ".join(f"{k} {v if v is None else np.round(v, 4).tolist()}"
                                  for k, v in robot.scenario.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
