"""Soak test: a million random-action steps over every omni_gym env, wheel model and action mode.

    python -m baselines.soak                       # 1,000,000 steps in all (~10-20 min on one core)
    python -m baselines.soak --steps 2000          # smoke run

Reads top to bottom: arguments, the list of configurations (every env id registered under
``omni_gym/`` × wheel model × action mode × mismatch scenario), one env per configuration built and
warmed up, the resident memory (VmRSS) measured, then each configuration's share of the steps with
random actions and random resets, every step checked:

- an exception from ``step`` or ``reset`` is counted (the first traceback is printed), the env reset;
- a non-finite entry in the observation, the reward or a numeric ``info`` value counts as a NaN;
- ``info["diverged"]`` (the env's physics blow-up flag, which ends the episode) counts as a divergence;
  random actions within the action box should not cause any, but they are not an error.

Actions are uniform in the box, with probability ``--saturate-prob`` bang-bang (every entry ±1) and with
probability ``--oversize-prob`` far outside it (±1e6, clipped by the env), so the clipping paths run too.
An episode ends by the env (truncation or divergence) or, with probability ``--reset-prob`` per step,
early; the first reset of each env is seeded from ``--seed``, later ones continue its generator.

It prints one table row per configuration (steps, resets, divergences, NaNs, exceptions, steps/s, RSS
before and after it) and the overall RSS growth from after the warm-up to the end, and exits 1 if any
NaN or exception was seen or RSS grew by ``--max-rss-growth-mb`` (20 MB) or more.
"""

from __future__ import annotations

import argparse
import gc
import math
import platform
import sys
import time
import traceback
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

import omni_gym  # noqa: F401  (registers the environments)
from omni_gym.config import load_scenario

