"""How far a linear residual policy on a config's inputs could go: fitted to a retuned baseline.

    python -m baselines.residual_ceiling --config configs/base_residual_ppo_errors.yaml \\
        --gains '{"kp": 400, "kd": 60}' [--scenarios nominal delay_noise all] [--episodes 3]

A residual policy with ``net_arch: {pi: []}`` is affine in the (normalised, hence also in the raw)
observation that the config's wrapper shows the learner. This script asks what the best such policy
could reach, without RL: it runs the same controller with other gains (``--gains``, keyword
arguments of ``omni_gym.make_baseline``) as an "oracle", records along the oracle's trajectories the
learner's observation and the residual r* = clip((oracle − baseline) / α, −1, 1) that would turn the
baseline into the oracle, fits r* by least squares (with a bias), and runs the fitted affine residual
on other seeds. Prints a Markdown table of the RMS position error (after ``--skip`` s) of the
baseline, the oracle and the fitted residual per scenario, and the fit's R² per action.

Seeds: fitting on 4000.., evaluation on 3000.. (training range, never the evaluation seeds).
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym
import numpy as np

import omni_gym
from omni_gym.config import ConfigError, load_scenario, load_train_config
from omni_gym.wrappers import ResidualWrapper

FIT_SEED, TEST_SEED = 4000, 3000


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="a residual training config (configs/*.yaml)")
    p.add_argument("--gains", default='{"kp": 400, "kd": 60}', help="JSON keyword arguments of the oracle baseline")
    p.add_argument("--scenarios", nargs="+", default=["nominal", "delay_noise", "all"])
    p.add_argument("--episodes", type=int, default=3, help="episodes per scenario, for fitting and for testing")
    p.add_argument("--skip", type=float, default=2.0, help="seconds left out of the RMS error")
    return p.parse_args(argv)


class _LastObservation(gym.Wrapper):
    """Keeps the env's last (raw) observation, which the oracle needs and the learner does not see."""

    def reset(self, **kwargs):
        self.last, info = self.env.reset(**kwargs)
        return self.last, info

    def step(self, action):
        self.last, *rest = self.env.step(action)
        return (self.last, *rest)


def make_ceiling_env(cfg, scenario: str) -> ResidualWrapper:
    """The config's env and scenario under its ResidualWrapper, with the raw observation kept."""
    env = gym.make(cfg.env_id, **cfg.env_kwargs, **load_scenario(scenario, cfg.env_id))
    return ResidualWrapper(_LastObservation(env), **cfg.wrapper_kwargs)


def rollout(env: ResidualWrapper, residual, seed: int, skip: float, record: list | None = None) -> float:
    """One episode with ``residual(raw_obs, learner_obs)``; the RMS position error after ``skip`` s."""
    seen, _ = env.reset(seed=seed)
    errors, done = [], False
    while not done:
        r = residual(env.env.last, seen)
        if record is not None:
            record.append((seen.copy(), r))
        seen, _, terminated, truncated, info = env.step(r)
        done = terminated or truncated
        if info["time"] > skip:
            errors.append(info["position_error"])
    return float(np.sqrt(np.mean(np.square(errors))))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes must be at least 1, got {args.episodes}", file=sys.stderr)
        return 2
    try:
        cfg = load_train_config(args.config)
        if not cfg.residual:
            raise ConfigError(f"{args.config}: residual: false; there is no baseline to fit a residual on")
        try:
            gains = json.loads(args.gains)
        except json.JSONDecodeError as err:
            raise ConfigError(f"--gains is not JSON: {err}") from None
        if not isinstance(gains, dict):
            raise ConfigError(f"--gains must be a JSON object of make_baseline keyword arguments, got {args.gains}")
        envs = {s: make_ceiling_env(cfg, s) for s in args.scenarios}
        first = next(iter(envs.values()))
        omni_gym.make_baseline(first, **gains)
    except (ConfigError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    n_act = first.action_space.shape

    # --- the oracle's trajectories: learner observation → residual that makes the baseline the oracle
    samples: list = []
    oracle_rms = {}
    for scenario, env in envs.items():
        base, oracle = env.baseline, omni_gym.make_baseline(env, **gains)
        alpha = max(env.alpha, 1e-12)

        def to_oracle(raw, seen, base=base, oracle=oracle, alpha=alpha):
            return np.clip((oracle(raw) - base(raw)) / alpha, -1.0, 1.0)

        for i in range(args.episodes):
            rollout(env, to_oracle, FIT_SEED + i, args.skip, samples)
        oracle_rms[scenario] = np.mean([rollout(env, to_oracle, TEST_SEED + i, args.skip)
                                        for i in range(args.episodes)])

    # --- the best affine residual in the least-squares sense
    X = np.array([s for s, _ in samples])
    Y = np.array([r for _, r in samples])
    A = np.c_[X, np.ones(len(X))]
    W, *_ = np.linalg.lstsq(A, Y, rcond=None)
    sse, spread = ((A @ W - Y) ** 2).sum(0), ((Y - Y.mean(0)) ** 2).sum(0)
    r2 = np.where(spread > 0, 1 - sse / np.where(spread > 0, spread, 1.0), np.where(sse > 0, 0.0, 1.0))

    def fitted(raw, seen):
        return np.clip(np.r_[seen, 1.0] @ W, -1.0, 1.0)

    def zero(raw, seen):
        return np.zeros(n_act)

    print(f"oracle: make_baseline(env, **{gains}); affine fit on {len(X)} steps, {X.shape[1]} inputs; "
          f"R² per action {np.round(r2, 3).tolist()}")
    print("| scenario | baseline (mm) | oracle (mm) | fitted affine residual (mm) | fitted vs baseline |")
    print("|---|---:|---:|---:|---:|")
    for scenario, env in envs.items():
        b = np.mean([rollout(env, zero, TEST_SEED + i, args.skip) for i in range(args.episodes)])
        f = np.mean([rollout(env, fitted, TEST_SEED + i, args.skip) for i in range(args.episodes)])
        print(f"| {scenario} | {1000 * b:.2f} | {1000 * oracle_rms[scenario]:.2f} | {1000 * f:.2f} | "
              f"{100 * (f / b - 1):+.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
