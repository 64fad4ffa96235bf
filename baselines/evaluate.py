"""Evaluate the baseline against learned policies: policies × scenarios × seeds.

    python -m baselines.evaluate --env omni_gym/YoubotBaseTracking-v0 \\
        --policies baseline residual:omni_gym/pretrained/base_residual_sac scratch:runs/base_scratch_sac \\
        --scenarios nominal payload friction delay_noise all --episodes 20 --seed 0 --out runs/eval

The RMS and max errors leave out the first ``--skip`` seconds (2 s: the start transient, where the
reference leaves at 1 m/s from a robot at rest and every policy saturates the wheels);
``rms_position_error_full`` keeps them.

Per phase of the task (:func:`phase_labels`), each episode also reports the RMS and the median position
error: the vehicle's ``start`` (its first ``--skip`` seconds), ``lemniscate``, ``return`` and ``circle``;
the whole body's ``approach`` (the setpoint stage but its last 5 s), ``hold`` (those 5 s, at the setpoint)
and ``tracking``. Phases are over all their steps, ``--skip`` aside. Against the baseline, each learned
policy's episode is paired with the baseline's on the same seed: ``results.md`` gives the worst
episode's ratio of RMS errors and the share of episodes worse than the baseline.

Writes to ``--out``: ``results.json`` (one record per episode), ``results.md`` (means with 95 %
confidence intervals per policy and scenario, and the change against the baseline), ``error_<scenario>.png``
(position error over time, mean over episodes, per policy), ``bars.png`` (RMS position error per
scenario) and, with ``--video N``, ``videos/<policy>_<scenario>_seed<seed>.mp4``: the first N episodes of
each policy and scenario replayed headless with the reference path drawn (MUJOCO_GL=egl or osmesa on
a machine without a display). Evaluation seeds are ``EVAL_SEED_BASE + seed + i`` and never used for training.

A policy is ``baseline`` (the paper's controller), ``expert`` (the controller that the first learned
policy trained with an expert imitated: its config's ``wrapper_kwargs.expert``) or ``NAME:PATH`` with
PATH a folder written by ``baselines.train`` (model.zip, config.yaml, vecnormalize.pkl) or one of
its checkpoints (``RUN/checkpoints/rl_model_<N>_steps.zip``, with the normaliser saved with it). Learned
policies run in the env and wrapper settings of their own config; the baseline and the expert run in
those of the first learned policy (or the env's defaults, with ``--env-kwargs``), so every policy meets
the same task.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.common import (
    EVAL_SEED_BASE,
    acting_wrapper_kwargs,
    finished_evaluation,
    load_run,
    make_env,
    run_files,
    write_json,
)
from omni_gym.config import ConfigError, load_scenario
from omni_gym.control import make_baseline
from omni_gym.rollout import run_episode as _rollout

_T975 = (float("nan"), 12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
         2.052, 2.048, 2.045, 2.042)
"""Student-t 97.5 % quantiles by degrees of freedom (index), for 95 % confidence intervals."""
SUBSAMPLE = 10  # keep every 10th step of the error traces (10 Hz at the default 10 ms control period)
HOLD_SECONDS = 5.0
"""The whole body's ``hold`` phase: the last seconds of its setpoint stage."""
PHASES = {"omni_gym/YoubotBaseTracking-v0": ("start", "lemniscate", "return", "circle"),
          "omni_gym/YoubotWholeBodyTracking-v0": ("approach", "hold", "tracking")}
"""The phases of each task on the paper's reference, in order (:func:`phase_labels`)."""
OTHER_REFERENCE_PHASES = ("start", "tracking")
"""The phases on any other reference (``info["stage"]`` 0): the first ``--skip`` seconds, then the rest."""


