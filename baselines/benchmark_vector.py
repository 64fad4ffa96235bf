"""Vector-env benchmark: the native batched env on mujoco.batch against Gymnasium's Sync/AsyncVectorEnv.

For each env id × wheel model × N (number of sub-envs), in env steps per second (one env step = one
control step of one sub-env = ``frame_skip`` physics steps):

- sync: ``gymnasium.make_vec(..., vectorization_mode="sync")``, N single envs stepped one by one;
- async: ``vectorization_mode="async"``, one process per sub-env (left out above ``--async-max``: N
  processes of ~150 MB each on a 2-core machine measure the scheduler, not the envs);
- native: ``vectorization_mode="vector_entry_point"``, the batched env, on ``--threads`` threads;
- raw: ``mujoco.batch.Batch.step`` on the same model with the same threads, replaying the ctrl sequence
  the native env wrote from the same start state: the physics alone, the limit of any env layer;
- kept = native / raw: the median of the repetitions' ratios (native and raw timed in turns, each pair
  seconds apart), and "best", the ratio of each one's fastest repetition; native/async;
- baseline: µs per sub-env of one batched call of the paper's controller on the N observations.

Then thread scaling at N = 32 and 128 (``--scaling-n``): native and raw with one thread and with
``--threads``, the four timed in turns, × the median of the repetitions' ratios and the best runs' ratio.

Every sub-env gets the same fixed action (a 30 % forward push and small arm torques), as in
``benchmark_speed``. Rates are the best of ``--repeats`` timed runs of at least ``--min-time`` s; the
runs compared in a ratio are interleaved (the order reversed on odd repetitions), as in
``benchmark_speed``: on a shared machine, two phases timed a minute apart differ by more than the env
layer costs.

    python -m baselines.benchmark_vector              # ~3-5 min on 2 cores
    python -m baselines.benchmark_vector --quick      # smoke run, ~20 s
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import gymnasium as gym
import mujoco
import mujoco.batch
import numpy as np

import omni_gym


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=list(omni_gym.ENV_IDS))
    p.add_argument("--wheel-models", nargs="+", default=["rollers", "ideal"])
    p.add_argument("--num-envs", nargs="+", type=int, default=[1, 8, 32, 128])
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="physics threads of native and raw")
    p.add_argument("--async-max", type=int, default=32, help="largest N run with AsyncVectorEnv")
    p.add_argument("--min-time", type=float, default=0.5, help="seconds per timed run")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--scaling-n", nargs="+", type=int, default=[32, 128], help="N of the thread-scaling table")
    p.add_argument("--quick", action="store_true", help="N = 1, 4; short runs (a smoke test)")
    args = p.parse_args(argv)
    if args.quick:
        args.num_envs, args.min_time, args.repeats, args.async_max, args.scaling_n = [1, 4], 0.05, 1, 2, [4]
    return args


def fixed_action(space: gym.spaces.Box) -> np.ndarray:
    a = np.zeros(space.shape, dtype=np.float32)
    a[..., 0] = 0.3
    a[..., 3:] = 0.05
    return a


def steps_for(step, min_time: float) -> int:
    """How many calls of ``step`` fill ``min_time`` seconds (from a 3-call calibration)."""
    t = time.perf_counter()
    for _ in range(3):
        step()
    per = (time.perf_counter() - t) / 3
    return max(3, int(min_time / max(per, 1e-9)))


def time_env(venv: gym.vector.VectorEnv, n: int, args) -> float:
    """Best env steps/s of ``repeats`` runs, each from a fresh reset."""
    action = fixed_action(venv.action_space)
    venv.reset(seed=0)
    k = steps_for(lambda: venv.step(action), args.min_time)
    best = 0.0
    for _ in range(args.repeats):
        venv.reset(seed=0)
        t = time.perf_counter()
        for _ in range(k):
            venv.step(action)
        best = max(best, n * k / (time.perf_counter() - t))
    return best


class NativeAndRaw:
    """The native env and a raw batch replaying the ctrl sequence it wrote, timed in turns.

    The raw batch (``mujoco.batch.Batch.step`` on the same model with the same threads) starts from the
    native env's reset state and is fed, step by step, the ctrl the native env wrote in a recorded run of
    the same length: the same trajectory's physics without the env layer. :meth:`native` and :meth:`raw`
    each time one run of ``k`` steps (the native one from a fresh reset), so that a caller can alternate
    them and compare each pair measured seconds apart, not two phases minutes apart.
    """

    def __init__(self, env_id: str, wheel_model: str, n: int, threads: int, args) -> None:
        self.n = n
        self.venv = venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                                        wheel_model=wheel_model, nthread=threads)
        u = venv.unwrapped
        self.action = action = fixed_action(venv.action_space)
        venv.reset(seed=0)
        self.k = k = steps_for(lambda: venv.step(action), args.min_time)
        venv.reset(seed=0)
        self.state0 = u.batch.state.copy()
        self.ctrls = np.empty((k, *u.core.physics.ctrl.shape))
        for i in range(k):
            venv.step(action)
            self.ctrls[i] = u.core.physics.ctrl
        self.batch = mujoco.batch.Batch(u.model, n, nthread=threads, persistent=True)
        self.frame_skip = u.frame_skip
        self.stage = int(mujoco.mjtStage.mjSTAGE_VEL if u.core.kinematics else mujoco.mjtStage.mjSTAGE_NONE)

    def native(self) -> float:
        """Env steps/s of one run of ``k`` native steps from a fresh reset."""
        venv, action = self.venv, self.action
        venv.reset(seed=0)
        t = time.perf_counter()
        for _ in range(self.k):
            venv.step(action)
        return self.n * self.k / (time.perf_counter() - t)

    def raw(self) -> float:
        """Env steps/s of the raw batch replaying the recorded ctrl sequence from the same state."""
        b, ctrl, ctrls, nstep, stage = self.batch, self.batch.bind("ctrl"), self.ctrls, self.frame_skip, self.stage
        b.reset()
        b.state[:] = self.state0
        b.forward()
        t = time.perf_counter()
        for i in range(self.k):
            ctrl[:] = ctrls[i]
            b.step(nstep=nstep, stage=stage)
        return self.n * self.k / (time.perf_counter() - t)

    def close(self) -> None:
        self.venv.close()


def interleaved(runs: list, repeats: int) -> list[list[float]]:
    """Each of ``runs`` (no-argument timers) ``repeats`` times, all of them once per repetition, the order
    reversed on odd repetitions → per run, its ``repeats`` figures."""
    out: list[list[float]] = [[] for _ in runs]
    for r in range(repeats):
        order = list(range(len(runs)))[:: -1 if r % 2 else 1]
        for j in order:
            out[j].append(runs[j]())
    return out


def kept(native: list[float], raw: list[float]) -> tuple[float, float]:
    """(median of the repetitions' native/raw, best native / best raw): the first pairs runs measured
    seconds apart; the second takes each at its least disturbed (other processes only slow a run down)."""
    return (statistics.median(a / b for a, b in zip(native, raw, strict=True)), max(native) / max(raw))


def time_baseline(env_id: str, wheel_model: str, n: int, args) -> float:
    """µs per sub-env of one batched baseline call."""
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", wheel_model=wheel_model)
    policy = omni_gym.make_baseline(venv)
    obs, _ = venv.reset(seed=0)
    k = steps_for(lambda: policy(obs), args.min_time / 2)
    t = time.perf_counter()
    for _ in range(k):
        policy(obs)
    venv.close()
    return (time.perf_counter() - t) / k / n * 1e6


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    print(f"# vector-env benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"mujoco {mujoco.__version__}, gymnasium {gym.__version__}, threads={args.threads}")
    print("\n| env | wheels | N | sync | async | native | raw batch | kept (native/raw) | best | native/async "
          "| baseline µs/env |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        short = env_id.split("/")[-1].replace("Youbot", "").replace("-v0", "")
        for wm in args.wheel_models:
            for n in args.num_envs:
                sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", wheel_model=wm)
                r_sync = time_env(sync, n, args)
                sync.close()
                r_async = float("nan")
                if n <= args.async_max:
                    asy = gym.make_vec(env_id, num_envs=n, vectorization_mode="async", wheel_model=wm)
                    r_async = time_env(asy, n, args)
                    asy.close()
                pair = NativeAndRaw(env_id, wm, n, args.threads, args)
                native, raw = interleaved([pair.native, pair.raw], args.repeats)
                pair.close()
                median_kept, best_kept = kept(native, raw)
                base_us = time_baseline(env_id, wm, n, args)
                a_txt = f"{r_async:,.0f}" if r_async == r_async else "–"
                ratio = f"{max(native) / r_async:.1f}×" if r_async == r_async else "–"
                print(f"| {short} | {wm} | {n} | {r_sync:,.0f} | {a_txt} | {max(native):,.0f} | {max(raw):,.0f} "
                      f"| {median_kept:.0%} | {best_kept:.0%} | {ratio} | {base_us:.1f} |", flush=True)

    print("\nThread scaling (env steps/s; × is the median of the repetitions' ratios, best × that of the "
          "fastest runs):\n")
    print(f"| env | wheels | N | native 1 thread | native {args.threads} threads | × | best × | raw 1 thread "
          f"| raw {args.threads} threads | × | best × |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        short = env_id.split("/")[-1].replace("Youbot", "").replace("-v0", "")
        for wm in args.wheel_models:
            for n in args.scaling_n:
                one, many = (NativeAndRaw(env_id, wm, n, t, args) for t in (1, args.threads))
                n1, n2, r1, r2 = interleaved([one.native, many.native, one.raw, many.raw], args.repeats)
                one.close()
                many.close()
                nx, rx = kept(n2, n1), kept(r2, r1)
                print(f"| {short} | {wm} | {n} | {max(n1):,.0f} | {max(n2):,.0f} | {nx[0]:.2f} | {nx[1]:.2f} "
                      f"| {max(r1):,.0f} | {max(r2):,.0f} | {rx[0]:.2f} | {rx[1]:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
