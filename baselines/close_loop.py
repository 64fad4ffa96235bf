"""Close the loop: does a residual trained around the *identified* robot do as well as one trained around
the *true* robot? (Issue 21, item 4.)

    python -m baselines.close_loop --env omni_gym/YoubotBaseTracking-v0 --draws 0 1 2 --out runs/close_loop

For each draw k of ``--scenario`` (every mismatch drawn from its evaluation range, as
``baselines.record --seed k`` draws it), the script reads top to bottom:

1. **Record** 60 s of the simulated robot under that draw (the "true plant"; ``baselines.record``, with the
   scenario's sensing) and **identify** it (``baselines.identify``: ``identified.yaml`` and
   ``identified_randomized.yaml``, the latter ±``--spread`` around each identified value).
2. Write the same randomization centred on the **truth** (``true_randomized.yaml``, the same spread) and
   the true plant itself (``true.yaml``: the drawn values as points, the sensing of the scenario).
3. **Fine-tune** the starting policy (``--policy``, default the shipped vehicle network, trained on the
   broad ``all`` ranges) for ``--steps`` env steps on each randomization, with the stage-2 config
   (``--config``) at ``--learning-rate`` (a quarter of the config's: at its own rate the first run of
   this script saw the truth's fine-tuning reach 3.2 mm at 50k steps and 25 mm at 250k on its own model);
   same seed, same budget, only the scenario differs. A checkpoint every fifth of the steps.
4. **Select** for each the policy to keep, as the shipped policy was selected: the starting policy and
   each checkpoint on ``--select-episodes`` episodes of the model it was tuned on (the identified
   randomization, or the true one), seeds ``--select-seed`` onwards (neither training's nor the held-out
   evaluation's); the lowest mean RMS error wins. A user has only the identified model to select on; the
   comparison gives the truth's run the same rule on the true model. PPO's fine-tuning does not improve
   monotonically: on some draws its later checkpoints are worse than the baseline on the very model they
   were tuned on.
5. **Evaluate** on the true plant, held-out seeds: the baseline, the starting policy, the residual tuned
   around the identified robot and the one tuned around the truth.

With ``--from-scratch``, steps 3 and 4 train ``--config`` itself from nothing on each randomization
instead (its own ``n_timesteps``; ``--policy`` and ``--learning-rate`` unused), each keeping the best of
its checkpoints and its final model on its own model, and step 5 has no starting policy. That is the
whole body's case: its shipped recipe is a DAgger fit of an expert (``configs/wholebody_residual_ppo_imitation.yaml``),
and PPO fine-tuning from it made it worse in every run tried.

The gain of a policy is the baseline's RMS position error less its own (mm); the figure of merit is
gain(identified) / gain(true), the share of the gain kept by training on what the logs said instead of
on what is true (the issue asks for ≥ 80 %). It is undefined on a draw where the policy tuned on the
truth is no better than the baseline (both gains negative would give a large, meaningless ratio): such
draws are listed apart, as are, per policy, the draws where it is worse than the baseline on the true
plant. Beside it, the share of what fine-tuning on the truth added over the starting policy that
fine-tuning on the identified robot added too. Writes ``OUT/summary.md`` and ``OUT/summary.json``: per
draw, the truth against the identified values, each policy's mean and worst-episode error, and both
shares; and the mean and worst over the draws. A finished step is not redone when the command is run
again (the same ``--out`` resumes).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines import evaluate, identify, record, train
from baselines.common import write_json
from omni_gym.config import load_scenario, load_yaml
from omni_gym.driver import load_log
from omni_gym.policy_files import load_policy_arrays


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="omni_gym/YoubotBaseTracking-v0")
    p.add_argument("--scenario", default="all", help="the scenario the true plants are drawn from")
    p.add_argument("--draws", type=int, nargs="+", default=[0, 1, 2], help="draws (record --seed) of the true plant")
    p.add_argument("--policy", default="omni_gym/pretrained/base_residual_ppo_errors",
                   help="the run folder fine-tuning starts from")
    p.add_argument("--config", default="configs/base_residual_ppo_errors_all.yaml", help="fine-tuning config")
    p.add_argument("--steps", type=int, default=250_000, help="env steps of each fine-tuning")
    p.add_argument("--from-scratch", action="store_true",
                   help="train --config from nothing on each randomization (its own n_timesteps) instead of "
                        "fine-tuning --policy")
    p.add_argument("--learning-rate", type=float, default=2.5e-4,
                   help="PPO's learning rate in the fine-tuning (the config's own: 1e-3, made for training "
                        "from the nominal model, moves the shipped network too far in 50k steps)")
    p.add_argument("--spread", type=float, default=0.1, help="± share around each value of the randomizations")
    p.add_argument("--seconds", type=float, default=60.0, help="length of each recorded log (s)")
    p.add_argument("--episodes", type=int, default=10, help="held-out episodes on each true plant")
    p.add_argument("--eval-seed", type=int, default=100, help="held-out seed offset of baselines.evaluate")
    p.add_argument("--select-episodes", type=int, default=8, help="episodes per candidate in the selection")
    p.add_argument("--select-seed", type=int, default=500_000, help="seed offset of the selection episodes")
    p.add_argument("--no-refine", action="store_true", help="identify with the rigid-model fit only (quick checks)")
    p.add_argument("--threads", type=int, default=1, help="torch and physics threads of each training")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    if args.steps < 1 or args.episodes < 1 or not args.learning_rate > 0 or not 0 < args.spread < 1:
        p.error("--steps, --episodes and --learning-rate must be positive, --spread in (0, 1)")
    return args


def true_scenario(meta: dict[str, Any], env_id: str, scenario: str, spread: float) -> dict[str, Any]:
    """The drawn true plant as a scenario (``spread`` 0: points) or a randomization centred on it, in the
    format of :func:`baselines.identify.scenario_of`."""
    n_arm = 0 if env_id.endswith("BaseTracking-v0") else len(meta["scenario"]["motor_strength"]) - 4
    truth = identify.truth_of(meta, env_id, n_arm)
    return identify.scenario_of(truth, env_id, [int(meta["scenario"]["action_delay"])], spread,
                                load_scenario(scenario, env_id))


POLICIES = ("start", "identified", "true")
"""The policies of a draw's evaluation beside the baseline (no ``start`` with ``--from-scratch``)."""


