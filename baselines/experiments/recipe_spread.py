"""The shipped vehicle recipe over training seeds, the whole recipe: a sweep's trials, each taken on to
the checkpoint selection and the residual authority that made the shipped policy.

    python -m baselines.sweep --config configs/base_residual_ppo_errors.yaml \\
        --config configs/base_residual_ppo_errors_all.yaml --seeds 0 1 2 --eval-episodes 20 --threads 2 \\
        --out runs/sweep_vehicle
    python -m baselines.experiments.recipe_spread --sweep runs/sweep_vehicle --out runs/recipe_spread

A sweep trial ends with the last stage's final model. The shipped policy is not that: it is the stage-2
checkpoint picked on the selection seeds (``omni_gym/pretrained/README.md``: 1.75M, 2.0M, 2.25M and the
final model, 6 episodes of ``nominal``, ``delay_noise`` and ``all`` on seeds 1,500,000 onwards), run
behind the residual authority of ``base_residual_ppo_errors_safe``. For each trial this script, top to
bottom:

1. evaluates the last stage's checkpoints from ``--from-steps`` on (and the final model) against the
   baseline on the selection seeds (``--select-seed``, neither training's nor the held-out ones);
2. picks the candidate with the lowest mean change against the baseline over those scenarios among the
   ones with no selection episode worse than the baseline's (if none is, the lowest mean change): a
   written rule for what was a judgment when the shipped policy was picked (it chose 2.0M because every
   ``all`` episode was better than the baseline there);
3. copies it into a run folder whose config adds ``--authority-from``'s authority;
4. evaluates it on the held-out seeds (1,000,100 onwards), every scenario, 20 episodes, against the
   baseline's episodes on the same seeds from the sweep's own evaluation of the trial (or, where the sweep
   ran other seeds, the baseline too).

Writes ``OUT/summary.md`` and ``OUT/summary.json``: per seed the step picked and per scenario the change
against the baseline and the worst episode's ratio; the mean over seeds with its 95 % interval (Student t).
Finished steps are not redone when the command runs again.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from baselines import evaluate
from baselines.common import EVAL_SEED_BASE, finished_evaluation, policy_folder, write_json
from baselines.sweep import interval
from omni_gym.config import load_yaml

SCENARIOS = ["nominal", "payload", "friction", "delay_noise", "all"]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", required=True, help="a baselines.sweep folder")
    p.add_argument("--out", required=True)
    p.add_argument("--authority-from", default="omni_gym/pretrained/base_residual_ppo_errors_safe",
                   help="a run folder whose config's wrapper_kwargs.authority the picked policies get")
    p.add_argument("--from-steps", type=int, default=1_750_000, help="the earliest checkpoint considered")
    p.add_argument("--select-scenarios", nargs="+", default=["nominal", "delay_noise", "all"])
    p.add_argument("--select-episodes", type=int, default=6)
    p.add_argument("--select-seed", type=int, default=500_000)
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes per scenario")
    p.add_argument("--seed", type=int, default=100, help="held-out seed offset")
    p.add_argument("--workers", type=int, default=1)
    return p.parse_args(argv)


def changes(results: dict[str, Any], policy: str, scenarios: list[str]) -> dict[str, dict[str, float]]:
    """Per scenario: the change of the mean RMS error against the baseline and the worst episode's ratio."""
    out = {}
    for sc in scenarios:
        rs = [e for e in results["episodes"] if e["scenario"] == sc and e["policy"] == policy]
        base = [e for e in results["episodes"] if e["scenario"] == sc and e["policy"] == "baseline"]
        vs = evaluate.versus_baseline(rs, base)
        out[sc] = {"change_%": 100 * vs["change"], "worst_ratio": vs["worst_ratio"]}
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    authority = load_yaml(Path(args.authority_from) / "config.yaml")["wrapper_kwargs"]["authority"]
    rows = []
    for trial in sorted((Path(args.sweep) / "trials").iterdir()):
        if finished_evaluation(trial / "eval") is None:  # the sweep evaluates a trial once all its stages are trained
            print(f"{trial.name}: not finished by the sweep yet, skipped")
            continue
        last = sorted(trial.glob("stage*/train_info.json"), key=lambda f: int(f.parent.name[5:]))[-1].parent
        seed = int(re.search(r"_seed(\d+)$", trial.name).group(1))
        d = out / trial.name
        # 1. the candidates on the selection seeds
        ckpts = {int(m.group(1)): c for c in (last / "checkpoints").glob("rl_model_*_steps.zip")
                 if (m := re.fullmatch(r"rl_model_(\d+)_steps\.zip", c.name)) and int(m.group(1)) >= args.from_steps}
        candidates = {f"s{k}": str(c) for k, c in sorted(ckpts.items())} | {"final": str(last)}
        sel = evaluate.evaluated(d / "selection", [
            "--env", cfg_env(last), "--policies", "baseline", *(f"{k}:{v}" for k, v in candidates.items()),
            "--scenarios", *args.select_scenarios, "--episodes", str(args.select_episodes), "--seed",
            str(args.select_seed), "--workers", str(args.workers), "--no-plots"])
        # 2. the written rule
        scored = {}
        for name in candidates:
            c = changes(sel, name, args.select_scenarios)
            scored[name] = (max(v["worst_ratio"] for v in c.values()) > 1.0,
                            float(np.mean([v["change_%"] for v in c.values()])))
        picked = min(scored, key=lambda n: scored[n])
        # 3. the picked policy behind the authority
        safe = d / "picked_safe"
        if not (safe / "config.yaml").is_file():
            policy_folder(candidates[picked], safe, authority)
        # 4. held out; the baseline's episodes are the sweep's own where it ran the same seeds
        swept = finished_evaluation(trial / "eval")["episodes"]
        swept_base = [e for e in swept if e["policy"] == "baseline"]
        need = {(sc, EVAL_SEED_BASE + args.seed + i) for sc in SCENARIOS for i in range(args.episodes)}
        reuse = need <= {(e["scenario"], e["seed"]) for e in swept_base}
        held_results = evaluate.evaluated(d / "eval", [
            "--env", cfg_env(safe), "--policies", *([] if reuse else ["baseline"]), f"picked_safe:{safe}",
            "--scenarios", *SCENARIOS, "--episodes", str(args.episodes), "--seed", str(args.seed),
            "--workers", str(args.workers), "--no-plots"])
        if not any(e["policy"] == "baseline" for e in held_results["episodes"]):
            held_results["episodes"] += [e for e in swept_base if (e["scenario"], e["seed"]) in need]
        held = changes(held_results, "picked_safe", SCENARIOS)
        rows.append({"trial": trial.name, "seed": seed, "picked": picked,
                     "selection": {k: {"any_worse": w, "mean_change_%": m} for k, (w, m) in scored.items()},
                     "held_out": held})
        print(f"{trial.name}: picked {picked}; " + ", ".join(f"{sc} {v['change_%']:+.1f} %" for sc, v in held.items()),
              flush=True)
    summary = {"command": "python -m baselines.experiments.recipe_spread " + " ".join(argv or sys.argv[1:]),
               "seeds": rows, "mean": {}}
    for sc in SCENARIOS:
        mean, half = interval([r["held_out"][sc]["change_%"] for r in rows]) if rows else (float("nan"),) * 2
        worst = max((r["held_out"][sc]["worst_ratio"] for r in rows), default=float("nan"))
        summary["mean"][sc] = {"change_%": mean, "interval_%": half, "worst_ratio": worst}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(markdown(summary))
    print(markdown(summary))
    return 0


def cfg_env(run: Path) -> str:
    return load_yaml(run / "config.yaml")["env_id"]


def markdown(s: dict[str, Any]) -> str:
    lines = ["# The shipped vehicle recipe over training seeds: picked checkpoint, behind the authority", "",
             f"`{s['command']}`", "", "Change of the RMS position error against the baseline on the held-out "
             "seeds (worst episode / baseline).", "",
             "| seed | picked | " + " | ".join(SCENARIOS) + " |", "|---:|---|" + "---:|" * len(SCENARIOS)]
    for r in s["seeds"]:
        cells = [f"{r['held_out'][sc]['change_%']:+.1f} % ({r['held_out'][sc]['worst_ratio']:.2f})" for sc in SCENARIOS]
        lines.append(f"| {r['seed']} | {r['picked']} | " + " | ".join(cells) + " |")
    lines.append("| mean ± 95 % | | " + " | ".join(
        f"{s['mean'][sc]['change_%']:+.1f} ± {s['mean'][sc]['interval_%']:.1f} % ({s['mean'][sc]['worst_ratio']:.2f})"
        for sc in SCENARIOS) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
