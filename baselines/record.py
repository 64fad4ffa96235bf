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

The session also runs slip tests (``--slip-every``, :data:`SLIP_TEST`): torques along the wheels' null
space, which J_b maps to no wrench, raised until the floor gives. Tracking alone never makes the wheels
slip, and the floor friction is what the onset of slip measures (:class:`omni_gym.identify.SlipTest`). On
the whole body a test waits until the base is still and runs without the excitation (``--slip-still``,
:data:`SLIP_STILL`): there the arm's swings and the base's tracking already load the contacts, and
tests run while the base drove gave up to 6 % too low a floor with the true values of everything else.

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

WHOLE_BODY_GAINS = {"kp_position": 10.0, "kp_orientation": 10.0}
"""The whole-body controller's task-space stiffness in a session (its defaults are 25 and 25, damping 10):
with the defaults, in some sessions the arm's and the base's tracking ask the wheels for more than the floor
holds (3.5 N·m a wheel on a floor of 0.53, where about 2 N·m holds), and they slip in bursts (up to 55 rad/s
for 0.2–0.4 s) all through the session. Counted over ``baselines.identify_study``'s logs (``all``, seeds
0–9, excitation 0.1; quarter-second windows that would start where the wheels slip,
:data:`omni_gym.identify.SLIP_TWIST`): with the defaults 0, 9, 115, 88, 4, 5, 1, 4, 1 and 14 of about 200,
with these 0, 8, 0, 10, 7, 5, 0, 6, 8 and 3. A window that starts in a burst is left out of the fit, and
every window that runs into one re-simulates slip rather than the rigid-body dynamics the fit is after."""


SLIP_TEST = (10.0, 3.0, 1.0)
"""The slip tests: one every 10 s (from 1 s on), the torque along the wheels' null space
(:data:`omni_gym.identify.NULL_SPACE`) raised from zero to the wheels' limit over 3 s, in alternating sign, and
dropped as soon as the encoders show the wheels have slipped by twice :data:`omni_gym.identify.SLIP_ANGLE` along
it, as a driver would on the real robot; the first test starts 1 s into the session."""


SLIP_STILL = (5.0, 0.2)
"""The whole body's slip tests wait, once due, until every wheel has turned slower than 5 rad/s (the
encoders' speed) for 0.2 s, and the excitation pauses while a test runs. Run while the base drove (wheels
at up to 30 rad/s, 2.2 of the 5.8 N·m limit spent on tracking), some tests slipped after 0.04–0.3 s, and
their floors, re-simulated with the true values of everything else, were up to 20 % low; the floor of a log
(``all``, seeds 0–3) came out +0.3, −4.0, −3.5 and −5.8 %. Waiting, on seeds 0–7: −1.7, −2.1, −1.1, −0.6,
+8.8, −0.5, −0.7 and +3.1 % (these figures from before the fit started the wheel hinges at the
encoders' angles, at the controller's own stiffness; in the whole body's study since, at 62cf94b, the
floor is within 3.7 % in all 10 draws). The vehicle's Lissajous session never stills, and its tests need no wait."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="omni_gym/YoubotWholeBodyTracking-v0", help="env id")
    p.add_argument("--scenario", default="nominal", help="mismatch scenario (name or YAML)")
    p.add_argument("--seconds", type=float, default=60.0, help="length of the session (s)")
    p.add_argument("--seed", type=int, default=0, help="scenario draw, start pose and excitation phases")
    p.add_argument("--latency", type=int, default=1, help="control periods from command to effect")
    p.add_argument("--excitation", type=float, default=0.25, help="multisine amplitude, share of the torque limit")
    p.add_argument("--slip-every", type=float, default=None,
                   help="seconds between slip tests (0: none; default 10: see SLIP_TEST)")
    p.add_argument("--slip-still", type=float, default=None,
                   help="a slip test waits until every wheel is slower than this (rad/s) and runs without the "
                        "excitation (0: it does not wait; default 0 on the vehicle, 5 on the whole body: see "
                        "SLIP_STILL)")
    p.add_argument("--gain", action="append", default=[], metavar="KEY=VALUE",
                   help="a gain of the paper's controller during the session (repeatable; defaults: kp=50 kd=30 on "
                        "the vehicle, kp_position=10 kp_orientation=10 on the whole body; see VEHICLE_GAINS and "
                        "WHOLE_BODY_GAINS)")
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
    if args.slip_every is not None and not (args.slip_every >= 0 and math.isfinite(args.slip_every)):
        p.error("--slip-every must be a number ≥ 0")
    if args.slip_still is not None and not (args.slip_still >= 0 and math.isfinite(args.slip_still)):
        p.error("--slip-still must be a number ≥ 0")
    if not 0 <= args.excitation <= 1:
        p.error("--excitation must be between 0 and 1")
    gains = dict(VEHICLE_GAINS if args.env.endswith("BaseTracking-v0") else WHOLE_BODY_GAINS)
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
    every = args.slip_every if args.slip_every is not None else SLIP_TEST[0]
    still_speed = args.slip_still if args.slip_still is not None else (0.0 if n_arm == 0 else SLIP_STILL[0])
    wait = int(round(SLIP_STILL[1] / robot.control_period))
    due, test, start, began, still = SLIP_TEST[2], 0, None, None, 0
    tick = robot.driver.tick_angles(n_arm)[:4]
    steps = int(round(args.seconds / robot.control_period))
    for k in range(steps):
        t = k * robot.control_period
        wave = np.sin(2 * np.pi * FREQUENCIES * t + phases).mean(axis=1) * np.sqrt(2)  # unit RMS per channel
        still = still + 1 if np.all(np.abs(readings[-1].wheel_velocity) < still_speed) else 0
        if every > 0 and start is None and t >= due and (still_speed == 0 or still >= wait):
            start, began = t, readings[-1].wheel_ticks * tick
        if still_speed > 0 and start is not None:
            wave = 0.0 * wave  # a quiet test: no excitation while it runs
        wrench = args.excitation * wave[:3] * wrench_max
        tau = baseline(robot.observation) * limits
        tau[:4] += jb_pinv @ wrench
        tau[4:] += args.excitation * wave[3:] * limits[4:]
        if start is not None:
            u = t - start
            if u >= SLIP_TEST[1] or abs((readings[-1].wheel_ticks * tick - began) @ NULL_SPACE) >= 2 * SLIP_ANGLE:
                start, test, due = None, test + 1, due + every  # the floor gave, or the ramp ended
            else:
                tau[:4] += (-1) ** test * u / SLIP_TEST[1] * 2 * limits[:4] * NULL_SPACE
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
                                                                          "first_s": SLIP_TEST[2],
                                                                          "still_below_rad_s": still_speed,
                                                                          "still_for_s": SLIP_STILL[1]}},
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
