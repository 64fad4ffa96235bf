"""Seeds and grids of training runs on Ray Tune, each trial judged on held-out seeds.

    python -m baselines.sweep --config configs/base_residual_ppo_errors.yaml \\
        --config configs/base_residual_ppo_errors_all.yaml --seeds 0 1 2 --out runs/sweep_vehicle
    python -m baselines.sweep --config configs/base_residual_ppo_errors.yaml --seeds 0 1 2 \\
        --grid hyperparams.learning_rate=3e-4,1e-3 --n-timesteps 200000 --out runs/sweep_lr

A **trial** is one grid point and one seed: ``baselines.train`` runs each ``--config`` in turn (a recipe of
stages: a stage after the first starts from the one before it, its ``init_from`` replaced by that run),
each config with the point's values and ``seed`` set; then ``baselines.evaluate`` runs the baseline and the
last stage's policy on the held-out seeds (``EVAL_SEED_BASE + --eval-seed``, never used by training) in
``--scenarios``. Its result is the change of the RMS position error against the baseline (%), per
scenario and over them (the mean of the per-scenario changes). Each trial is its own processes, and its
folder is ``OUT/trials/<point>_seed<S>/`` (the run folders ``stage<k>/`` and ``eval/``).

The sweep writes ``OUT/summary.json`` and ``OUT/summary.md``: per grid point, the mean over seeds and its
95 % interval (Student t) of the change, per scenario and over them, and the best point (the lowest mean
change). ``OUT/tune/`` is Tune's experiment: running the same command again resumes it (finished trials
are not rerun; a trial cut short restarts, resuming its training from the last whole checkpoint).

CPU budget: each trial is one training process whose physics (the native batched env) and torch each run
on ``--threads`` threads (default 1), and it takes ``--cpus-per-trial`` CPUs (default: ``--threads``);
Tune runs as many trials at once as the cluster's CPUs allow (fewer CPUs per trial than threads
oversubscribes the cores). Local by default: a Ray instance on this machine's cores (``--num-cpus``, default
all of them). ``--address HOST:PORT`` (or ``auto``) joins a running cluster instead; ``OUT`` must then be
a folder that every node sees (a shared file system), as each trial writes its run there.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from baselines.common import finished_evaluation, write_json
from baselines.config import TrainConfig
from omni_gym.config import ConfigError, load_scenario, load_yaml, parse_yaml_value

T975 = (float("nan"), 12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042)
"""Student-t 97.5 % quantiles by degrees of freedom (index); 1.96 beyond 30."""
SCENARIOS = ("nominal", "payload", "friction", "delay_noise", "all")


# ----------------------------------------------------------------------------- arguments
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", action="append", required=True, metavar="CONFIG",
                   help="training config YAML; give it again for each further stage of a recipe")
    p.add_argument("--seeds", type=int, nargs="+", required=True, help="training seeds (one trial each per point)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="a config key (dotted: hyperparams.learning_rate) and its values; points are all combinations")
    p.add_argument("--n-timesteps", type=int, default=None, metavar="N",
                   help="the last stage's n_timesteps; earlier stages keep their share of it")
    p.add_argument("--out", required=True, help="sweep folder (the same folder again resumes)")
    p.add_argument("--address", default=None, help="a running Ray cluster (HOST:PORT or auto); default: a local one")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=None,
                   help="CPUs each trial takes (default: --threads)")
    p.add_argument("--threads", type=int, default=1, help="torch and physics threads of each training (default 1)")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), help="held-out evaluation scenarios")
    p.add_argument("--eval-episodes", type=int, default=10, help="held-out episodes per scenario (default 10)")
    p.add_argument("--eval-seed", type=int, default=100,
                   help="held-out seed offset of baselines.evaluate (default 100)")
    args = p.parse_args(argv)
    for name in ("eval_episodes", "threads"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.cpus_per_trial is None:
        args.cpus_per_trial = float(args.threads)
    if args.cpus_per_trial <= 0:
        p.error("--cpus-per-trial must be positive")
    if args.n_timesteps is not None and args.n_timesteps < 1:
        p.error("--n-timesteps must be at least 1")
    if len(set(args.seeds)) != len(args.seeds):
        p.error(f"--seeds has a seed twice: {args.seeds}")
    return args


def parse_grid(items: list[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2`` items → {KEY: [V1, V2]} (values read as YAML scalars: 1e-3 a number, true a bool)."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key or not values:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,...")
        if key in grid:
            raise ConfigError(f"--grid names {key!r} twice")
        if key in ("seed", "init_from", "run_id"):
            raise ConfigError(f"--grid {key}: the sweep sets it (seeds with --seeds)")
        grid[key] = [parse_yaml_value(v) for v in values.split(",")]
    return grid


def set_key(config: dict[str, Any], dotted: str, value: Any) -> None:
    """``config[a][b] = value`` for ``dotted`` = "a.b" (missing dicts are created)."""
    *parents, last = dotted.split(".")
    node = config
    for k in parents:
        node = node.setdefault(k, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--grid {dotted}: {k!r} is not a mapping in the config")
    node[last] = value


def point_name(point: dict[str, Any]) -> str:
    """A folder-safe name of a grid point ("default" for none)."""
    if not point:
        return "default"
    text = "_".join(f"{k.split('.')[-1]}={v}" for k, v in point.items())
    return "".join(c if c.isalnum() or c in "=._-" else "-" for c in text)


def stage_configs(paths: list[str], point: dict[str, Any], seed: int, n_timesteps: int | None) -> list[dict]:
    """The configs of one trial's stages as dicts, each checked (a bad one fails before any trial runs)."""
    raw = [load_yaml(p) for p in paths]
    last = raw[-1].get("n_timesteps", 100_000)
    out = []
    for k, (path, data) in enumerate(zip(paths, raw, strict=True)):
        data = copy.deepcopy(data)
        for key, value in point.items():
            set_key(data, key, value)
        data["seed"] = seed
        data.pop("run_id", None)
        if k:
            data["init_from"] = "<the previous stage>"  # replaced by the trial, once that stage has run
        elif "init_from" in data:
            raise ConfigError(f"{path}: the first stage of a sweep cannot have init_from")
        if n_timesteps is not None:
            data["n_timesteps"] = max(1, round(data.get("n_timesteps", 100_000) * n_timesteps / last))
        check = {key: value for key, value in data.items() if key != "init_from"}
        TrainConfig.from_dict(check, source=f"{path} at {point_name(point)}, seed {seed}")
        out.append(data)
    return out


