"""How well `baselines.identify` recovers injected parameters: many draws, shorter logs, more noise.

    python -m baselines.identify_study --env omni_gym/YoubotBaseTracking-v0 --seeds 0 1 2 3 4 \\
        --out runs/id_study_vehicle

For each case (``--seconds`` × noise level) and seed: ``baselines.record`` drives the simulated robot
under ``--scenario`` (every parameter drawn from its evaluation range) and writes a log; the
identification fits it; the error of each parameter against the drawn truth is kept. Noise level 1 is
the scenario's (``all``: 400 encoder ticks per motor revolution, 2 mm / 2 mrad motion capture); level 2
halves the ticks and doubles the motion capture's noise. Writes ``OUT/study.json`` and ``OUT/study.md``:
per case and parameter the mean and worst error (relative to the truth) and how many draws are within
5 %, and how often the delay came out exactly; on the vehicle also the combinations its motion pins
down where payload and motor strength trade off (``effective_mass_x``, ``effective_yaw_inertia``: the
base's inertia over the wheels' mean strength); and, from each fit's own curvature
(:func:`omni_gym.identify.combinations`), how many combinations of the parameters the log identifies and
the worst error among those (``pinned``, ``worst pinned``); then how well the fits' 95 % intervals
described their errors (in how many draws each parameter's held the truth, and its error over the
interval's half-width, median and worst). ``--summarize`` rewrites the tables from
``study.json``, whose results can be gathered from several runs (seeds split between processes).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from baselines import record
from baselines.common import write_json
from baselines.identify import IDENTIFIABLE, combination_error, truth_of
from omni_gym.driver import load_log
from omni_gym.identify import VEHICLE, LogSignals, effective_inertia, identify


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="omni_gym/YoubotBaseTracking-v0")
    p.add_argument("--scenario", default="all")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--seconds", type=float, nargs="+", default=[60.0])
    p.add_argument("--noise", type=float, nargs="+", default=[1.0], help="noise levels (1: the scenario's)")
    p.add_argument("--slip-every", type=float, default=None,
                   help="seconds between the sessions' slip tests (baselines.record's; 0: none)")
    p.add_argument("--starts", type=int, default=None, help="the refinement's starting points (identify's --starts)")
    p.add_argument("--start-fits", type=int, default=None,
                   help="times each window's start velocities are fitted (identify's --start-fits)")
    p.add_argument("--excitation", type=float, default=0.1,
                   help="the sessions' multisine amplitude, share of each torque limit (baselines.record's)")
    p.add_argument("--out", required=True)
    p.add_argument("--summarize", action="store_true", help="only rewrite OUT/study.md from OUT/study.json")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    if args.summarize:
        results = json.loads((out / "study.json").read_text())["results"]
        (out / "study.md").write_text(summary(results, args))
        print(summary(results, args))
        return 0
    (out / "logs").mkdir(parents=True, exist_ok=True)
    from omni_gym.config import load_scenario

    base = load_scenario(args.scenario, args.env)
    results = []
    for seconds in args.seconds:
        for level in args.noise:
            for seed in args.seeds:
                log_path = out / "logs" / f"s{seconds:g}_n{level:g}_seed{seed}.npz"
                ticks = int(round(base.get("encoder_counts", 4000) / level))
                noise = base.get("obs_noise_std", 0.0) * level
                record.main(["--env", args.env, "--scenario", args.scenario, "--seconds", str(seconds),
                             "--seed", str(seed), "--excitation", str(args.excitation), "--ticks-per-rev", str(ticks),
                             "--mocap-noise", str(noise), "--out", str(log_path),
                             *([] if args.slip_every is None else ["--slip-every", str(args.slip_every)])])
                data, meta = load_log(log_path)
                truth = truth_of(meta, args.env, data["arm_ticks"].shape[1])  # before the fit: it can refuse the log
                started = time.time()
                fit, _, _ = identify([LogSignals.from_log(data, meta)], args.env, starts=args.starts,
                                     start_fits=args.start_fits)
                results.append({"seconds": seconds, "noise": level, "seed": seed, "fit_s": time.time() - started,
                                "delay": fit.delay[0], "true_delay": meta["total_delay_periods"],
                                "values": fit.values, "truth": truth, "sensitivity": fit.sensitivity,
                                "interval": fit.interval,
                                "combinations": fit.combinations})
                write_json(out / "study.json", {"env_id": args.env, "scenario": args.scenario, "results": results})
                print(f"{seconds:g} s, noise ×{level:g}, seed {seed}: fit in {time.time() - started:.0f} s, "
                      + ", ".join(f"{k} {100 * (fit.values[k] / t - 1):+.1f}%" for k, t in truth.items() if t),
                      flush=True)
    (out / "study.md").write_text(summary(results, args))
    print(summary(results, args))
    return 0


def summary(results: list[dict], args: argparse.Namespace) -> str:
    if args.env == VEHICLE:  # the combinations a vehicle's log pins down (omni_gym.identify.effective_inertia)
        for r in results:
            for key in ("values", "truth"):
                r[key] = {**r[key], **{f"effective_{k}": v for k, v in effective_inertia(args.env, r[key]).items()
                                       if k != "mass_y"}}
    names = list(results[0]["truth"])
    combos = all(r.get("combinations") for r in results)
    lines = [f"# Identification study: {args.env}, scenario {args.scenario}", "",
             "Error of each parameter relative to the drawn truth: mean |error| / worst |error| / draws "
             "within 5 %. A parameter marked * was not identifiable in some draws (moving it by a tenth of its "
             f"range raised the residual by less than {100 * IDENTIFIABLE:.0f} %)."
             + (" *pinned*: of each draw's combinations (omni_gym.identify.combinations, the fit's own "
                "curvature), how many the log identifies (their least and most over the draws), and the worst "
                "error among them, over the draws as for a parameter; the floor friction, from the slip "
                "tests, is not among them." if combos else ""), "",
             "| case | draws | delay exact | " + " | ".join(names) + (" | pinned | worst pinned |" if combos else " |"),
             "|---|---:|---:|" + "---:|" * (len(names) + 2 * combos)]
    cases = sorted({(r["seconds"], r["noise"]) for r in results})
    for seconds, level in cases:
        rs = [r for r in results if r["seconds"] == seconds and r["noise"] == level]
        cells = []
        for n in names:
            err = np.array([abs(r["values"][n] / r["truth"][n] - 1) for r in rs if r["truth"][n]])
            flag = "*" if any(r["sensitivity"].get(n, 1.0) < IDENTIFIABLE for r in rs) else ""
            cells.append("–" if err.size == 0 else
                         f"{100 * err.mean():.1f} / {100 * err.max():.1f} / {int((err <= 0.05).sum())}{flag}")
        if combos:
            pinned = [[c for c in r["combinations"] if c["sensitivity"] >= IDENTIFIABLE] for r in rs]
            counts = [len(p) for p in pinned]
            worst = np.array([max((abs(combination_error(c, r["values"], r["truth"])) for c in p), default=0.0)
                              for p, r in zip(pinned, rs, strict=True)])
            cells += [f"{min(counts)}–{max(counts)} of {len(rs[0]['combinations'])}",
                      f"{100 * worst.mean():.1f} / {100 * worst.max():.1f} / {int((worst <= 0.05).sum())}"]
        exact = sum(r["delay"] == r["true_delay"] for r in rs)
        lines.append(f"| {seconds:g} s, noise ×{level:g} | {len(rs)} | {exact}/{len(rs)} | " + " | ".join(cells) + " |")
    if all("interval" in r for r in results):
        lines += coverage(results, names, cases)
    return "\n".join(lines) + "\n"


def coverage(results: list[dict], names: list[str], cases: list[tuple[float, float]]) -> list[str]:
    """The table of how well each parameter's 95 % interval (``FitResult.interval``, which takes the residual
    for white noise) described its error: in how many draws it held the truth, and the error over the
    interval's half-width, median and worst over the draws."""
    names = [n for n in names if not n.startswith("effective_")]
    lines = ["", "The fits' 95 % intervals against their errors: in how many draws the interval held the truth; "
             "|error| over the interval's half-width, median and worst over the draws.", "",
             "| case | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for seconds, level in cases:
        rs = [r for r in results if r["seconds"] == seconds and r["noise"] == level]
        cells = []
        for n in names:
            ratio = np.array([abs(r["values"][n] - r["truth"][n]) / r["interval"][n] for r in rs
                              if r["interval"].get(n)])
            cells.append("–" if ratio.size == 0 else
                         f"{int((ratio <= 1).sum())}/{ratio.size}; {np.median(ratio):.1f} / {ratio.max():.1f}")
        lines.append(f"| {seconds:g} s, noise ×{level:g} | " + " | ".join(cells) + " |")
    return lines


if __name__ == "__main__":
    sys.exit(main())
