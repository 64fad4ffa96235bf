"""Speed benchmark: how much of MuJoCo's raw physics rate the omni_gym env layer keeps.

For each wheel model ("rollers", "ideal") × each env id in ``omni_gym.ENV_IDS``, plus Gymnasium's
Ant-v5 for comparison, on one core:

- raw: the same episode's physics without the env layer: the ctrl sequence the env wrote, replayed
  from the same reset with ``mujoco.mj_step(m, d, nstep=frame_skip)``, in mj_step/s (a constant
  ctrl from a robot at rest would integrate a different, cheaper trajectory);
- env: ``env.step(action)`` with a fixed, preallocated action, on the unwrapped env and through
  ``gymnasium.make``'s default wrappers (PassiveEnvChecker, OrderEnforcing; TimeLimit for Ant), in
  env steps/s;
- kept = env steps/s × frame_skip / raw mj_step/s: the fraction of the raw physics rate left;
- overhead = 1/env rate − frame_skip/raw rate: µs the env layer adds per env step.

Measurements are repeated and interleaved (every config and kind once per repetition, the kind
order reversed on odd repetitions); the table shows medians over repetitions, kept and overhead
being the medians of the per-repetition values (raw and env measured seconds apart), and "best" the
kept fraction of each kind's fastest repetition (env and raw each at their best: on a shared machine
other processes only ever slow a run down, so the fastest is the least disturbed, as ``timeit`` reports
the minimum).

    python -m baselines.benchmark_speed              # default, ~1-2 min
    python -m baselines.benchmark_speed --quick      # ~10 s smoke run
    python -m baselines.benchmark_speed --profile    # + cProfile of one env's unwrapped step
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import statistics
import sys
import time
from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np

import omni_gym

ANT_ID = "Ant-v5"
PLANTS = ("rollers", "ideal")
KINDS = ("raw", "unwrapped", "wrapped")


@dataclass
class Args:
    steps: int = 3000
    """env steps per measurement (the raw loop runs steps × frame_skip mj_steps)"""
    repeats: int = 7
    """interleaved repetitions of every measurement; the table reports medians"""
    warmup: int = 200
    """untimed env steps per config before the first repetition"""
    action: float = 0.02
    """value of every entry of the fixed normalised action"""
    seed: int = 0
    """reset seed (the same trajectory in every repetition)"""
    quick: bool = False
    """~10 s smoke run: --steps 500 --repeats 3 --warmup 20 unless given"""
    ant: bool = True
    """include Gymnasium's Ant-v5 for comparison (--no-ant to skip)"""
    profile: bool = False
    """after the table, cProfile the unwrapped step of --profile-env with --profile-plant"""
    profile_env: str = omni_gym.ENV_IDS[0]
    profile_plant: str = "rollers"
    profile_steps: int = 3000
    profile_top: int = 25
    """rows of the profile (sorted by own time) to print"""
    scenario: str | None = None
    """the omni_gym envs' mismatch scenario (``scenario=``: e.g. ``all``, with the sensor model); default none"""


def parse_args(argv: list[str] | None = None) -> Args:
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=None, help=f"default {d.steps} (500 with --quick)")
    p.add_argument("--repeats", type=int, default=None,
                   help=f"default {d.repeats} (3 with --quick)")
    p.add_argument("--warmup", type=int, default=None, help=f"default {d.warmup} (20 with --quick)")
    p.add_argument("--action", type=float, default=d.action)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--no-ant", dest="ant", action="store_false")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--profile-env", choices=omni_gym.ENV_IDS, default=d.profile_env)
    p.add_argument("--profile-plant", choices=PLANTS, default=d.profile_plant)
    p.add_argument("--profile-steps", type=int, default=d.profile_steps)
    p.add_argument("--profile-top", type=int, default=d.profile_top)
    p.add_argument("--scenario", default=d.scenario,
                   help="the omni_gym envs' mismatch scenario (e.g. all: payload, friction, delay, sensor noise)")
    ns = vars(p.parse_args(argv))
    quick = {"steps": 500, "repeats": 3, "warmup": 20}
    for k, v in quick.items():
        if ns[k] is None:
            ns[k] = v if ns["quick"] else getattr(d, k)
    if ns["steps"] < 1 or ns["repeats"] < 1 or ns["warmup"] < 0:
        p.error("--steps and --repeats must be ≥ 1, --warmup ≥ 0")
    return Args(**ns)


