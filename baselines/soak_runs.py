"""Soak test of the scripts: short trainings, resumes, kills and evaluations in a loop, every run folder checked.

    python -m baselines.soak_runs --cycles 60 --out runs/soak_runs     # about 10 minutes on two cores
    python -m baselines.soak_runs --cycles 4 --out /tmp/soak           # smoke run

The companion of ``baselines.soak`` (the envs under random actions): here the scripts are used as a careless
user and a flaky machine would. Each cycle picks one of ``--folders`` run folders and one of:

- a **new run** (``--force`` over what is there), or a **resume** (``--resume``) when the folder has a run,
  of a tiny SAC or PPO config (the ideal plant, 1 s episodes, a checkpoint every 100 steps and an
  evaluation every 150);
- ended by **SIGKILL** at a random time (no handler runs), by **SIGINT** at a random time (train.py saves
  and exits 130), or left to finish;
- now and then an **evaluation** of a folder (``baselines.evaluate``, one short episode), itself killed at
  a random time half of the time.

After every cycle every folder is checked, and each failed check counts as a problem:

- ``config.yaml`` loads, and its run id is the one the folder had, unless the cycle replaced the run;
- every checkpoint with a manifest matches it (run id, sizes, SHA-256), and no file is half-written
  (temporary files of a killed write are the only leftovers allowed);
- the final ``policy.npz`` loads (``load_run``, the safe format) and its step count is ``train_info.json``'s;
- ``eval/evaluations.npz`` loads, its steps increase, and it holds every point it held after the last
  cycle on this run (resumes keep the history);
- a resume of a folder that has a whole checkpoint does not fail (exit 0, or 130 / killed as asked);
- ``results.json`` of an evaluation parses, and says ``complete`` only with every episode in it.

Prints a line per cycle and the counts; exits 1 if any problem was found.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=60, help="cycles of train / resume / kill (default 60)")
    p.add_argument("--folders", type=int, default=3, help="run folders the cycles share (default 3)")
    p.add_argument("--out", default="runs/soak_runs", help="working folder (emptied first)")
    p.add_argument("--seed", type=int, default=0, help="seeds the choices and the kill times")
    p.add_argument("--eval-prob", type=float, default=0.25, help="probability per cycle of an evaluation")
    p.add_argument("--steps", type=int, nargs=2, default=[300, 2000], metavar=("LOW", "HIGH"),
                   help="env steps a cycle trains (a new run), or trains on by (a resume), drawn in hundreds")
    return p.parse_args(argv)


def tiny_config(folder: Path, algo: str) -> Path:
    """A shipped config made tiny: the ideal plant, 1 s episodes, 16×16 networks, frequent checkpoints."""
    source = {"sac": "base_residual_sac.yaml", "ppo": "base_residual_ppo.yaml"}[algo]
    cfg = yaml.safe_load((REPO / "configs" / source).read_text())
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "wheel_model": "ideal", "episode_duration": 1.0}
    cfg.update(n_timesteps=100_000, eval_freq=150, eval_episodes=1, checkpoint_freq=100)
    cfg["policy_kwargs"] = {**cfg["policy_kwargs"], "net_arch": [16, 16]}
    if algo == "sac":
        cfg["hyperparams"] = {**cfg["hyperparams"], "buffer_size": 2000, "batch_size": 32}
    else:
        cfg["hyperparams"] = {**cfg["hyperparams"], "n_steps": 64, "batch_size": 32, "n_epochs": 2}
    path = folder / f"tiny_{algo}.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def run(cmd: list[str], kill: str, after: float) -> int:
    """Run ``cmd``; with ``kill`` ("SIGKILL" / "SIGINT"), send it after ``after`` s. Returns the exit code."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if kill != "none":
            try:
                proc.wait(timeout=after)
            except subprocess.TimeoutExpired:
                proc.send_signal(getattr(signal, kill))
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    run.last_stderr = err  # type: ignore[attr-defined]
    return proc.returncode


