"""How far a residual policy on a config's inputs could go: fitted to a retuned baseline.

    python -m baselines.experiments.residual_ceiling --config configs/base_residual_ppo_errors.yaml \\
        --gains '{"kp": 400, "kd": 60}' [--scenarios nominal delay_noise all] [--episodes 3] [--fit mlp]

A residual policy with ``net_arch: {pi: []}`` is affine in the (normalised, hence also in the raw)
observation that the config's wrapper shows the learner. This script asks what the best such policy
could reach, without RL: it runs the same controller with other gains (``--gains``, keyword
arguments of ``omni_gym.make_baseline``) as an "oracle", records along the oracle's trajectories the
learner's observation and the residual r* = clip((oracle − baseline) / α, −1, 1) that would turn the
baseline into the oracle, fits r* by least squares (with a bias), and runs the fitted affine residual
on other seeds. Prints a Markdown table of the RMS position error (after ``--skip`` s) of the
baseline, the oracle and the fitted residual per scenario, and the fit's R² per action.

``--fit mlp`` fits a tanh MLP instead (``--hidden`` units per layer, inputs standardised, Adam on the
mean squared error, ``--torch-seed``): what a ``pi: [64, 64]`` policy could represent. Its closed loop
depends on the fit, so compare a few ``--torch-seed`` values.

Seeds: fitting on 4000.., evaluation on 3000.. (training range, never the evaluation seeds).
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym
import numpy as np

import omni_gym
from baselines.common import acting_wrapper_kwargs
from baselines.config import load_train_config
from omni_gym.config import ConfigError, load_scenario
from omni_gym.rollout import run_episode
from omni_gym.wrappers import ResidualWrapper

FIT_SEED, TEST_SEED = 4000, 3000


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="a residual training config (configs/*.yaml)")
    p.add_argument("--gains", default='{"kp": 400, "kd": 60}', help="JSON keyword arguments of the oracle baseline")
    p.add_argument("--scenarios", nargs="+", default=["nominal", "delay_noise", "all"])
    p.add_argument("--episodes", type=int, default=3, help="episodes per scenario, for fitting and for testing")
    p.add_argument("--skip", type=float, default=2.0, help="seconds left out of the RMS error")
    p.add_argument("--fit", choices=["affine", "mlp"], default="affine", help="the residual's function class")
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64], help="--fit mlp: units per hidden layer")
    p.add_argument("--epochs", type=int, default=60, help="--fit mlp: passes over the samples")
    p.add_argument("--torch-seed", type=int, default=0, help="--fit mlp: seed of the initial weights and batches")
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
    return ResidualWrapper(_LastObservation(env), **acting_wrapper_kwargs(cfg.wrapper_kwargs))


def rollout(env: ResidualWrapper, residual, seed: int, skip: float, record: list | None = None) -> float:
    """One episode with ``residual(raw_obs, learner_obs)``; the RMS position error after ``skip`` s."""
    def act(seen):
        r = residual(env.env.last, seen)
        if record is not None:
            record.append((seen.copy(), r))
        return r

    ep = run_episode(env, act, seed=seed, record=("time", "position_error"))
    errors = ep["position_error"][ep["time"] > skip]
    return float(np.sqrt(np.mean(np.square(errors))))


def fit_affine(X: np.ndarray, Y: np.ndarray):
    """The least-squares affine residual (with a bias): ``(residual(raw, seen), prediction on X)``."""
    A = np.c_[X, np.ones(len(X))]
    W, *_ = np.linalg.lstsq(A, Y, rcond=None)

    def fitted(raw, seen):
        return np.clip(np.r_[seen, 1.0] @ W, -1.0, 1.0)

    return fitted, A @ W


def fit_mlp(X: np.ndarray, Y: np.ndarray, args: argparse.Namespace):
    """A tanh MLP fitted by Adam on the mean squared error: ``(residual(raw, seen), prediction on X)``."""
    import torch

    torch.manual_seed(args.torch_seed)
    mu, sd = X.mean(0), X.std(0) + 1e-6
    layers, n_in = [], X.shape[1]
    for n in args.hidden:
        layers += [torch.nn.Linear(n_in, n), torch.nn.Tanh()]
        n_in = n
    net = torch.nn.Sequential(*layers, torch.nn.Linear(n_in, Y.shape[1])).double()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    Xt, Yt = torch.from_numpy((X - mu) / sd), torch.from_numpy(Y.astype(np.float64))
    for _ in range(args.epochs):
        for idx in torch.randperm(len(Xt)).split(256):
            loss = ((net(Xt[idx]) - Yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()

    def fitted(raw, seen):
        with torch.no_grad():
            return np.clip(net(torch.from_numpy((seen - mu) / sd)).numpy(), -1.0, 1.0)

    with torch.no_grad():
        return fitted, net(Xt).numpy()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes must be at least 1, got {args.episodes}", file=sys.stderr)
        return 2
    if args.fit == "mlp" and (args.epochs < 1 or min(args.hidden) < 1):
        print(f"error: --epochs and --hidden must be at least 1, got {args.epochs} and {args.hidden}", file=sys.stderr)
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

    X = np.array([s for s, _ in samples])
    Y = np.array([r for _, r in samples])
    fitted, prediction = fit_mlp(X, Y, args) if args.fit == "mlp" else fit_affine(X, Y)
    sse, spread = ((prediction - Y) ** 2).sum(0), ((Y - Y.mean(0)) ** 2).sum(0)
    r2 = np.where(spread > 0, 1 - sse / np.where(spread > 0, spread, 1.0), np.where(sse > 0, 0.0, 1.0))

    def zero(raw, seen):
        return np.zeros(n_act)

    kind = "affine" if args.fit == "affine" else f"MLP {args.hidden} (torch seed {args.torch_seed})"
    print(f"oracle: make_baseline(env, **{gains}); {kind} fit on {len(X)} steps, {X.shape[1]} inputs; "
          f"R² per action {np.round(r2, 3).tolist()}")
    print(f"| scenario | baseline (mm) | oracle (mm) | fitted {args.fit} residual (mm) | fitted vs baseline |")
    print("|---|---:|---:|---:|---:|")
    for scenario, env in envs.items():
        b = np.mean([rollout(env, zero, TEST_SEED + i, args.skip) for i in range(args.episodes)])
        f = np.mean([rollout(env, fitted, TEST_SEED + i, args.skip) for i in range(args.episodes)])
        print(f"| {scenario} | {1000 * b:.2f} | {1000 * oracle_rms[scenario]:.2f} | {1000 * f:.2f} | "
              f"{100 * (f / b - 1):+.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
