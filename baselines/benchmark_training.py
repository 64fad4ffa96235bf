"""Training throughput: SB3 wall-clock per 100k env steps with the single env, SubprocVecEnv and the
native batched env, through the training script itself (``baselines.train``).

Each row is one short run of ``python -m baselines.train --config CONFIG --vec-env KIND --n-envs N
--n-timesteps K`` (no evaluation or checkpoint falls inside K steps), its ``train_info.json`` wall time
scaled to 100k env steps. SAC's gradient steps per env step fall with N (``train_freq`` counts vector
steps), so SAC rows with different N are different algorithms per env step: the table says how many
gradient steps each did.

    python -m baselines.benchmark_training            # ~5 min on 2 cores
    python -m baselines.benchmark_training --quick    # smoke run
    python -m baselines.benchmark_training --sac-steps 0 --wheel-model ideal   # PPO on the paper's plant

``--wheel-model`` runs the configs on that plant instead of their own (rollers): a copy of each config with
``env_kwargs.wheel_model`` changed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
from pathlib import Path

import yaml

from baselines import train
from omni_gym.config import load_yaml
from omni_gym.robot.mjcf import WHEEL_MODELS

RUNS = [  # (config, vec env kind, n_envs)
    ("configs/base_residual_ppo.yaml", "dummy", 1),
    ("configs/base_residual_ppo.yaml", "subproc", 2),
    ("configs/base_residual_ppo.yaml", "native", 2),
    ("configs/base_residual_ppo.yaml", "native", 8),
    ("configs/base_residual_sac.yaml", "dummy", 1),
    ("configs/base_residual_sac.yaml", "subproc", 2),
    ("configs/base_residual_sac.yaml", "native", 2),
    ("configs/base_residual_sac.yaml", "native", 8),
]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ppo-steps", type=int, default=16384, help="env steps per PPO run (0: no PPO rows)")
    p.add_argument("--sac-steps", type=int, default=4000, help="env steps per SAC run (0: no SAC rows)")
    p.add_argument("--quick", action="store_true", help="SAC rows only, 64 steps each (a smoke test; a PPO "
                                                         "rollout alone is n_steps·n_envs ≥ 1024 steps)")
    p.add_argument("--wheel-model", choices=WHEEL_MODELS, default=None,
                   help="run every config on this plant (default: each config's own, rollers)")
    args = p.parse_args(argv)
    if args.ppo_steps < 0 or args.sac_steps < 0:
        p.error(f"--ppo-steps and --sac-steps must be ≥ 0 (0 leaves the rows out); got {args.ppo_steps}, "
                f"{args.sac_steps}")
    runs = [r for r in RUNS if "sac" in r[0]] if args.quick else RUNS
    if args.quick:
        args.sac_steps = 64
    runs = [r for r in runs if (args.ppo_steps if "ppo" in r[0] else args.sac_steps) > 0]
    print("| config | envs | n_envs | env steps | wall s | s per 100k env steps | gradient steps |")
    print("|---|---|---|---|---|---|---|")
    for config, kind, n in runs:
        algo_steps = args.ppo_steps if "ppo" in config else args.sac_steps
        with tempfile.TemporaryDirectory() as tmp:
            if args.wheel_model is not None:  # the config on another plant
                cfg = load_yaml(config)
                cfg["env_kwargs"] = {**cfg.get("env_kwargs", {}), "wheel_model": args.wheel_model}
                config = str(Path(tmp) / Path(config).name)
                Path(config).write_text(yaml.safe_dump(cfg), encoding="utf-8")
            argv_run = ["--config", config, "--vec-env", kind, "--n-envs", str(n), "--n-timesteps", str(algo_steps),
                        "--out", str(Path(tmp) / "run"), "--no-progress"]
            with contextlib.redirect_stdout(sys.stderr):  # keep stdout for the table
                rc = train.main(argv_run)
            if rc != 0:
                print(f"error: {config} {kind} {n}: train exited {rc}", file=sys.stderr)
                return rc
            info = json.loads((Path(tmp) / "run" / "train_info.json").read_text())
        steps, wall = info["env_steps"], info["wall_time_s"]
        grad = "" if "ppo" in config else f"{steps // (2 * n)}"
        print(f"| {Path(config).stem} | {kind} | {n} | {steps} | {wall:.1f} | {wall * 100_000 / steps:,.0f} "
              f"| {grad} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