def check_folder(folder: Path, state: dict[str, Any], problems: list[str], cycle: int) -> None:
    """The checks of the module docstring on one run folder; ``state`` holds what the last cycle saw."""
    from baselines.common import load_run
    from baselines.config import load_train_config
    from baselines.train import _check_manifest

    def problem(text: str) -> None:
        problems.append(f"cycle {cycle}, {folder.name}: {text}")

    if not (folder / "config.yaml").is_file():
        return  # nothing written yet (a kill before the model was built)
    try:
        cfg = load_train_config(folder / "config.yaml")
    except Exception as err:  # noqa: BLE001 (anything is a problem here)
        problem(f"config.yaml does not load: {err}")
        return
    if state.get("run_id") not in (None, cfg.run_id) and not state.get("replaced"):
        problem(f"run id changed from {state['run_id']} to {cfg.run_id} without --force")
    if state.get("run_id") != cfg.run_id:
        state["evaluations"] = []
    state["run_id"] = cfg.run_id
    for manifest in sorted((folder / "checkpoints").glob("rl_model_*_steps.json")):
        why, _ = _check_manifest(manifest, cfg.run_id)
        if why is not None:
            problem(f"{manifest.name}: {why}")
    stray = [p for p in folder.rglob("*") if p.is_file() and ".tmp" not in p.name and p.stat().st_size == 0
             and p.name != ".lock"]
    if stray:
        problem(f"empty files: {[p.name for p in stray]}")
    if (folder / "policy.npz").is_file():
        try:
            loaded = load_run(folder)
            info = json.loads((folder / "train_info.json").read_text()) if (folder / "train_info.json").is_file() \
                else None
            if info is not None and info.get("run_id") == cfg.run_id and info["env_steps"] != loaded.num_timesteps:
                problem(f"policy.npz has {loaded.num_timesteps} steps, train_info.json {info['env_steps']}")
        except Exception as err:  # noqa: BLE001
            problem(f"the final policy does not load: {err}")
    record = folder / "eval" / "evaluations.npz"
    if record.is_file():
        try:
            with np.load(record) as f:
                steps = [int(t) for t in f["timesteps"]]
        except Exception as err:  # noqa: BLE001
            problem(f"evaluations.npz does not load: {err}")
            return
        if any(b <= a for a, b in zip(steps, steps[1:], strict=False)):
            problem(f"evaluations.npz steps do not increase: {steps}")
        if steps[: len(state["evaluations"])] != state["evaluations"]:
            problem(f"evaluations.npz lost history: had {state['evaluations']}, now {steps}")
        state["evaluations"] = steps


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    rng = np.random.default_rng(args.seed)
    configs = {algo: tiny_config(out, algo) for algo in ("sac", "ppo")}
    folders = [out / f"run{i}" for i in range(args.folders)]
    states: dict[Path, dict[str, Any]] = {f: {"run_id": None, "evaluations": []} for f in folders}
    algo_of: dict[Path, str] = {}
    problems: list[str] = []
    counts = {"new": 0, "resume": 0, "SIGKILL": 0, "SIGINT": 0, "finished": 0, "evaluations": 0}
    t0 = time.time()
    py = sys.executable
    for cycle in range(args.cycles):
        folder = folders[int(rng.integers(len(folders)))]
        has_run = (folder / "config.yaml").is_file()
        from baselines.train import _latest_checkpoint

        resumable = has_run and states[folder]["run_id"] is not None and _latest_checkpoint(
            folder, states[folder]["run_id"], quiet=True) is not None
        mode = "resume" if resumable and rng.random() < 0.6 else "new"
        algo = algo_of.get(folder, "sac") if mode == "resume" else ("sac" if rng.random() < 0.5 else "ppo")
        kill = str(rng.choice(["SIGKILL", "SIGINT", "none"], p=[0.45, 0.3, 0.25]))
        after = float(rng.uniform(3.0, 14.0))
        n_steps = int(rng.integers(args.steps[0] // 100, args.steps[1] // 100 + 1)) * 100 \
            + (states[folder].get("steps", 0) if mode == "resume" else 0)
        cmd = [py, "-m", "baselines.train", "--config", str(configs[algo]), "--out", str(folder), "--no-progress",
               "--n-timesteps", str(n_steps), "--resume" if mode == "resume" else "--force"]
        states[folder]["replaced"] = mode == "new"
        rc = run(cmd, kill, after)
        counts[mode] += 1
        ended = {-signal.SIGKILL: "SIGKILL", 130: "SIGINT", 0: "finished"}.get(rc)
        if ended is None:
            problems.append(f"cycle {cycle}, {folder.name}: train {mode} exited {rc}: "
                            f"{run.last_stderr.strip().splitlines()[-1] if run.last_stderr.strip() else ''}")
        else:
            counts[ended] += 1
        if mode == "new" and (folder / "config.yaml").is_file():
            algo_of[folder] = algo
        check_folder(folder, states[folder], problems, cycle)
        if (folder / "train_info.json").is_file():
            states[folder]["steps"] = json.loads((folder / "train_info.json").read_text())["env_steps"]
        line = f"cycle {cycle:3d} {folder.name} {mode:6s} {algo} {ended or rc} after ≤{after:4.1f} s"
        if rng.random() < args.eval_prob and (folder / "policy.npz").is_file():
            ev = out / "eval"
            kill_eval = "SIGKILL" if rng.random() < 0.5 else "none"
            rc = run([py, "-m", "baselines.evaluate", "--env", "omni_gym/YoubotBaseTracking-v0", "--policies",
                      "baseline", f"res:{folder}", "--episodes", "2", "--workers", "1", "--no-plots",
                      "--out", str(ev)], kill_eval, float(rng.uniform(2.0, 10.0)))
            counts["evaluations"] += 1
            if rc not in (0, -signal.SIGKILL):
                problems.append(f"cycle {cycle}: evaluate exited {rc}: {run.last_stderr.strip()[-300:]}")
            if (ev / "results.json").is_file():
                try:
                    data = json.loads((ev / "results.json").read_text())
                    if data["complete"] and len(data["episodes"]) != 4:
                        problems.append(f"cycle {cycle}: results.json complete with {len(data['episodes'])} of 4")
                except Exception as err:  # noqa: BLE001
                    problems.append(f"cycle {cycle}: results.json does not parse: {err}")
            shutil.rmtree(ev, ignore_errors=True)
            line += f"; evaluate {'killed' if rc == -signal.SIGKILL else rc}"
        print(line, flush=True)
    print(f"\n{args.cycles} cycles in {time.time() - t0:.0f} s: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    print(f"problems: {len(problems)}")
    for p in problems:
        print("  " + p)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
