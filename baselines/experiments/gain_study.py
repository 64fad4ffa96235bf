"""How much better the vehicle baseline can be: its RMS tracking error for other PD gains, per scenario.

    python -m baselines.experiments.gain_study [--episodes 3] [--duration 20] [--gains 200,150 400,60 100,40]

The paper's K_P = 200, K_D = 150 (eq. 44 form) are the baseline. Other gains of the same law show the
room a residual policy has to improve on it. Prints a Markdown table of the RMS position error after
the first 2 s (mm) and the fraction of steps whose wheel torques were clipped, on the rollers plant,
seeds 2000.. (inside the training range, never used for evaluation).
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import omni_gym
from omni_gym.config import load_scenario
from omni_gym.rollout import run_episode

ENV_ID = "omni_gym/YoubotBaseTracking-v0"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gains", nargs="+", default=["200,150", "100,40", "400,60", "900,60"], help="KP,KD pairs")
    p.add_argument("--scenarios", nargs="+", default=["nominal", "payload", "friction", "delay_noise"])
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--duration", type=float, default=20.0, help="episode length (s)")
    p.add_argument("--wheel-model", default="rollers")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    return p.parse_args(argv)


def run(job: tuple[str, float, float, int, float, str]) -> tuple[str, float, float, float, float]:
    scenario, kp, kd, episodes, duration, wheel_model = job
    env = gym.make(ENV_ID, wheel_model=wheel_model, episode_duration=duration, **load_scenario(scenario, ENV_ID))
    policy = omni_gym.make_baseline(env, kp=kp, kd=kd)
    rms, clipped = [], []
    for i in range(episodes):
        ep = run_episode(env, policy, seed=2000 + i, record=("time", "position_error", "action_clipped"))
        errors = ep["position_error"][ep["time"] > 2.0]
        rms.append(float(np.sqrt(np.mean(np.square(errors)))))
        clipped.append(int(ep["action_clipped"].sum()) / round(duration / env.unwrapped.dt))
    return scenario, kp, kd, 1000 * float(np.mean(rms)), float(np.mean(clipped))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    gains = [tuple(float(v) for v in g.split(",")) for g in args.gains]
    jobs = [(s, kp, kd, args.episodes, args.duration, args.wheel_model) for s in args.scenarios for kp, kd in gains]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(run, jobs))
    else:
        rows = [run(j) for j in jobs]
    print("| scenario | K_P | K_D | RMS position error after 2 s (mm) | clipped steps |")
    print("|---|---:|---:|---:|---:|")
    for scenario, kp, kd, rms, clipped in rows:
        print(f"| {scenario} | {kp:g} | {kd:g} | {rms:.2f} | {100 * clipped:.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
