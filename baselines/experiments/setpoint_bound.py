"""How far any controller could go on a reference that jumps: a lower bound on the vehicle's RMS error.

    python -m baselines.experiments.setpoint_bound [--reference setpoints] \\
        [--scenarios nominal payload friction delay_noise all] [--episodes 10] [--seed 100] \\
        [--gains '{"kp": 2000, "kd": 150}'] [--out runs/setpoint_bound.json]

On the ``setpoints`` family the reference jumps to a pose up to 4 m away and holds it for 4–8 s, so the
RMS position error is the time the robot takes to get there. No controller gets there faster than the
robot can move, whatever its gains or its residual. From rest at the previous setpoint, the distance the
base can have covered after a time t is at most

    s(t) = ½ a_max t²  until  t = v_max/a_max,  then  v_max t − v_max²/(2 a_max),

with, for the vehicle's own physics (not the controller's):

- **a_max** = min(F_max/m, μ g): F_max = 4 τ_max/r, the largest planar force the four wheels give in any
  direction (J_b⁺ of eq. 34 with every wheel at its torque limit τ_max, along x or y; a diagonal gets
  2√2 τ_max/r), over the nominal mass m (a payload only lowers it); and on the rollers plant the friction
  cone: the floor's horizontal forces sum to at most μ times the weight they carry, with μ the largest
  floor friction the scenario draws (its ``floor_friction`` range's upper end, else the nominal 1.0);
- **v_max** = r ω₀, ω₀ the wheels' no-load speed: in the mecanum kinematics (the dual of eq. 34) each
  wheel turns at |v_x ± v_y ± (a + b) ω_z|/r, so a base that does not slip moves at ‖v‖ ≤ |v_x| + |v_y| ≤ r ω₀.

So after each jump of length d the error is at least max(0, d − s(t)), for any controller. The bound is
loose in the controller's favour: it ignores the heading (which jumps too and shares the wheels), the
back-EMF envelope (the torque falls to 0 at ω₀; the bound lets it reach ω₀ at full force), the gearbox
friction, the payload's mass, the delay, and that the robot must brake to stop at the setpoint. For each
episode the script runs the paper's controller (and, with ``--gains``, the controller with other gains:
a stiffer law shows how close a real controller comes), takes the jumps from the reference it was
given (``info["reference"]``; the robot starts at rest where the reset put it, and the bound supposes it
settled at each setpoint before the next jump), and prints per scenario the baseline's mean RMS error after
``--skip`` s, the bound's, and the change against the baseline that no controller can beat.

Seeds are the evaluation's (``EVAL_SEED_BASE + --seed + i``, the held-out seeds of ``baselines.evaluate``),
so the figures sit beside its tables. Only references that hold still between jumps are accepted
(the reference's velocity must be zero); the env kwargs are the shipped vehicle policy's
(``--env-kwargs`` to change them).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import omni_gym
from baselines.common import EVAL_SEED_BASE
from omni_gym.config import ConfigError, load_scenario
from omni_gym.rollout import run_episode

ENV_ID = "omni_gym/YoubotBaseTracking-v0"
ENV_KWARGS = {"wheel_model": "rollers", "episode_duration": 20.0}
"""The shipped vehicle policy's episode (omni_gym/pretrained/base_residual_ppo_smooth_safe/config.yaml)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reference", default="setpoints", help="a built-in family or MODULE:ATTR that jumps and holds")
    p.add_argument("--scenarios", nargs="+", default=["nominal", "payload", "friction", "delay_noise", "all"])
    p.add_argument("--episodes", type=int, default=10, help="episodes per scenario")
    p.add_argument("--seed", type=int, default=100, help="first evaluation seed offset (as baselines.evaluate's)")
    p.add_argument("--skip", type=float, default=2.0, help="seconds at the start left out of the RMS error")
    p.add_argument("--gains", default=None, help="JSON make_baseline keyword arguments of a second controller")
    p.add_argument("--env-kwargs", default=None, help="JSON env kwargs (default: the shipped vehicle policy's)")
    p.add_argument("--out", type=Path, default=None, help="write the per-episode figures as JSON here")
    return p.parse_args(argv)


def limits(env: gym.Env, scenario: dict) -> tuple[float, float]:
    """(a_max m/s², v_max m/s) of the vehicle in ``env`` under ``scenario``: the module docstring's."""
    u = env.unwrapped
    b = u.params.base
    mass = float(u.model.body_subtreemass[u.model.body("base_link").id])
    a_max = float(u.wrench_scale[:2].max()) / mass  # F_max: the env's action ±1 along x or y
    if u.wheel_model == "rollers":
        mu = scenario.get("floor_friction", u.params.contact.friction)
        a_max = min(a_max, float(np.max(mu)) * float(-u.model.opt.gravity[2]))
    return a_max, b.wheel_no_load_speed * b.wheel_radius


def reach(t: np.ndarray, a_max: float, v_max: float) -> np.ndarray:
    """The farthest distance from rest after ``t`` s under |a| ≤ a_max and |v| ≤ v_max (m)."""
    t1 = v_max / a_max
    return np.where(t < t1, 0.5 * a_max * t**2, v_max * t - 0.5 * v_max * t1)