def phase_labels(env_id: str, t: np.ndarray, stage: np.ndarray, skip: float,
                 regulation_end: float | None = None) -> np.ndarray:
    """The phase of every step of an episode, from its times and the task's ``info["stage"]``.

    Vehicle: stage 1, 2, 3 are ``lemniscate``, ``return`` (regulation to the origin) and ``circle``; the
    first ``skip`` seconds are ``start`` (the catch-up transient). Whole body: stage 1 is ``approach``
    but for its last ``HOLD_SECONDS`` before ``regulation_end`` (the task's end of the setpoint stage;
    None: the last stage-1 step of the episode), which are ``hold``; stage 2 is ``tracking``. An episode
    that ends early (diverged) has no ``hold`` unless it reached those seconds."""
    if env_id not in PHASES:
        raise ValueError(f"no phases for {env_id!r}; known: {', '.join(PHASES)}")
    stage = np.asarray(stage, dtype=int)
    if stage.size and (stage == 0).all():  # a reference other than the paper's
        labels = np.full(stage.size, "tracking", dtype=object)
        labels[t <= skip] = "start"
        return labels
    if "WholeBody" in env_id:
        labels = np.where(stage == 1, "approach", "tracking").astype(object)
        one = stage == 1
        if one.any():
            end = t[one].max() if regulation_end is None else regulation_end
            labels[one & (t > end - HOLD_SECONDS)] = "hold"
        return labels
    labels = np.array(["lemniscate", "return", "circle"], dtype=object)[np.clip(stage, 1, 3) - 1]
    labels[t <= skip] = "start"
    return labels


def episode_metrics(env_id: str, t: np.ndarray, stage: np.ndarray, pos: np.ndarray, ori: np.ndarray,
                    skip: float, regulation_end: float | None = None) -> dict[str, Any]:
    """The error metrics of one episode from its per-step traces (see the module docstring)."""
    after = t > skip
    if not after.any():
        after[:] = True
    labels = phase_labels(env_id, t, stage, skip, regulation_end)
    rms, median = {}, {}
    for name in OTHER_REFERENCE_PHASES if np.size(stage) and (np.asarray(stage) == 0).all() else PHASES[env_id]:
        rows = labels == name
        rms[name] = float(np.sqrt(np.mean(pos[rows] ** 2))) if rows.any() else None
        median[name] = float(np.median(pos[rows])) if rows.any() else None
    return {
        "rms_position_error": float(np.sqrt(np.mean(pos[after] ** 2))),
        "max_position_error": float(pos[after].max()),
        "rms_orientation_error": float(np.sqrt(np.mean(ori[after] ** 2))),
        "rms_position_error_full": float(np.sqrt(np.mean(pos**2))),
        "phase_rms_position_error": rms,
        "phase_median_position_error": median,
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True, help="environment id")
    p.add_argument("--policies", nargs="+", default=["baseline"],
                   help="baseline, expert (a learned policy's imitation expert) and/or NAME:PATH, PATH a run "
                        "folder or a checkpoint (RUN/checkpoints/rl_model_<N>_steps.zip). A policy loads from "
                        "its safe files (policy.npz, normalizer.npz), which cannot run code; one that has "
                        "only SB3's pickles (model.zip, vecnormalize.pkl) needs --trust")
    p.add_argument("--trust", action="store_true",
                   help="load policies that exist only in SB3's pickled format: unpickling runs any code the "
                        "files carry, so only for folders from a source you trust")
    p.add_argument("--reference", default=None, metavar="NAME|MODULE:ATTR",
                   help="the reference every policy follows: a built-in name (omni_gym.reference_families: paper, "
                        "and the random families, drawn from each episode's seed) or a user reference by import "
                        "path (an object with at(t), or a class to instantiate); default: each policy's own")
    p.add_argument("--scenarios", nargs="+", default=["nominal"], help="scenario names (omni_gym/scenarios)")
    p.add_argument("--episodes", type=int, default=5, help="episodes per policy and scenario")
    p.add_argument("--seed", type=int, default=0, help="first evaluation seed offset")
    p.add_argument("--out", default="runs/eval", help="output folder")
    p.add_argument("--env-kwargs", default="{}", help="JSON env kwargs when no learned policy sets them")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="parallel processes")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--skip", type=float, default=2.0,
                   help="seconds at the episode start left out of the RMS/max metrics (the start transient)")
    p.add_argument("--video", type=int, default=0, metavar="N",
                   help="record the first N episodes (at most --episodes) per policy and scenario as MP4 "
                        "into <out>/videos/")
    return p.parse_args(argv)


def resolve_reference(spec: str | None) -> Any:
    """``--reference``: None, a built-in name (kept as it is), or MODULE:ATTR imported (a class or a factory
    without ``at`` is called once). Raises ConfigError naming what cannot be imported."""
    if spec is None or ":" not in spec:
        return spec
    import importlib

    module, _, attr = spec.partition(":")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"--reference {spec}: cannot import it ({err})") from None
    if isinstance(obj, type) or (not callable(getattr(obj, "at", None)) and callable(obj)):
        obj = obj()  # a class, or a factory
    return obj