def fine_tune(args: argparse.Namespace, scenario: Path, out: Path) -> Path:
    """``--steps`` of the ``--config`` stage from ``--policy`` on ``scenario`` (with ``--from-scratch``, the
    config's own run from nothing); the run folder."""
    if (out / "train_info.json").is_file():
        return out
    cfg = load_yaml(Path(args.config))
    if args.from_scratch:
        steps = int(cfg["n_timesteps"])
        cfg.pop("init_from", None)
        cfg.update(scenario=str(scenario.resolve()), eval_freq=10 * steps, checkpoint_freq=max(1, steps // 4))
    else:
        steps0 = int(load_policy_arrays(Path(args.policy) / "policy.npz")[0]["num_timesteps"])
        cfg["hyperparams"] = {**cfg.get("hyperparams", {}), "learning_rate": args.learning_rate}
        cfg.update(scenario=str(scenario.resolve()), init_from=str(Path(args.policy).resolve()),
                   n_timesteps=steps0 + args.steps, eval_freq=10 * args.steps,
                   checkpoint_freq=max(1, args.steps // 5))
    config = out.parent / f"{out.name}.yaml"
    config.write_text(json.dumps(cfg))  # JSON is YAML
    code = train.main(["--config", str(config), "--out", str(out), "--no-progress", "--force",
                       "--threads", str(args.threads), "--physics-threads", str(args.threads)])
    if code:
        raise RuntimeError(f"baselines.train failed on {config} (exit {code})")
    return out


def select(args: argparse.Namespace, run: Path, scenario: Path) -> tuple[str, str, dict[str, float]]:
    """The policy kept of a fine-tuning: the start or one of ``run``'s checkpoints (with ``--from-scratch``,
    one of its checkpoints or its final model), whichever has the lowest mean RMS error on ``scenario`` (the
    model it was tuned on): its path, its name (``start``, ``s<env steps>`` or ``final``), and each
    candidate's error (mm)."""
    out = run / "selection"
    ckpts = sorted((run / "checkpoints").glob("rl_model_*_steps.zip"), key=lambda c: int(c.stem.split("_")[2]))
    first = {"final": str(run)} if args.from_scratch else {"start": str(Path(args.policy))}
    candidates = {**first, **{f"s{c.stem.split('_')[2]}": str(c) for c in ckpts}}
    results = evaluate.evaluated(out, ["--env", args.env, "--policies", *(f"{k}:{v}" for k, v in candidates.items()),
                                       "--scenarios", str(scenario), "--episodes", str(args.select_episodes),
                                       "--seed", str(args.select_seed), "--workers", "1", "--no-plots"])
    mm = {k: 1e3 * float(errors(results, k).mean()) for k in candidates}
    best = min(mm, key=mm.get)
    return candidates[best], best, mm


def errors(results: dict[str, Any], policy: str) -> np.ndarray:
    rows = sorted((e["seed"], e["rms_position_error"]) for e in results["episodes"] if e["policy"] == policy)
    return np.array([r[1] for r in rows])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    draws = []
    for k in args.draws:
        d = out / f"draw{k}"
        d.mkdir(exist_ok=True)
        started = time.time()
        # 1. the true plant's log, and what identification makes of it
        log = d / "log.npz"
        if not log.is_file():
            sensing = load_scenario(args.scenario, args.env)
            record.main(["--env", args.env, "--scenario", args.scenario, "--seconds", str(args.seconds),
                         "--seed", str(k), "--excitation", "0.1", "--out", str(log),
                         "--ticks-per-rev", str(sensing.get("encoder_counts") or 4000),
                         "--mocap-noise", str(sensing.get("obs_noise_std", 0.0))])
        _, meta = load_log(log)
        if not (d / "id" / "identified_randomized.yaml").is_file():
            if identify.main(["--env", args.env, "--log", str(log), "--out", str(d / "id"), "--spread",
                              str(args.spread), "--prior", args.scenario, "--no-plots",
                              *(["--no-refine"] if args.no_refine else [])]):
                raise RuntimeError(f"baselines.identify failed on {log}")
        # 2. the truth, as a plant and as a randomization of the same spread
        truth_file, true_rand = d / "true.yaml", d / "true_randomized.yaml"
        truth_file.write_text(identify.scenario_yaml(true_scenario(meta, args.env, args.scenario, 0.0),
                                                     f"The true plant of draw {k} of {args.scenario}."))
        true_rand.write_text(identify.scenario_yaml(
            true_scenario(meta, args.env, args.scenario, args.spread),
            f"±{100 * args.spread:g} % around the true plant of draw {k} of {args.scenario}."))
        # 3. the same fine-tuning around each
        tuned_id = fine_tune(args, d / "id" / "identified_randomized.yaml", d / "tuned_identified")
        tuned_true = fine_tune(args, true_rand, d / "tuned_true")
        # 4. each keeps its best candidate on the model it was tuned on
        kept_id, name_id, select_id = select(args, tuned_id, d / "id" / "identified_randomized.yaml")
        kept_true, name_true, select_true = select(args, tuned_true, true_rand)
        # 5. all of them on the true plant, held-out seeds
        start = [] if args.from_scratch else [f"start:{args.policy}"]
        results = evaluate.evaluated(d / "eval", [
            "--env", args.env, "--policies", "baseline", *start, f"identified:{kept_id}",
            f"true:{kept_true}", "--scenarios", str(truth_file), "--episodes", str(args.episodes), "--seed",
            str(args.eval_seed), "--workers", "1", "--no-plots"])
        base = errors(results, "baseline")
        row: dict[str, Any] = {"draw": k, "true_values": yaml_of(truth_file),
                               "identified_values": yaml_of(d / "id" / "identified.yaml"),
                               "baseline_mm": 1e3 * float(base.mean()), "wall_s": round(time.time() - started, 1),
                               "selected": {"identified": name_id, "true": name_true},
                               "selection_mm": {"identified": select_id, "true": select_true}}
        for name in POLICIES:
            if name == "start" and args.from_scratch:
                row[name] = None
                continue
            e = errors(results, name)
            vs = evaluate.versus_baseline([r for r in results["episodes"] if r["policy"] == name],
                                          [r for r in results["episodes"] if r["policy"] == "baseline"])
            row[name] = {"mm": 1e3 * float(e.mean()), "change_%": 100 * vs["change"], "worst_ratio": vs["worst_ratio"],
                         "gain_mm": 1e3 * float(base.mean() - e.mean())}
        row["kept"] = share_kept(row["baseline_mm"], row["identified"]["mm"], row["true"]["mm"])
        row["phases"] = phase_gains(results)
        row["kept_of_tuning"] = None
        if row["start"] is not None:
            tuning = row["true"]["gain_mm"] - row["start"]["gain_mm"]
            added = row["identified"]["gain_mm"] - row["start"]["gain_mm"]
            row["kept_of_tuning"] = added / tuning if tuning > 0 else None
        draws.append(row)
        write_json(out / "summary.json", {"command": "python -m baselines.close_loop " + " ".join(argv or sys.argv[1:]),
                                          "draws": draws})
        shown = "undefined (the truth's run gains nothing)" if row["kept"] is None else f"{100 * row['kept']:.0f} %"
        print(f"draw {k}: gain kept {shown} ({row['wall_s']:.0f} s)", flush=True)
    kept = [r["kept"] for r in draws if r["kept"] is not None]
    of_tuning = [r["kept_of_tuning"] for r in draws if r["kept_of_tuning"] is not None]
    summary = {"command": "python -m baselines.close_loop " + " ".join(argv or sys.argv[1:]), "draws": draws,
               "kept_mean": float(np.mean(kept)) if kept else None, "kept_worst": float(np.min(kept)) if kept else None,
               "undefined_draws": [r["draw"] for r in draws if r["kept"] is None],
               "worse_than_baseline": {n: [r["draw"] for r in draws if r[n] is not None and r[n]["gain_mm"] < 0]
                                       for n in POLICIES},
               "kept_of_tuning_mean": float(np.mean(of_tuning)) if of_tuning else None}
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(markdown(summary, args))
    print(markdown(summary, args))
    return 0


def share_kept(baseline: float, identified: float, true: float) -> float | None:
    """The gain kept, (baseline − identified) / (baseline − true), of three errors; None where the truth's
    run gains nothing over the baseline (both gains negative would give a large, meaningless ratio)."""
    return (baseline - identified) / (baseline - true) if baseline - true > 0 else None


def phase_gains(results: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per phase of the task (``baselines.evaluate``'s, in the task's order): the baseline's, the
    identified's and the truth's mean RMS error (mm) and the gain kept there. The whole body's approach
    (5.8 m to the setpoint) is most of its episode's error, and what a residual gains there is the
    imitated anticipation, which no plant parameter enters; the hold at the setpoint is where the payload
    and the motors show."""
    out: dict[str, dict[str, float | None]] = {}
    for phase in evaluate.phases_of(results["episodes"]):
        mm = {}
        for name in ("baseline", "identified", "true"):
            values = [e["phase_rms_position_error"].get(phase) for e in results["episodes"] if e["policy"] == name]
            values = [v for v in values if v is not None]  # an episode that never reached the phase
            mm[name] = 1e3 * float(np.mean(values)) if values else float("nan")
        out[phase] = {**{f"{k}_mm": v for k, v in mm.items()},
                      "kept": share_kept(mm["baseline"], mm["identified"], mm["true"])}
    return out


def yaml_of(path: Path) -> dict[str, Any]:
    data = load_yaml(path)
    data.pop("description", None)
    return data


def markdown(s: dict[str, Any], args: argparse.Namespace) -> str:
    how = (f"Trained `{args.config}` from scratch" if args.from_scratch else
           f"Fine-tuned {args.steps:,} env steps from `{args.policy}`")
    kept = "a checkpoint or the final model" if args.from_scratch else "the start or a checkpoint"
    lines = [f"# Closing the loop: {args.env}, true plants drawn from {args.scenario}", "", f"`{s['command']}`", "",
             f"{how} on ±{100 * args.spread:g} % around the "
             f"identified and around the true values, each keeping {kept}, whichever was "
             f"best on {args.select_episodes} episodes of its own model; evaluated on the true plant, "
             f"{args.episodes} held-out episodes. RMS position error (mm), change against the baseline, worst "
             "episode / baseline.", "",
             "| draw | baseline | start | tuned on identified | tuned on truth | gain kept | of the tuning's |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in s["draws"]:
        cells = ["–" if r[n] is None else
                 f"{r[n]['mm']:.2f} ({r[n]['change_%']:+.1f} %, worst {r[n]['worst_ratio']:.2f})" for n in POLICIES]
        kept, tuning = ("–" if r[k] is None else f"{100 * r[k]:.0f} %" for k in ("kept", "kept_of_tuning"))
        lines.append(f"| {r['draw']} | {r['baseline_mm']:.2f} | " + " | ".join(cells) + f" | {kept} | {tuning} |")
    lines += ["", "Per phase of the task (mean RMS error, mm: baseline / tuned on identified / tuned on truth; "
              "gain kept):", ""]
    for r in s["draws"]:
        cells = [f"{p} {v['baseline_mm']:.1f} / {v['identified_mm']:.1f} / {v['true_mm']:.1f} ("
                 + ("–" if v["kept"] is None else f"{100 * v['kept']:.0f} %") + ")"
                 for p, v in r.get("phases", {}).items()]
        lines.append(f"- draw {r['draw']}: " + "; ".join(cells))
    lines += ["", "Kept after the selection (identified; truth): " + "; ".join(
        f"draw {r['draw']}: {r['selected']['identified']}, {r['selected']['true']}" for r in s["draws"]) + "."]
    share = ("no draw where tuning on the truth gains" if s["kept_mean"] is None else
             f"mean {100 * s['kept_mean']:.0f} %, worst {100 * s['kept_worst']:.0f} %")
    undefined = s["undefined_draws"]
    worse = "; ".join(f"{n}: draw {', '.join(map(str, d))}" for n, d in s["worse_than_baseline"].items() if d)
    lines += ["", f"Gain kept (identified / truth): {share}"
              + (f" (over the draws but {', '.join(map(str, undefined))}, where the policy tuned on the truth is no "
                 "better than the baseline and the share is undefined)" if undefined else "") + ". "
              + (f"Worse than the baseline on the true plant: {worse}. " if worse else "")
              + "\"Of the tuning's\": the share of what fine-tuning on the truth "
              "added over the starting policy that fine-tuning on the identified robot added too.", "",
              "Truth against identified, per draw:", ""]
    for r in s["draws"]:
        t, i = r["true_values"], r["identified_values"]
        shown = [k for k in t if k not in ("payload_location", "encoder_counts", "obs_noise_std")]
        lines.append(f"- draw {r['draw']}: " + "; ".join(f"{k} {t[k]} → {i.get(k, '–')}" for k in shown))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