@dataclass
class Config:
    env_id: str
    plant: str
    env: gym.Env
    """the gymnasium.make env; ``env.unwrapped`` is the same instance, without wrappers"""
    action: np.ndarray
    frame_skip: int
    samples: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in KINDS})
    resets: int = 0



def make_configs(args: Args) -> list[Config]:
    configs = []
    for plant in PLANTS:
        for env_id in omni_gym.ENV_IDS:
            extra = {} if args.scenario is None else {"scenario": args.scenario}
            configs.append(new_config(env_id, plant, gym.make(env_id, wheel_model=plant, **extra), args))
    if args.ant:
        configs.append(new_config(ANT_ID, "-", gym.make(ANT_ID), args))
    return configs


def new_config(env_id: str, plant: str, env: gym.Env, args: Args) -> Config:
    space = env.action_space
    action = np.full(space.shape, args.action, dtype=space.dtype)
    return Config(env_id, plant, env, action, int(env.unwrapped.frame_skip))


def raw_rate(c: Config, steps: int, seed: int) -> float:
    """mj_step/s of the env's own physics: the same episode, replayed without the env layer.

    The env is stepped once (untimed) from ``reset(seed)`` to record the ctrl it writes at every
    step; then, from the same reset, only ``d.ctrl[:] = ctrl_k; mj_step(m, d, nstep=frame_skip)`` is
    timed. So both loops integrate the same trajectory (contacts, solver iterations and all), and
    the difference is the env layer alone. Episode ends are reset with the clock stopped.
    """
    u = c.env.unwrapped
    u.reset(seed=seed)
    ctrls, ends = [], set()
    for k in range(steps):
        _, _, terminated, truncated, _ = u.step(c.action)
        ctrls.append(u.data.ctrl.copy())
        if terminated or truncated:
            ends.add(k)
            u.reset()
    u.reset(seed=seed)
    m, d, n = u.model, u.data, c.frame_skip
    elapsed = 0.0
    t0 = time.perf_counter()
    for k, ctrl in enumerate(ctrls):
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d, nstep=n)
        if k in ends:
            elapsed += time.perf_counter() - t0
            u.reset()
            t0 = time.perf_counter()
    elapsed += time.perf_counter() - t0
    return steps * n / elapsed


def env_rate(c: Config, env: gym.Env, steps: int, seed: int) -> float:
    """env steps/s of ``env.step``; episode ends are reset with the clock stopped."""
    action = c.action
    env.reset(seed=seed)
    elapsed = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            elapsed += time.perf_counter() - t0
            env.reset()
            c.resets += 1
            t0 = time.perf_counter()
    elapsed += time.perf_counter() - t0
    return steps / elapsed