WHEEL_MODELS = ("rollers", "ideal")
ACTION_MODES = ("wrench", "wheel_torque")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000,
                   help="env steps in all, split evenly over the configurations")
    p.add_argument("--seed", type=int, default=0, help="seeds the actions, the resets and the first reset of each env")
    p.add_argument("--reset-prob", type=float, default=1e-3,
                   help="probability per step of an early reset (mean episode 1/p steps when the env does not end it)")
    p.add_argument("--saturate-prob", type=float, default=0.1, help="probability of a bang-bang (±1) action")
    p.add_argument("--oversize-prob", type=float, default=0.01, help="probability of an action of ±1e6 (clipped)")
    p.add_argument("--scenarios", nargs="+", default=["nominal", "all"],
                   help="mismatch scenarios (omni_gym/scenarios) to run each env with")
    p.add_argument("--warmup", type=int, default=500, help="untimed steps per env before the first RSS reading")
    p.add_argument("--max-rss-growth-mb", type=float, default=20.0, help="fail at this RSS growth or more")
    args = p.parse_args(argv)
    if args.steps < 1 or args.warmup < 0:
        p.error("--steps must be ≥ 1 and --warmup ≥ 0")
    for name in ("reset_prob", "saturate_prob", "oversize_prob"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            p.error(f"--{name.replace('_', '-')} must lie in [0, 1]")
    return args


def rss_mb() -> float:
    """Resident set size of this process now (MB = 2^20 bytes), from /proc/self/status VmRSS.

    Where /proc is missing (not Linux) the peak RSS from the resource module stands in for it.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0  # bytes on macOS, kB elsewhere


def non_finite(obs: np.ndarray, reward: float, info: dict) -> list[str]:
    """Names of the step's outputs holding a NaN or an infinity."""
    bad = []
    if not np.isfinite(obs).all():
        bad.append("obs")
    if not math.isfinite(reward):
        bad.append("reward")
    for key, value in info.items():
        a = np.asarray(value)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            bad.append(f"info[{key!r}]")
    return bad


@dataclass
class Config:
    env_id: str
    wheel_model: str
    action_mode: str
    scenario: str

    @property
    def name(self) -> str:
        return f"{self.env_id.removeprefix('omni_gym/')} | {self.wheel_model} | {self.action_mode} | {self.scenario}"


@dataclass
class Stats:
    steps: int = 0
    resets: int = 0
    divergences: int = 0
    nans: int = 0
    exceptions: int = 0
    seconds: float = 0.0
    rss_start: float = 0.0
    rss_end: float = 0.0


def random_action(rng: np.random.Generator, n: int, args: argparse.Namespace) -> np.ndarray:
    u = rng.random()
    if u < args.oversize_prob:
        return rng.choice(np.array([-1e6, 1e6], np.float32), size=n)
    if u < args.oversize_prob + args.saturate_prob:
        return rng.choice(np.array([-1.0, 1.0], np.float32), size=n)
    return rng.uniform(-1.0, 1.0, size=n).astype(np.float32)


def run_steps(env: gym.Env, n: int, rng: np.random.Generator, args: argparse.Namespace, stats: Stats,
              label: str, first_error: list[str]) -> None:
    """``n`` random-action steps on ``env`` (already reset), counting into ``stats``; the first problem's
    description goes to ``first_error``."""
    n_act = env.action_space.shape[0]
    for _ in range(n):
        try:
            obs, reward, terminated, truncated, info = env.step(random_action(rng, n_act, args))
            bad = non_finite(obs, reward, info)
            if bad:
                stats.nans += 1
                if not first_error:
                    first_error.append(f"{label}: non-finite {', '.join(bad)} at step {stats.steps}")
            stats.divergences += bool(info.get("diverged", False))
            if terminated or truncated or rng.random() < args.reset_prob:
                env.reset()
                stats.resets += 1
        except Exception:  # noqa: BLE001  (counted and reported; the soak goes on)
            stats.exceptions += 1
            if not first_error:
                first_error.append(f"{label}: exception at step {stats.steps}\n{traceback.format_exc()}")
            env.reset()
            stats.resets += 1
        stats.steps += 1


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    t_start = time.perf_counter()

    # --- configurations: every registered omni_gym env (a new one is soaked with no edit here) ---------------
    env_ids = sorted(i for i in gym.registry if i.startswith("omni_gym/"))
    configs = [Config(e, w, a, s) for e in env_ids for w in WHEEL_MODELS for a in ACTION_MODES for s in args.scenarios]
    per_config = [args.steps // len(configs) + (k < args.steps % len(configs)) for k in range(len(configs))]
    print(f"soak: {args.steps:,} steps over {len(configs)} configurations (env × wheel model × action mode × "
          f"scenario), seed {args.seed}, reset prob {args.reset_prob}, saturate prob {args.saturate_prob}, "
          f"oversize prob {args.oversize_prob}")
    print(f"python {platform.python_version()}, mujoco {mujoco.__version__}, gymnasium {gym.__version__}, "
          f"numpy {np.__version__}, {platform.machine()}")

    # --- build every env and warm it up, then read the baseline RSS ---------------------------------------
    rng = np.random.default_rng(args.seed)
    envs = []
    errors: list[str] = []
    warm = Stats()  # problems during the warm-up fail the soak too
    for k, c in enumerate(configs):
        env = gym.make(c.env_id, wheel_model=c.wheel_model, action_mode=c.action_mode,
                       **load_scenario(c.scenario, c.env_id))
        env.reset(seed=args.seed * 1000 + k)
        env.action_space.seed(args.seed * 1000 + k)
        run_steps(env, args.warmup, rng, args, warm, c.name, errors)
        envs.append(env)
    gc.collect()
    rss_start = rss_mb()

    # --- the soak -----------------------------------------------------------------------------------------
    results = []
    for c, env, n in zip(configs, envs, per_config, strict=True):
        stats = Stats(rss_start=rss_mb())
        t0 = time.perf_counter()
        run_steps(env, n, rng, args, stats, c.name, errors)
        stats.seconds = time.perf_counter() - t0
        stats.rss_end = rss_mb()
        results.append((c, stats))
        print(f"  done {c.name}: {stats.steps:,} steps in {stats.seconds:.1f} s", flush=True)
    gc.collect()
    rss_end = rss_mb()  # with the same envs alive as at the start
    growth = rss_end - rss_start
    for env in envs:
        env.close()

    # --- report -------------------------------------------------------------------------------------------
    print()
    print("| env | wheel model | action mode | scenario | steps | resets | divergences | NaN | exceptions | "
          "steps/s | RSS start MB | RSS end MB | growth MB |")
    print("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for c, s in results:
        rate = s.steps / s.seconds if s.seconds > 0 else float("nan")
        print(f"| {c.name} | {s.steps:,} | {s.resets:,} | {s.divergences} | {s.nans} | {s.exceptions} | "
              f"{rate:,.0f} | {s.rss_start:.1f} | {s.rss_end:.1f} | {s.rss_end - s.rss_start:+.1f} |")
    total = Stats(steps=sum(s.steps for _, s in results), resets=sum(s.resets for _, s in results),
                  divergences=sum(s.divergences for _, s in results), nans=sum(s.nans for _, s in results),
                  exceptions=sum(s.exceptions for _, s in results), seconds=sum(s.seconds for _, s in results))
    print(f"| **total** | | | | {total.steps:,} | {total.resets:,} | {total.divergences} | {total.nans} | "
          f"{total.exceptions} | {total.steps / total.seconds:,.0f} | {rss_start:.1f} | {rss_end:.1f} | "
          f"{growth:+.1f} |")
    print()
    print(f"RSS after warm-up ({args.warmup} steps per env, all {len(envs)} envs built): {rss_start:.1f} MB; "
          f"at the end: {rss_end:.1f} MB; growth {growth:+.1f} MB (limit < {args.max_rss_growth_mb:g} MB)")
    print(f"wall time {time.perf_counter() - t_start:.0f} s")

    if warm.nans or warm.exceptions:
        print(f"warm-up: {warm.nans} NaN, {warm.exceptions} exceptions in {warm.steps:,} steps")
    failures = []
    if total.nans + warm.nans:
        failures.append(f"{total.nans + warm.nans} steps with non-finite outputs")
    if total.exceptions + warm.exceptions:
        failures.append(f"{total.exceptions + warm.exceptions} exceptions")
    if growth >= args.max_rss_growth_mb:
        failures.append(f"RSS grew by {growth:.1f} MB ≥ {args.max_rss_growth_mb:g} MB")
    if errors:
        print(f"first problem: {errors[0]}", file=sys.stderr)
    if failures:
        print("FAIL: " + "; ".join(failures), file=sys.stderr)
        return 1
    print("PASS: no NaN, no exception, RSS growth under the limit")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