def check_env(env_id: str, env_kwargs: dict[str, Any], scenario: str) -> None:
    """Build ``env_id`` with ``env_kwargs`` under ``scenario`` once, before the episodes run: a bad
    argument, or one that the scenario sets too, fails here by name (ConfigError) instead of in a worker."""
    mismatch = load_scenario(scenario, env_id)
    clash = sorted(set(env_kwargs) & set(mismatch))
    if clash:
        raise ConfigError(f"--env-kwargs {clash} are also set by scenario {scenario!r}; drop them from one")
    try:
        gym.make(env_id, **env_kwargs, **mismatch).close()
    except (TypeError, ValueError, gym.error.Error) as err:
        raise ConfigError(f"--env {env_id} with --env-kwargs {env_kwargs} and scenario {scenario!r}: {err}") from None


def load_learned(name: str, path: str, env_id: str, env_kwargs: dict[str, Any] | None,
                 trust: bool = False) -> tuple[Any, dict[str, Any]]:
    """Load a learned policy before any episode runs (a bad model file fails early, by name) and check it
    was trained on ``env_id``. Returns the run and the env kwargs every policy meets: the first learned
    policy's (``env_kwargs`` None), with a warning when this one was trained with others."""
    run = load_run(path, trust=trust)
    if run.config.env_id != env_id:
        raise ConfigError(f"policy {name}: trained on {run.config.env_id}, not {env_id}")
    if env_kwargs is None:
        return run, run.config.env_kwargs
    if env_kwargs != run.config.env_kwargs:
        print(f"warning: {name} was trained with env kwargs {run.config.env_kwargs}; "
              f"the baseline runs with {env_kwargs}", file=sys.stderr)
    return run, env_kwargs


def policy_env(job: dict[str, Any], render_mode: str | None = None) -> tuple[Any, Any]:
    """The env stack and the act(obs) of a job's policy. The baseline is the residual wrapper with α = 0
    in the same stack; the expert (``job["expert"]``) is that wrapper with the expert as its baseline."""
    extra = {"render_mode": render_mode} if render_mode else {}
    if job.get("reference") is not None:  # the same reference for every policy (a user one imported here)
        extra["reference"] = resolve_reference(job["reference"])
    scenario = job.get("mismatch", job["scenario"])  # resolved mismatch arguments, or a scenario name
    if job["path"] is None:
        env = make_env(job["env_id"], {**job["env_kwargs"], **extra}, scenario, True,
                       {"alpha": 0.0, "append_baseline_action": False}, monitor=False)
        if job.get("expert") is not None:
            env.baseline = make_baseline(env, **job["expert"])

        def act(obs, env=env):
            return np.zeros(env.action_space.shape, np.float32)
        return env, act
    run = _load_run_cached(str(job["path"]), bool(job.get("trust", False)))
    env = make_env(job["env_id"], {**run.config.env_kwargs, **extra}, scenario, run.config.residual,
                   acting_wrapper_kwargs(run.config.wrapper_kwargs), monitor=False)
    return env, run.predict


def _load_run_cached(path: str, trust: bool) -> Any:
    """:func:`load_run`, once per policy file and worker process (a job only reads the model); a model
    file written anew (another modification time) loads again."""
    f = run_files(path)
    stamps = tuple((p.stat().st_mtime_ns, p.stat().st_size, p.stat().st_ino) if p.is_file() else None
                   for p in (f.policy, f.normalizer, f.model, f.vecnormalize, f.folder / "config.yaml"))
    return _load_run_stamped(str(Path(path).resolve()), stamps, trust)


@functools.lru_cache(maxsize=8)
def _load_run_stamped(path: str, stamps: tuple, trust: bool) -> Any:
    return load_run(path, trust=trust)