# ----------------------------------------------------------------------------- one trial
def check_same_sweep(out: Path, specs: list[dict[str, Any]]) -> None:
    """A sweep folder holds one sweep: the first run writes its trials to ``OUT/sweep.json``; a later run
    into the folder (a resume) must ask for the same trials, or it is refused before anything changes."""
    record = out / "sweep.json"
    wanted = [{k: v for k, v in spec.items() if k != "workdir"} for spec in specs]
    if record.is_file():
        saved = json.loads(record.read_text())
        if saved != json.loads(json.dumps(wanted)):
            raise ConfigError(f"{out} holds another sweep (its trials differ from these: configs, seeds, grid, "
                              f"steps or evaluation); use a new --out, or the same arguments to resume it")
    elif out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out} is not empty and holds no sweep; use a new --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_json(record, wanted)


def _python(args: list[str], log: Path, threads: int, workdir: str) -> None:
    """``python ARGS`` in the repository root ``workdir`` (where ``baselines`` is), its output to ``log``."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "PYTHONPATH": os.pathsep.join(p for p in (workdir, os.environ.get("PYTHONPATH")) if p)}
    with open(log, "a", encoding="utf-8") as f:
        f.write(f"$ {' '.join(args)}\n")
        f.flush()
        result = subprocess.run([sys.executable, *args], stdout=f, stderr=subprocess.STDOUT, env=env, cwd=workdir)
    if result.returncode:
        raise RuntimeError(f"{' '.join(args[:3])} failed (exit {result.returncode}); see {log}")


def _has_run(folder: Path) -> bool:
    return (folder / "config.yaml").is_file()


def run_trial(spec: dict[str, Any]) -> dict[str, Any]:
    """Train the stages and evaluate the last one on the held-out seeds; the result's metrics."""
    folder = Path(spec["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "trial.log"
    previous = None
    for k, data in enumerate(spec["stages"], start=1):
        run = folder / f"stage{k}"
        data = dict(data)
        if previous is not None:
            data["init_from"] = str(previous)
        config = folder / f"stage{k}.yaml"
        config.write_text(json.dumps(data))  # JSON is YAML
        done = run / "train_info.json"
        if not done.is_file():
            again = ["--resume"] if _has_run(run) and any((run / "checkpoints").glob("*.json")) else ["--force"]
            _python(["-m", "baselines.train", "--config", str(config), "--out", str(run), "--no-progress",
                     "--threads", str(spec["threads"]), "--physics-threads", str(spec["threads"]), *again],
                    log, spec["threads"], spec["workdir"])
        previous = run
    if finished_evaluation(folder / "eval") is None:
        _python(["-m", "baselines.evaluate", "--env", spec["env_id"], "--policies", "baseline", f"trained:{previous}",
                 "--scenarios", *spec["scenarios"], "--episodes", str(spec["eval_episodes"]), "--seed",
                 str(spec["eval_seed"]), "--out", str(folder / "eval"), "--workers", "1", "--no-plots"],
                log, spec["threads"], spec["workdir"])
    return trial_metrics(finished_evaluation(folder / "eval"), spec["scenarios"])


def trial_metrics(results: dict[str, Any], scenarios: list[str]) -> dict[str, float]:
    """Per scenario, the change (%) of the mean RMS position error against the baseline; and their mean."""
    metrics: dict[str, float] = {}
    for sc in scenarios:
        err = {p: [e["rms_position_error"] for e in results["episodes"] if e["policy"] == p and e["scenario"] == sc]
               for p in ("baseline", "trained")}
        base, trained = sum(err["baseline"]) / len(err["baseline"]), sum(err["trained"]) / len(err["trained"])
        metrics[f"change_{sc}"] = 100.0 * (trained / base - 1.0)
    metrics["change"] = sum(metrics[f"change_{sc}"] for sc in scenarios) / len(scenarios)
    return metrics


def trainable(config: dict[str, Any]) -> None:
    """Tune's function trainable: one trial (its spec in ``config``), reported once."""
    import ray
    from ray import tune

    started = time.time()
    metrics = run_trial(config["spec"])
    tune.report({**metrics, "point": config["spec"]["point_name"], "seed": config["spec"]["seed"],
                 "node_id": ray.get_runtime_context().get_node_id(), "wall_s": time.time() - started})


# ----------------------------------------------------------------------------- summary
def interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % interval (Student t; NaN for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    t = T975[n - 1] if n - 1 < len(T975) else 1.96
    return mean, t * sd / math.sqrt(n)


def summarize(trials: list[dict[str, Any]], scenarios: list[str], points: dict[str, dict[str, Any]]) -> dict[str, Any]:
    summary: dict[str, Any] = {"scenarios": scenarios, "points": []}
    for name, point in points.items():
        rows = sorted((t for t in trials if t["point"] == name), key=lambda t: t["seed"])
        if not rows:
            continue
        entry = {"point": name, "values": point, "seeds": [t["seed"] for t in rows], "per_seed": rows}
        for key in ["change", *(f"change_{sc}" for sc in scenarios)]:
            mean, half = interval([t[key] for t in rows])
            entry[key] = {"mean": mean, "ci95": half}
        summary["points"].append(entry)
    if summary["points"]:
        summary["best"] = min(summary["points"], key=lambda e: e["change"]["mean"])["point"]
    return summary


def summary_markdown(summary: dict[str, Any], command: str) -> str:
    sc = summary["scenarios"]
    lines = ["# Sweep summary", "", f"`{command}`", "",
             "Change of the RMS position error against the paper's controller on held-out seeds (%, negative is "
             "better): the mean over seeds ± the half-width of its 95 % interval (Student t).", "",
             "| point | seeds | over the scenarios | " + " | ".join(sc) + " |",
             "|---|---|---:|" + "---:|" * len(sc)]

    def cell(v: dict[str, float]) -> str:
        return f"{v['mean']:+.1f}" + ("" if math.isnan(v["ci95"]) else f" ± {v['ci95']:.1f}")

    for e in summary["points"]:
        lines.append(f"| {e['point']} | {len(e['seeds'])} | {cell(e['change'])} | "
                     + " | ".join(cell(e[f"change_{s}"]) for s in sc) + " |")
    lines += ["", "Per seed (over the scenarios):", ""]
    for e in summary["points"]:
        lines.append(f"- {e['point']}: " + ", ".join(f"seed {t['seed']}: {t['change']:+.1f} %" for t in e["per_seed"]))
    if "best" in summary:
        lines += ["", f"Best point: **{summary['best']}**."]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out).resolve()
    try:
        grid = parse_grid(args.grid)
        points = {}
        for combo in itertools.product(*grid.values()):
            point = dict(zip(grid, combo, strict=True))
            points[point_name(point)] = point
        specs = []
        for name, point in points.items():
            for seed in args.seeds:
                stages = stage_configs(args.config, point, seed, args.n_timesteps)
                specs.append({"folder": str(out / "trials" / f"{name}_seed{seed}"), "stages": stages,
                              "point_name": name, "seed": seed, "env_id": stages[-1]["env_id"],
                              "scenarios": args.scenarios, "eval_episodes": args.eval_episodes,
                              "eval_seed": args.eval_seed, "threads": args.threads,
                              "workdir": str(Path(__file__).resolve().parent.parent)})
        envs = sorted({s["env_id"] for s in specs for s in s["stages"]})
        if len(envs) > 1:
            raise ConfigError(f"the stages train different envs ({', '.join(envs)}); a recipe is one env")
        for sc in args.scenarios:  # a bad scenario name fails here, not in every trial
            load_scenario(sc, specs[0]["env_id"])
        check_same_sweep(out, specs)
    except (ConfigError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    import ray
    from ray import tune

    try:
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as err:
        print(f"error: cannot start or join Ray{f' at {args.address}' if args.address else ''}: {err}",
              file=sys.stderr)
        return 2
    print(f"{len(specs)} trials ({len(points)} points × {len(args.seeds)} seeds) on "
          f"{ray.cluster_resources().get('CPU', 0):g} CPUs, {args.cpus_per_trial:g} per trial; out {out}")
    run = tune.with_resources(trainable, {"cpu": args.cpus_per_trial})
    storage = out / "tune"
    if tune.Tuner.can_restore(str(storage / "sweep")):
        print("resuming the sweep in", storage / "sweep")
        tuner = tune.Tuner.restore(str(storage / "sweep"), trainable=run, resume_errored=True)
    else:
        tuner = tune.Tuner(run, param_space={"spec": tune.grid_search(specs)},
                           tune_config=tune.TuneConfig(reuse_actors=False),
                           run_config=tune.RunConfig(name="sweep", storage_path=str(storage), verbose=1,
                                                     failure_config=tune.FailureConfig(max_failures=1)))
    grid_results = tuner.fit()
    trials, failed, unfinished = [], [], []
    for r in grid_results:
        if r.error is not None:
            failed.append(f"{r.path}: {r.error}")
            continue
        if "change" not in (r.metrics or {}):  # stopped before it reported (the sweep was interrupted)
            unfinished.append(r.path)
            continue
        keep = ["point", "seed", "node_id", "wall_s", "change", *(f"change_{sc}" for sc in args.scenarios)]
        trials.append({k: r.metrics[k] for k in keep})
    summary = summarize(trials, args.scenarios, points)
    summary["trials"], summary["failed"], summary["unfinished"] = len(trials), failed, unfinished
    summary["command"] = "python -m baselines.sweep " + " ".join(argv if argv is not None else sys.argv[1:])
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_markdown(summary, summary["command"]))
    print((out / "summary.md").read_text())
    ray.shutdown()
    if failed:
        print(f"error: {len(failed)} trial(s) failed:\n  " + "\n  ".join(failed), file=sys.stderr)
        return 1
    if unfinished:
        print(f"the sweep stopped with {len(unfinished)} trial(s) unfinished; run the same command again to "
              "resume it", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