def measure(c: Config, kind: str, steps: int, seed: int) -> float:
    if kind == "raw":
        return raw_rate(c, steps, seed)
    return env_rate(c, c.env.unwrapped if kind == "unwrapped" else c.env, steps, seed)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def nproc() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def spread(xs: list[float]) -> str:
    """half the range of the repetitions, relative to their median"""
    med = statistics.median(xs)
    return f"±{50 * (max(xs) - min(xs)) / med:.0f}%" if len(xs) > 1 else ""


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    t_start = time.perf_counter()

    print(f"python {platform.python_version()}, mujoco {mujoco.__version__}, "
          f"gymnasium {gym.__version__}, numpy {np.__version__}")
    print(f"machine: {platform.system()} {platform.machine()}, {cpu_model()}, nproc {nproc()} "
          f"(all timings single-threaded)")
    print(f"steps {args.steps} per measurement, {args.repeats} interleaved repetitions, "
          f"warmup {args.warmup}, action {args.action:+g} on every entry, seed {args.seed}")

    # ---------------------------------------------------------------- set-up and warm-up
    configs = make_configs(args)
    for c in configs:
        for kind in KINDS:
            if args.warmup:
                measure(c, kind, args.warmup, args.seed)
        c.resets = 0

    # ---------------------------------------------------------------- interleaved repetitions
    kept: dict[tuple[int, str], list[float]] = {}
    overhead: dict[tuple[int, str], list[float]] = {}
    for rep in range(args.repeats):
        kinds = KINDS if rep % 2 == 0 else KINDS[::-1]
        for i, c in enumerate(configs):
            rates = {kind: measure(c, kind, args.steps, args.seed) for kind in kinds}
            for kind, rate in rates.items():
                c.samples[kind].append(rate)
            for kind in KINDS[1:]:
                kept.setdefault((i, kind), []).append(rates[kind] * c.frame_skip / rates["raw"])
                overhead.setdefault((i, kind), []).append(
                    1e6 * (1.0 / rates[kind] - c.frame_skip / rates["raw"]))
        print(f"  repetition {rep + 1}/{args.repeats} done ({time.perf_counter() - t_start:.0f} s)",
              file=sys.stderr)

    # ---------------------------------------------------------------- table
    med = statistics.median
    print()
    print(f"Median of {args.repeats} interleaved repetitions ({args.steps} env steps each; "
          f"± = half the range). kept = env steps/s × frame_skip / raw mj_step/s; "
          f"overhead = 1/env rate − frame_skip/raw rate; best = the same from each kind's fastest "
          f"repetition (timeit's estimate: other processes only ever slow a run down)."
          + ("" if args.scenario is None else f" omni_gym envs under scenario {args.scenario!r}."))
    print()
    print("| env | plant | frame_skip | raw mj_step/s | physics µs/env step "
          "| unwrapped env steps/s | kept | best | overhead µs/step "
          "| gym.make env steps/s | kept | best | overhead µs/step |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for i, c in enumerate(configs):
        raw = c.samples["raw"]
        cells = [c.env_id, c.plant, str(c.frame_skip), f"{med(raw):,.0f} {spread(raw)}",
                 f"{1e6 * c.frame_skip / med(raw):.0f}"]
        for kind in KINDS[1:]:
            xs = c.samples[kind]
            cells += [f"{med(xs):,.0f} {spread(xs)}", f"{100 * med(kept[i, kind]):.0f} %",
                      f"{100 * max(xs) * c.frame_skip / max(raw):.0f} %", f"{med(overhead[i, kind]):.0f}"]
        print("| " + " | ".join(cells) + " |")
    print()
    for c in configs:
        if c.resets:
            print(f"note: {c.env_id} ({c.plant}) ended {c.resets} episodes during the timed env "
                  f"loops; they were reset with the clock stopped")
    print(f"total time {time.perf_counter() - t_start:.1f} s")

    # ---------------------------------------------------------------- optional profile
    if args.profile:
        env = gym.make(args.profile_env, wheel_model=args.profile_plant).unwrapped
        action = np.full(env.action_space.shape, args.action, dtype=env.action_space.dtype)
        env.reset(seed=args.seed)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(args.profile_steps):
            env.step(action)
        prof.disable()
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(args.profile_top)
        print(f"\ncProfile of {args.profile_steps} unwrapped steps of {args.profile_env} "
              f"({args.profile_plant}), sorted by own time (profiling inflates Python-side cost):")
        print(out.getvalue())
        env.close()

    for c in configs:
        c.env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
