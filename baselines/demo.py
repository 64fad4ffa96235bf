"""The main job: the computed-torque baseline against the shipped residual policies, measured.

    python -m baselines.demo --out runs/demo [--episodes 3] [--scenarios nominal payload ...]

1. A short rollout of each environment under the baseline, printed step by step, and one picture
   (``rollout.png``: a rendered frame of each env beside its path against the reference).
2. For each environment, its shipped policy (the ``shipped:`` lines of ``omni_gym/pretrained/README.md``)
   against the baseline with ``baselines.evaluate`` over the default scenarios, on the paper's reference
   (``--reference``):
   ``<out>/<env>/results.md`` (table, with the RMS error per phase), ``results.json``, plots.
3. A short robustness sweep of each (``baselines.robustness``, ``--preset --points 2``: every factor at
   nominal and at its preset end, one episode each): ``<out>/<env>/robustness/``.
4. ``summary.md``: the tables together.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import omni_gym
from baselines import evaluate, robustness
from baselines.common import shipped_policies
from omni_gym.rollout import run_episode

DEFAULT_SCENARIOS = ["nominal", "payload", "friction", "delay_noise", "all"]
SKIP = {"omni_gym/YoubotBaseTracking-v0": 2.0, "omni_gym/YoubotWholeBodyTracking-v0": 10.0}
"""Seconds left out of the error metrics: the vehicle's start transient, the whole body's 5.8 m approach."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/demo", help="output folder")
    p.add_argument("--episodes", type=int, default=3, help="evaluation episodes per policy and scenario")
    p.add_argument("--scenarios", nargs="+", default=DEFAULT_SCENARIOS, help="scenarios to evaluate")
    p.add_argument("--rollout-seconds", type=float, default=3.0, help="length of the printed rollouts")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--robustness-episodes", type=int, default=1,
                   help="episodes per point of the short robustness sweep (0: skip it)")
    p.add_argument("--reference", default="paper", metavar="NAME|MODULE:ATTR",
                   help="the reference of the evaluations and sweeps, as in baselines.evaluate (default: the "
                        "paper's, whatever the shipped policies trained on)")
    return p.parse_args(argv)


def rollout(env_id: str, seconds: float) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Run the baseline for ``seconds``, print a line every 0.5 s, return a frame and the paths."""
    import gymnasium as gym

    env = gym.make(env_id, wheel_model="rollers", render_mode="rgb_array", width=480, height=360,
                   episode_duration=seconds)
    policy = omni_gym.make_baseline(env)
    print(f"\n{env_id} (rollers plant, baseline), every 0.5 s:")
    print(f"{'t (s)':>6} {'stage':>5} {'pos. err (m)':>12} {'orient. err':>11} {'Fx (N)':>8} {'Fy (N)':>8} "
          f"{'Mz (N·m)':>8} {'max |τ_w| (N·m)':>15} clipped")
    every = int(round(0.5 / env.unwrapped.dt))

    def trace(k: int, obs, reward, info) -> None:
        if k % every == 0:
            f = info["generalized_force"]
            print(f"{info['time']:6.2f} {info['stage']:5d} {info['position_error']:12.4f} "
                  f"{info['orientation_error']:11.4f} {f[0]:8.1f} {f[1]:8.1f} {f[2]:8.2f} "
                  f"{np.abs(info['wheel_torques']).max():15.3f} {info['action_clipped']}")

    where = "ee_position" if "WholeBody" in env_id else "base_pose"
    ep = run_episode(env, policy, seed=0, record=(where, "reference"), on_step=trace)
    frame = env.render()
    env.close()
    return frame, list(ep[where][:, :2]), list(ep["reference"][:, :2])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    shipped = shipped_policies()  # a bad line in omni_gym/pretrained/README.md fails now, not after the rollouts
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()

    # --- 1. rollouts and the picture ---------------------------------------------------------
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(omni_gym.ENV_IDS), 2, figsize=(10, 4.2 * len(omni_gym.ENV_IDS)))
    for row, env_id in zip(axes, omni_gym.ENV_IDS, strict=True):
        frame, path, ref = rollout(env_id, args.rollout_seconds)
        row[0].imshow(frame)
        row[0].set_axis_off()
        row[0].set_title(env_id.split("/")[1])
        path, ref = np.array(path), np.array(ref)
        row[1].plot(ref[:, 0], ref[:, 1], "k--x", markevery=[0, len(ref) - 1], label="reference")
        row[1].plot(path[:, 0], path[:, 1], label="baseline (rollers)")
        row[1].set_xlabel("x (m)")
        row[1].set_ylabel("y (m)")
        row[1].set_aspect("equal", adjustable="datalim")
        row[1].legend()
    fig.tight_layout()
    fig.savefig(out / "rollout.png", dpi=100)
    plt.close(fig)
    print(f"\npicture: {out / 'rollout.png'}")

    # --- 2. baseline against the shipped residual policies -------------------------------------
    summary = ["# omni_gym: baseline against learned residual policies\n"]
    for env_id in omni_gym.ENV_IDS:
        policies = ["baseline"]
        if env_id in shipped:
            policies.append(f"residual:{shipped[env_id]}")
            print(f"\n{env_id}: shipped policy {shipped[env_id]}")
        else:
            print(f"\nno shipped policy for {env_id}: evaluating the baseline alone")
        sub = out / env_id.split("/")[1]
        print(f"\nevaluating {env_id}: {' '.join(p.split(':')[0] for p in policies)} "
              f"on {' '.join(args.scenarios)}, {args.episodes} episodes each")
        rc = evaluate.main(["--env", env_id, "--policies", *policies, "--scenarios", *args.scenarios,
                            "--episodes", str(args.episodes), "--out", str(sub), "--workers", str(args.workers),
                            "--skip", str(SKIP[env_id]), "--reference", args.reference])
        if rc != 0:
            return rc
        summary += [f"## {env_id}\n", (sub / "results.md").read_text(), ""]
        if args.robustness_episodes > 0:
            print(f"\nrobustness of {env_id}: every factor at nominal and at its preset end")
            rc = robustness.main(["--env", env_id, "--policies", *policies, "--preset", "--points", "2",
                                  "--episodes", str(args.robustness_episodes), "--out", str(sub / "robustness"),
                                  "--workers", str(args.workers), "--skip", str(SKIP[env_id]), "--no-plots",
                                  "--reference", args.reference])
            if rc != 0:
                return rc
            summary += [f"### {env_id}: robustness (nominal and preset end of each factor)\n",
                        (sub / "robustness" / "results.md").read_text(), ""]
    (out / "summary.md").write_text("\n".join(summary))
    print(f"\nsummary: {out / 'summary.md'} (total {time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