def run_episode(job: dict[str, Any]) -> dict[str, Any]:
    """One episode of one policy in one scenario (runs in a worker process)."""
    import torch

    torch.set_num_threads(1)
    name, scenario, seed = job["policy"], job["scenario"], job["seed"]
    env, act = policy_env(job)
    ep = _rollout(env, act, seed=seed, record=("position_error", "orientation_error", "clipped_action",
                                                  "action_clipped", "time", "stage", "residual_authority"),
                     defaults={"residual_authority": 1.0})
    regulation_end = getattr(getattr(env.unwrapped, "task", None), "regulation_end", None)  # whole body
    env.close()
    pos, ori, t = ep["position_error"], ep["orientation_error"], ep["time"].tolist()
    effort = [float(a @ a) / a.size for a in ep["clipped_action"].astype(float)]
    return {
        "policy": name, "scenario": scenario, "seed": seed,
        **episode_metrics(job["env_id"], ep["time"], ep["stage"], pos, ori, job["skip"], regulation_end),
        "mean_authority": float(np.mean(ep["residual_authority"])) if job["path"] is not None else None,
        "effort": float(np.mean(effort)),
        "clipped_fraction": int(ep["action_clipped"].sum()) / ep.steps,
        "diverged": bool(ep.last_info.get("diverged", False)),
        "steps": ep.steps,
        "trace_time": t[SUBSAMPLE - 1::SUBSAMPLE],
        "trace_position_error": pos[SUBSAMPLE - 1::SUBSAMPLE].tolist(),
    }


def mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t)."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n < 2:
        return float(x.mean()), float("nan")
    t = _T975[n - 1] if n - 1 < len(_T975) else 1.960
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(n))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.video < 0:
        print(f"error: --video must be a number of episodes ≥ 0, got {args.video}", file=sys.stderr)
        return 2
    if args.video:
        from omni_gym.video import check_render_backend

        try:
            check_render_backend(mp4=True)  # fail now, not after the whole evaluation
        except RuntimeError as err:
            print(f"error: --video: {err}", file=sys.stderr)
            return 2
    if args.episodes < 1:
        print(f"error: --episodes must be ≥ 1, got {args.episodes}", file=sys.stderr)
        return 2
    if args.workers < 1:
        print(f"error: --workers must be ≥ 1, got {args.workers}", file=sys.stderr)
        return 2
    if len(set(args.scenarios)) != len(args.scenarios):
        dup = sorted({s for s in args.scenarios if args.scenarios.count(s) > 1})
        print(f"error: --scenarios repeats {dup}: the same seeds would count twice", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:  # writable, tested by writing: before any episode runs
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        print(f"error: --out {out}: cannot write there ({err.strerror or err})", file=sys.stderr)
        return 2

    # --- policies and the shared env settings -----------------------------------------------
    policies: list[tuple[str, str | None]] = []
    env_kwargs: dict[str, Any] | None = None
    expert: dict[str, Any] | None = None
    try:
        for spec in args.policies:
            if spec in ("baseline", "expert"):
                if (spec, None) in policies:
                    raise ConfigError(f"policy {spec!r} is given twice")
                policies.append((spec, None))
                continue
            if ":" not in spec:
                raise ConfigError(f"policy {spec!r}: expected 'baseline', 'expert' or NAME:PATH")
            name, path = spec.split(":", 1)
            if name in ("baseline", "expert") or not name:
                raise ConfigError(f"policy {spec!r}: {name!r} is reserved for the paper's controller and the "
                                  "imitation expert; name a learned policy otherwise (NAME:PATH)")
            if name in [n for n, _ in policies]:
                raise ConfigError(f"policy {spec!r}: the name {name!r} is given twice; each policy needs its own")
            run, env_kwargs = load_learned(name, path, args.env, env_kwargs, args.trust)
            policies.append((name, path))
            if expert is None:
                expert = run.config.wrapper_kwargs.get("expert")
        if ("expert", None) in policies and expert is None:
            raise ConfigError("policy 'expert': none of the learned policies was trained with an expert "
                              "(wrapper_kwargs.expert in its config)")
        if env_kwargs is None:
            env_kwargs = json.loads(args.env_kwargs)
            if not isinstance(env_kwargs, dict):
                raise ConfigError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
        reference = resolve_reference(args.reference)
        for s in args.scenarios:
            check_env(args.env, {**env_kwargs, **({} if reference is None else {"reference": reference})}, s)
    except (ConfigError, json.JSONDecodeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    jobs = [{"policy": name, "path": path, "scenario": s, "seed": EVAL_SEED_BASE + args.seed + i,
             "env_id": args.env, "env_kwargs": env_kwargs, "skip": args.skip,
             "expert": expert if name == "expert" and path is None else None, "trust": args.trust,
             "reference": args.reference}
            for s in args.scenarios for name, path in policies for i in range(args.episodes)]
    print(f"{len(jobs)} episodes ({len(policies)} policies × {len(args.scenarios)} scenarios × "
          f"{args.episodes} seeds) on {args.workers} worker(s)")
    t0 = time.time()
    records: list[dict[str, Any]] = []

    def save(complete: bool) -> None:  # as episodes finish: an interruption keeps what was done
        write_json(out / "results.json", {"env": args.env, "env_kwargs": env_kwargs, "reference": args.reference,
                                          "episodes": records,
                                          "complete": complete, "wall_time_s": round(time.time() - t0, 1)})

    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            for record in pool.map(run_episode, jobs):
                records.append(record)
                save(False)
    else:
        for job in jobs:
            records.append(run_episode(job))
            save(False)
    wall = time.time() - t0

    # --- results -----------------------------------------------------------------------------
    save(True)
    table = results_table(records, [p for p, _ in policies], args.scenarios)
    (out / "results.md").write_text(table)
    print(table)
    print(f"wall time {wall:.0f} s → {out}")
    if not args.no_plots:
        try:
            plot(records, [p for p, _ in policies], args.scenarios, out)
        except Exception as err:  # the results are written and printed: a figure must not lose them
            print(f"warning: the plots failed ({type(err).__name__}: {err}); results.json and results.md are "
                  "written", file=sys.stderr)
    if args.video:
        record_videos(jobs, args.video, out / "videos")
    return 0


def record_videos(jobs: list[dict[str, Any]], n: int, folder: Path) -> list[Path]:
    """MP4s of the first ``n`` episodes of each policy and scenario: the same seeds, so the same episodes
    as in the metrics, replayed with ``render_mode="rgb_array"`` and the reference path drawn."""
    from omni_gym.video import record_video

    written: list[Path] = []
    counts: dict[tuple[str, str], int] = {}
    t0 = time.time()
    for job in jobs:
        key = (job["policy"], job["scenario"])
        counts[key] = counts.get(key, 0) + 1
        if counts[key] > n:
            continue
        env, act = policy_env(job, render_mode="rgb_array")
        name = "".join(c if c.isalnum() or c in "-_." else "_" for c in job["policy"])
        video = record_video(env, act, folder / f"{name}_{job['scenario']}_seed{job['seed']}.mp4", seed=job["seed"])
        env.close()
        written.append(video.path)
        print(f"video: {video.path} ({video.frames} frames, {video.fps:g} fps)")
    print(f"{len(written)} video(s) in {time.time() - t0:.0f} s → {folder}")
    return written


def versus_baseline(rs: list[dict[str, Any]], base: list[dict[str, Any]],
                    metric: str = "rms_position_error") -> dict[str, float] | None:
    """A policy's episodes against the baseline's of the same group (scenario, or factor value), paired
    by seed: the change of the mean, the worst episode's ratio and the share of episodes worse than the
    baseline on their seed. None without baseline episodes on the same seeds."""
    by_seed = {r["seed"]: r[metric] for r in base if r.get(metric) is not None}
    pairs = [(r[metric], by_seed[r["seed"]]) for r in rs if r["seed"] in by_seed and r.get(metric) is not None]
    if not pairs:
        return None
    mine, theirs = np.array(pairs).T
    ratios = mine / np.maximum(theirs, 1e-12)
    return {"change": float(mine.mean() / max(theirs.mean(), 1e-12) - 1), "worst_ratio": float(ratios.max()),
            "share_worse": float(np.mean(ratios > 1.0)), "episodes": len(pairs)}


def results_table(records: list[dict[str, Any]], policies: list[str], scenarios: list[str]) -> str:
    """Markdown: mean ± 95 % CI per policy and scenario, and against the baseline the change of the mean
    RMS error, the worst episode's ratio and the share of episodes worse (paired by seed); then the RMS
    error per phase of the task."""
    metrics = ("rms_position_error", "max_position_error", "rms_orientation_error", "effort", "clipped_fraction")
    lines = ["| scenario | policy | episodes | RMS pos. error (m) | max pos. error (m) | RMS orient. error (rad) "
             "| effort | clipped | vs baseline | worst episode / baseline | episodes worse |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in scenarios:
        base = [r for r in records if r["scenario"] == s and r["policy"] == "baseline"]
        for p in policies:
            rs = [r for r in records if r["scenario"] == s and r["policy"] == p]
            if not rs:
                continue
            cells = []
            for m in metrics:
                mean, ci = mean_ci([r[m] for r in rs])
                cells.append(f"{mean:.4g} ± {ci:.2g}" if math.isfinite(ci) else f"{mean:.4g}")
            vs = versus_baseline(rs, base) if p != "baseline" else None
            change = ("—", "—", "—") if vs is None else (
                f"{100 * vs['change']:+.1f} %", f"{vs['worst_ratio']:.2f}", f"{100 * vs['share_worse']:.0f} %")
            diverged = sum(r["diverged"] for r in rs)
            name = p + (f" ({diverged} diverged)" if diverged else "")
            lines.append(f"| {s} | {name} | {len(rs)} | " + " | ".join(cells) + " | " + " | ".join(change) + " |")
    phases = phases_of(records)
    if phases:
        lines += ["", "RMS position error by phase (m; mean over episodes; median over the hold phase in brackets"
                  " where there is one):", "",
                  "| scenario | policy | " + " | ".join(phases) + " |", "|---|---|" + "---|" * len(phases)]
        for s in scenarios:
            for p in policies:
                rs = [r for r in records if r["scenario"] == s and r["policy"] == p]
                if rs:
                    lines.append(f"| {s} | {p} | " + " | ".join(_phase_cell(rs, ph) for ph in phases) + " |")
    return "\n".join(lines) + "\n"


def phases_of(records: list[dict[str, Any]]) -> list[str]:
    """The phases that occur in any of the records, in the task's order."""
    seen: list[str] = []
    for r in records:
        for ph, v in r.get("phase_rms_position_error", {}).items():
            if v is not None and ph not in seen:
                seen.append(ph)
    order = list(dict.fromkeys(ph for phases in (*PHASES.values(), OTHER_REFERENCE_PHASES) for ph in phases))
    return sorted(seen, key=order.index)


def _phase_cell(rs: list[dict[str, Any]], phase: str) -> str:
    vals = [r["phase_rms_position_error"].get(phase) for r in rs]
    vals = [v for v in vals if v is not None]
    if not vals:
        return "—"
    cell = f"{np.mean(vals):.4g}"
    medians = [r["phase_median_position_error"].get(phase) for r in rs]
    medians = [m for m in medians if m is not None]
    if phase == "hold" and medians:
        cell += f" ({np.median(medians):.3g})"
    return cell


def plot(records: list[dict[str, Any]], policies: list[str], scenarios: list[str], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for s in scenarios:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for p in policies:
            rs = [r for r in records if r["scenario"] == s and r["policy"] == p]
            if not rs:
                continue
            n = min(len(r["trace_position_error"]) for r in rs)
            err = np.mean([r["trace_position_error"][:n] for r in rs], axis=0)
            ax.semilogy(rs[0]["trace_time"][:n], err, label=p)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("position error (m), mean over episodes")
        ax.set_title(f"scenario: {s}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"error_{s}.png", dpi=110)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    width = 0.8 / max(len(policies), 1)
    means = []
    for k, p in enumerate(policies):
        stats = [mean_ci([r["rms_position_error"] for r in records if r["scenario"] == s and r["policy"] == p])
                 for s in scenarios]
        means += [m for m, _ in stats if math.isfinite(m) and m > 0]
        ax.bar(np.arange(len(scenarios)) + k * width, [m for m, _ in stats], width,
               yerr=[c if math.isfinite(c) else 0 for _, c in stats], label=p, capsize=3)
    if means and max(means) > 20 * min(means):  # e.g. a from-scratch policy metres off: keep the others visible
        ax.set_yscale("log")
    ax.set_xticks(np.arange(len(scenarios)) + width * (len(policies) - 1) / 2, scenarios)
    ax.set_ylabel("RMS position error (m)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "bars.png", dpi=110)
    plt.close(fig)


def evaluated(out: str | Path, argv: list[str]) -> dict[str, Any]:
    """The results of ``baselines.evaluate ARGV --out OUT``, run only if ``out`` holds no finished
    evaluation (for scripts that resume); RuntimeError if the evaluation fails."""
    results = finished_evaluation(out)
    if results is None:
        if code := main([*argv, "--out", str(out)]):
            raise RuntimeError(f"baselines.evaluate {' '.join(argv)} --out {out} failed (exit {code})")
        results = finished_evaluation(out)
    return results


if __name__ == "__main__":
    raise SystemExit(main())