def error_bound(reference: np.ndarray, time: np.ndarray, dt: float, a_max: float, v_max: float,
                start: np.ndarray) -> np.ndarray:
    """The least position error any controller can have at each step, for the reference positions
    ``reference`` (T, 2) held between jumps, the robot at rest at ``start`` (2,) at time 0 and settled at
    each setpoint before the next jump."""
    jumps = np.r_[0, np.flatnonzero(np.linalg.norm(np.diff(reference, axis=0), axis=1) > 1e-12) + 1]
    bound = np.zeros(len(reference))
    for j, k in enumerate(jumps):
        end = jumps[j + 1] if j + 1 < len(jumps) else len(reference)
        origin = start if j == 0 else reference[k - 1]
        # step k is the first to report the new setpoint: it appeared after time[k] − dt, no earlier
        since = time[k:end] - (time[k] - dt) if j else time[k:end]
        bound[k:end] = np.maximum(0.0, np.linalg.norm(reference[k] - origin) - reach(since, a_max, v_max))
    return bound


def rollout(env: gym.Env, act, seed: int, velocity: slice) -> tuple[Any, np.ndarray, float]:
    """One episode of ``act``: the recorded episode, the base's (x, y) at the reset, and the largest
    reference speed seen in the observations (``velocity``, their reference-velocity slice)."""
    start, moving = [], [0.0]
    ep = run_episode(env, act, seed=seed, record=("reference", "position_error", "time", "base_twist"),
                     on_reset=lambda obs, info: start.append(info["base_pose"][:2].copy()),
                     on_step=lambda k, obs, r, info: moving.append(float(np.abs(obs[velocity]).max())))
    return ep, start[0], max(moving)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.episodes < 1:
            raise ConfigError(f"--episodes must be at least 1, got {args.episodes}")
        env_kwargs = ENV_KWARGS if args.env_kwargs is None else json.loads(args.env_kwargs)
        gains = None if args.gains is None else json.loads(args.gains)
        if gains is not None and not isinstance(gains, dict):
            raise ConfigError(f"--gains must be a JSON object of make_baseline keyword arguments, got {args.gains}")
        scenarios = {s: load_scenario(s, ENV_ID) for s in args.scenarios}
    except (ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    rows = []
    retuned = " retuned (mm) | retuned change |" if gains else ""
    print("| scenario | a_max (m/s²) | v_max (m/s) | fastest base (m/s) | baseline (mm) | bound (mm) "
          f"| best possible change | per-episode bound / baseline |{retuned}")
    print(f"|---|---:|---:|---:|---:|---:|---:|---|{'---:|---:|' if gains else ''}")
    for name, scenario in scenarios.items():
        try:
            env = gym.make(ENV_ID, reference=args.reference, **env_kwargs, **scenario)
        except (TypeError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        a_max, v_max = limits(env, scenario)
        controllers = {"baseline": omni_gym.make_baseline(env)}
        if gains is not None:
            controllers["retuned"] = omni_gym.make_baseline(env, **gains)
        dt = env.unwrapped.dt
        widths = env.unwrapped.observation_structure
        first = sum(list(widths.values())[:list(widths).index("reference_velocity")])
        velocity = slice(first, first + widths["reference_velocity"])
        for i in range(args.episodes):
            seed = EVAL_SEED_BASE + args.seed + i
            row = {"scenario": name, "seed": seed}
            for who, act in controllers.items():
                ep, start, moving = rollout(env, act, seed, velocity)
                ref = ep["reference"]
                if moving > 0.0:
                    print(f"error: reference {args.reference!r} moves between jumps (its velocity is not 0): "
                          "the bound is for setpoints held still", file=sys.stderr)
                    return 2
                t = ep["time"]
                keep = t > args.skip
                err = ep["position_error"]
                row[who] = float(np.sqrt(np.mean(err[keep] ** 2)))
                row[f"{who}_fastest"] = float(np.linalg.norm(ep["base_twist"][:, :2], axis=1).max())
                if who == "baseline":
                    bound = error_bound(ref[:, :2], t, dt, a_max, v_max, start)
                    row["bound"] = float(np.sqrt(np.mean(bound[keep] ** 2)))
            rows.append(row)
        env.close()
        mine = [r for r in rows if r["scenario"] == name]
        base = np.array([r["baseline"] for r in mine])
        bound = np.array([r["bound"] for r in mine])
        fastest = max(r["baseline_fastest"] for r in mine)
        line = (f"| {name} | {a_max:.2f} | {v_max:.2f} | {fastest:.2f} | {1e3 * base.mean():.0f} | "
                f"{1e3 * bound.mean():.0f} | {100 * (bound.mean() / base.mean() - 1):+.0f} % | "
                f"{(bound / base).min():.2f}–{(bound / base).max():.2f} |")
        if gains:
            re_ = np.array([r["retuned"] for r in mine])
            line += f" {1e3 * re_.mean():.0f} | {100 * (re_.mean() / base.mean() - 1):+.0f} % |"
        print(line, flush=True)
    print(f"\n{len(rows)} episodes per controller, seeds {EVAL_SEED_BASE + args.seed} onwards, reference "
          f"{args.reference!r}, RMS position error after {args.skip:g} s; 'best possible change' is the bound's "
          "mean against the baseline's: no controller does better on these episodes.")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"reference": args.reference, "env_kwargs": env_kwargs, "gains": gains,
                                        "episodes": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
