"""A residual PPO on RLlib's current API stack: env runners on omni_gym's native batched env.

    python -m baselines.train_rllib --config configs/base_residual_ppo_errors.yaml --env-runners 2 \\
        --envs-per-runner 4 --iterations 50 --out runs/rllib_vehicle

The env, its mismatch scenario, the residual wrapper and PPO's hyperparameters come from a
``baselines.train`` config (its ``env_id``, ``env_kwargs``, ``scenario``, ``wrapper_kwargs`` and the
``hyperparams`` RLlib shares with SB3: learning rate, gamma, GAE lambda, clip range, epochs, minibatch size,
and the batch of ``n_steps`` per env). Each env runner steps ``--envs-per-runner`` robots in one
``mujoco.batch`` call (:mod:`omni_gym.rllib`). The policy is RLlib's default PPO module (an MLP), not the
linear policy of the SB3 recipe, and there is no observation normaliser: this is a recipe for scaling out,
not a reproduction of the shipped policy.

Prints, per iteration, the env steps sampled and the mean episode return, and at the end the env steps per
second of the whole loop (sampling and learning); writes RLlib's checkpoint to ``--out/checkpoint`` and
``--out/train_info.json``. ``--address`` joins a running Ray cluster.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from baselines.common import write_json
from baselines.config import load_train_config
from omni_gym.config import ConfigError


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="a baselines.train config (PPO)")
    p.add_argument("--env-runners", type=int, default=2, help="remote env runners (0: sample in the driver)")
    p.add_argument("--envs-per-runner", type=int, default=4, help="robots per env runner (one mujoco.batch)")
    p.add_argument("--iterations", type=int, default=10, help="training iterations")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--address", default=None, help="a running Ray cluster (default: a local one)")
    args = p.parse_args(argv)
    if args.env_runners < 0 or args.envs_per_runner < 1 or args.iterations < 1:
        p.error("--env-runners must be ≥ 0, --envs-per-runner and --iterations ≥ 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cfg = load_train_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if cfg.algo != "ppo":
        print(f"error: {args.config} is a {cfg.algo.upper()} config; this recipe runs PPO", file=sys.stderr)
        return 2
    hp = cfg.hyperparams
    n_envs = max(1, args.env_runners) * args.envs_per_runner
    batch = int(hp.get("n_steps", 512)) * n_envs

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    from omni_gym.rllib import register

    ray.init(address=args.address, log_to_driver=False) if args.address else ray.init(include_dashboard=False,
                                                                                       log_to_driver=False)
    env_config = {"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs, "scenario": cfg.scenario,
                  "residual": cfg.residual, "wrapper_kwargs": cfg.wrapper_kwargs}
    config = (PPOConfig()
              .environment(register(), env_config=env_config)
              .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=args.envs_per_runner,
                           gym_env_vectorize_mode="vector_entry_point",
                           rollout_fragment_length=int(hp.get("n_steps", 512)))
              .training(train_batch_size_per_learner=batch, minibatch_size=min(batch, int(hp.get("batch_size", 64))),
                        num_epochs=int(hp.get("n_epochs", 10)), lr=float(hp.get("learning_rate", 3e-4)),
                        gamma=float(hp.get("gamma", 0.99)), lambda_=float(hp.get("gae_lambda", 0.95)),
                        clip_param=float(hp.get("clip_range", 0.2)))
              .debugging(seed=args.seed))
    algo = config.build_algo()
    start = time.time()
    steps = 0
    for i in range(args.iterations):
        result = algo.train()
        runners = result["env_runners"]
        steps = int(runners.get("num_env_steps_sampled_lifetime", 0))
        print(f"iteration {i + 1}: {steps} env steps, mean episode return {runners.get('episode_return_mean')}",
              flush=True)
    wall = time.time() - start
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    algo.save_to_path(str((out / "checkpoint").resolve()))
    info = {"config": args.config, "env_runners": args.env_runners, "envs_per_runner": args.envs_per_runner,
            "iterations": args.iterations, "env_steps": steps, "wall_time_s": wall,
            "env_steps_per_s": steps / wall if wall > 0 else None, "command": " ".join(sys.argv)}
    write_json(out / "train_info.json", info)
    print(f"{steps} env steps in {wall:.1f} s: {steps / wall:.0f} env steps/s (sampling and learning) → {out}")
    algo.stop()
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
