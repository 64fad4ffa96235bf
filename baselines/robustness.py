"""Robustness curves: the baseline against learned policies as one mismatch factor at a time moves away
from nominal, past the range the policies were trained on.

    python -m baselines.robustness --env omni_gym/YoubotBaseTracking-v0 \\
        --policies baseline residual:omni_gym/pretrained/base_residual_ppo_errors \\
        --factor floor_friction --values 1.0 0.6 0.4 0.3 0.2 --episodes 5 --seed 200 --out runs/robust
    python -m baselines.robustness --env ENV --policies ... --preset --mix 20 --episodes 3 --out DIR

Every point runs with the sensing of scenario ``delay_noise`` (actions 1–2 steps late, 400 encoder
counts, 2 mm / 2 mrad noise) unless the factor is part of the sensing itself (``action_delay``,
``obs_noise_std``, ``encoder_counts``), which then replaces that one setting. The factors
(:data:`FACTORS`) are every mismatch the envs have; ``payload_mass`` puts the load where scenario
``payload`` does (chassis top, off-centre, for the vehicle; the tool tip for the whole body), and
``payload_offset`` moves the heaviest load of that scenario along the body's x axis.

``--reference`` sets the reference every policy follows, as in ``baselines.evaluate`` (without it, each
learned policy follows its own config's and the baseline the first learned policy's).

``--preset`` runs every factor over :func:`preset_values`, from nominal to well past the training
ranges; ``--mix N`` adds N points that draw every factor at once, each uniformly between its nominal
value and its preset end (factor ``mix``; each record holds its draw). Seeds are
``EVAL_SEED_BASE + seed + i``, as in ``baselines.evaluate``, and the same for every policy and point.

Writes to ``--out``: ``results.json`` (one record per episode: policy, factor, value, seed and the
metrics of ``baselines.evaluate``, the RMS error per phase among them), ``results.md`` (per factor and
value: each policy's mean RMS position error with its 95 % interval, its ratio to the baseline's, the
worst episode's ratio and the share of episodes worse than the baseline; then the worst point of each
policy), ``robustness_<factor>.png`` (RMS error against the factor's value, one line per policy with its
95 % band: geometric mean over episodes and the 95 % interval of log error; the first learned
policy's training range, the scenario of its config, shaded) and ``robustness.png`` (all factors in one).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common import EVAL_SEED_BASE, run_files, write_json
from baselines.config import load_train_config
from baselines.evaluate import check_env, load_learned, mean_ci, resolve_reference, run_episode, versus_baseline
from omni_gym.config import ConfigError, load_scenario
from omni_gym.envs.mismatch import Mismatch

SENSING = ("action_delay", "obs_noise_std", "encoder_counts")
"""Factors that are part of the sensing of scenario ``delay_noise``, which every other point keeps."""

FACTORS: dict[str, str] = {
    "payload_mass": "kg",
    "payload_offset": "m",
    "floor_friction": "–",
    "wheel_friction": "N·m",
    "wheel_viscous_friction": "N·m·s/rad",
    "motor_strength": "–",
    "action_delay": "control steps",
    "obs_noise_std": "m, rad",
    "encoder_counts": "counts/rev",
}
"""The factors a sweep can move, with their units."""

INTEGER_FACTORS = ("action_delay", "encoder_counts")


def preset_values(env_id: str) -> dict[str, list[float]]:
    """Every factor's default sweep, nominal first, to well past the training ranges of the shipped
    policies: floor friction down to 0.2, delay up to 5 steps, payload up to twice and noise and
    gearbox friction up to three times the largest trained value, motor strength down to 0.5, and
    encoder resolution down to a quarter of the paper's 400 counts."""
    whole_body = "WholeBody" in env_id
    return {
        "payload_mass": [0.0, 0.5, 1.0, 1.5, 2.0] if whole_body else [0.0, 7.5, 15.0, 22.5, 30.0],
        "payload_offset": [0.0, 0.05, 0.1] if whole_body else [0.0, 0.1, 0.2, 0.3],
        "floor_friction": [1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2],
        "wheel_friction": [0.0, 0.15, 0.3, 0.45],
        "wheel_viscous_friction": [0.0, 0.005, 0.01, 0.015],
        "motor_strength": [1.0, 0.8, 0.65, 0.5],
        "action_delay": [0, 1, 2, 3, 4, 5],
        "obs_noise_std": [0.0, 0.002, 0.004, 0.006],
        "encoder_counts": [4096, 400, 200, 100],
    }


def mismatch_at(env_id: str, factor: str, value: float) -> dict[str, Any]:
    """The env's mismatch arguments at one point: ``delay_noise``'s sensing with ``factor`` set to ``value``.
    Raises ValueError naming the factor for an unknown one or a value the env refuses."""
    if factor not in FACTORS:
        raise ValueError(f"unknown factor {factor!r}; valid: {', '.join(FACTORS)}")
    out = dict(load_scenario("delay_noise", env_id))
    payload = load_scenario("payload", env_id)
    if not math.isfinite(float(value)):
        raise ValueError(f"factor {factor}: values must be finite; got {value}")
    if factor in INTEGER_FACTORS:
        if float(value) != int(value):
            raise ValueError(f"{factor} takes whole numbers; got {value}")
        value = int(value)
    if factor == "payload_mass":
        out.update(payload_mass=float(value), payload_location=payload["payload_location"],
                   payload_offset=payload["payload_offset"])
    elif factor == "payload_offset":
        out.update(payload_mass=float(np.max(payload["payload_mass"])), payload_location=payload["payload_location"],
                   payload_offset=[float(value), 0.0, 0.0])
    elif factor == "motor_strength":
        out[factor] = float(value)
    else:
        out[factor] = value
    try:
        Mismatch.from_kwargs(out, has_arm="WholeBody" in env_id)
    except (TypeError, ValueError) as err:
        raise ValueError(f"factor {factor} = {value}: {err}") from None
    return out


def draw_mix(env_id: str, rng: np.random.Generator) -> dict[str, Any]:
    """One point of ``--mix``: every factor drawn at once, uniformly between nominal and its preset end."""
    ends = {k: (v[0], v[-1]) for k, v in preset_values(env_id).items()}
    draw = {}
    for factor, (lo, hi) in ends.items():
        if factor == "encoder_counts":  # resolution: log-uniform between the ends
            draw[factor] = int(round(math.exp(rng.uniform(math.log(hi), math.log(lo)))))
        elif factor == "action_delay":
            draw[factor] = int(rng.integers(lo, hi + 1))
        else:
            draw[factor] = float(rng.uniform(min(lo, hi), max(lo, hi)))
    payload = load_scenario("payload", env_id)
    out = {"payload_mass": draw["payload_mass"], "payload_location": payload["payload_location"],
           "payload_offset": [draw["payload_offset"], 0.0, 0.0],
           **{k: draw[k] for k in FACTORS if k not in ("payload_mass", "payload_offset")}}
    return out


def training_ranges(path: str, env_id: str) -> dict[str, tuple[float, float]]:
    """Each factor's range in a learned policy's training scenario (its config's ``scenario``); factors it
    does not set are at their nominal value."""
    cfg = load_train_config(run_files(path).folder / "config.yaml")
    sc = load_scenario(cfg.scenario, env_id)
    nominal = {"payload_mass": 0.0, "payload_offset": 0.0, "floor_friction": 1.0, "wheel_friction": 0.0,
               "wheel_viscous_friction": 0.0, "motor_strength": 1.0, "action_delay": 0, "obs_noise_std": 0.0}
    out: dict[str, tuple[float, float]] = {}
    for f in FACTORS:
        if f == "payload_offset":
            off = sc.get("payload_offset", [0.0, 0.0, 0.0])
            v = float(off[0])
            out[f] = (v, v)
            continue
        v = sc.get(f, nominal.get(f))
        if v is None:  # encoder_counts absent: exact angles
            continue
        lo, hi = (float(v[0]), float(v[1])) if isinstance(v, (list, tuple)) else (float(v), float(v))
        out[f] = (lo, hi)
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True, help="environment id")
    p.add_argument("--policies", nargs="+", default=["baseline"],
                   help="baseline and/or NAME:PATH (a run folder or checkpoint, as in baselines.evaluate; one "
                        "that has only SB3's pickled files needs --trust)")
    p.add_argument("--trust", action="store_true",
                   help="load policies that exist only in SB3's pickled format: unpickling runs any code the "
                        "files carry, so only for folders from a source you trust")
    p.add_argument("--factor", help=f"the factor to sweep: {', '.join(FACTORS)}")
    p.add_argument("--values", nargs="+", type=float, help="the factor's values")
    p.add_argument("--preset", action="store_true", help="every factor over its default sweep (preset_values)")
    p.add_argument("--points", type=int, default=0, metavar="K",
                   help="with --preset: only K values of each factor, spread from nominal to the end (0: all)")
    p.add_argument("--mix", type=int, default=0, metavar="N", help="N points with every factor drawn at once")
    p.add_argument("--episodes", type=int, default=3, help="episodes per policy and point")
    p.add_argument("--seed", type=int, default=0, help="first evaluation seed offset")
    p.add_argument("--out", default="runs/robustness", help="output folder")
    p.add_argument("--env-kwargs", default="{}", help="JSON env kwargs when no learned policy sets them")
    p.add_argument("--reference", default=None, metavar="NAME|MODULE:ATTR",
                   help="the reference every policy follows, as in baselines.evaluate (default: each policy's own; "
                        "give it when the policies were trained on different ones)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="parallel processes")
    p.add_argument("--skip", type=float, default=None,
                   help="seconds left out of the RMS metrics (default: 2 for the vehicle, 10 for the whole body)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    return p.parse_args(argv)


def points(args: argparse.Namespace) -> list[tuple[str, float, dict[str, Any]]]:
    """(factor, value, mismatch arguments) of every point of the sweep."""
    out: list[tuple[str, float, dict[str, Any]]] = []
    if args.preset:
        for factor, values in preset_values(args.env).items():
            if args.points and args.points < len(values):
                values = [values[int(round(i))] for i in np.linspace(0, len(values) - 1, args.points)]
            out += [(factor, float(v), mismatch_at(args.env, factor, v)) for v in values]
    if args.factor is not None:
        if not args.values:
            raise ValueError("--factor needs --values")
        out += [(args.factor, float(v), mismatch_at(args.env, args.factor, v)) for v in args.values]
    elif args.values:
        raise ValueError("--values needs --factor")
    if args.points and not args.preset:
        raise ValueError("--points is for --preset")
    rng = np.random.default_rng(EVAL_SEED_BASE + args.seed)
    out += [("mix", float(i), draw_mix(args.env, rng)) for i in range(args.mix)]
    if not out:
        raise ValueError("nothing to run: give --factor and --values, --preset or --mix N")
    seen = set()
    for factor, value, _ in out:  # the same seeds twice would narrow the intervals falsely
        if (factor, value) in seen:
            raise ValueError(f"point {factor} = {value:g} given twice (repeated --values, or --factor "
                             "overlapping --preset)")
        seen.add((factor, value))
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    skip = args.skip if args.skip is not None else (10.0 if "WholeBody" in args.env else 2.0)
    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be ≥ 1, got {args.episodes}")
        if args.mix < 0 or args.points < 0:
            raise ValueError("--mix and --points must be ≥ 0")
        if args.workers < 1:
            raise ValueError(f"--workers must be ≥ 1, got {args.workers}")
        if not (math.isfinite(skip) and skip >= 0):
            raise ValueError(f"--skip must be a finite number of seconds ≥ 0, got {skip}")
        load_scenario("nominal", args.env)  # an unknown env id fails here, by name
        sweep = points(args)
        policies: list[tuple[str, str | None]] = []
        env_kwargs: dict[str, Any] | None = None
        for spec in args.policies:
            name, path = (spec, None) if spec == "baseline" else (spec.split(":", 1) + [None])[:2]
            if spec != "baseline":
                if path is None:
                    raise ConfigError(f"policy {spec!r}: expected 'baseline' or NAME:PATH")
                if name in ("", "baseline"):
                    raise ConfigError(f"policy {spec!r}: a learned policy needs a name other than "
                                      f"{name!r} (the baseline is 'baseline', without a path)")
            if any(name == n for n, _ in policies):
                raise ConfigError(f"policy name {name!r} given twice")
            if path is not None:
                _, env_kwargs = load_learned(name, path, args.env, env_kwargs, args.trust)
            policies.append((name, path))
        if env_kwargs is None:
            env_kwargs = json.loads(args.env_kwargs)
            if not isinstance(env_kwargs, dict):
                raise ValueError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
            import gymnasium as gym

            try:
                gym.make(args.env, **env_kwargs, **sweep[0][2]).close()
            except (TypeError, ValueError) as err:
                raise ValueError(f"--env-kwargs: {err}") from None
        if args.reference is not None:
            check_env(args.env, {**env_kwargs, "reference": resolve_reference(args.reference)}, "nominal")
    except (ConfigError, ValueError, json.JSONDecodeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [{"policy": name, "path": path, "scenario": f"{factor}={value:g}", "mismatch": mismatch,
             "factor": factor, "value": value, "seed": EVAL_SEED_BASE + args.seed + i, "env_id": args.env,
             "env_kwargs": env_kwargs, "skip": skip, "expert": None, "trust": args.trust,
             "reference": args.reference}
            for factor, value, mismatch in sweep for name, path in policies for i in range(args.episodes)]
    print(f"{len(jobs)} episodes ({len(policies)} policies × {len(sweep)} points × {args.episodes} seeds) "
          f"on {args.workers} worker(s)")
    t0 = time.time()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            records = list(pool.map(run_episode, jobs))
    else:
        records = [run_episode(j) for j in jobs]
    wall = time.time() - t0
    for job, rec in zip(jobs, records, strict=True):
        rec.update(factor=job["factor"], value=job["value"])
        if job["factor"] == "mix":
            rec["mismatch"] = job["mismatch"]
        rec.pop("trace_time"), rec.pop("trace_position_error")
    names = [n for n, _ in policies]
    ranges = {}
    learned = [p for _, p in policies if p is not None]
    if learned:
        ranges = training_ranges(learned[0], args.env)
    write_json(out / "results.json", {"env": args.env, "env_kwargs": env_kwargs, "reference": args.reference,
                                      "skip": skip,
                                      "training_ranges": ranges, "episodes": records, "wall_time_s": round(wall, 1)})
    table = results_table(records, names)
    (out / "results.md").write_text(table)
    print(table)
    print(f"wall time {wall:.0f} s → {out}")
    if not args.no_plots:
        plot(records, names, ranges, out)
    return 0


def _groups(records: list[dict[str, Any]]) -> list[tuple[str, float]]:
    seen: list[tuple[str, float]] = []
    for r in records:
        if (r["factor"], r["value"]) not in seen:
            seen.append((r["factor"], r["value"]))
    return seen


def results_table(records: list[dict[str, Any]], policies: list[str]) -> str:
    """Markdown: per factor and value, each policy's mean RMS position error (mm) ± 95 % CI and, against
    the baseline (paired by seed), the ratio of means, the worst episode's ratio and the share worse."""
    learned = [p for p in policies if p != "baseline"]
    head = "| factor | value | " + " | ".join(f"{p} RMS (mm)" for p in policies)
    head += "".join(f" | {p} / baseline | {p} worst | {p} worse" for p in learned if "baseline" in policies) + " |"
    ncol = len(policies) + (3 * len(learned) if "baseline" in policies else 0)
    lines = [head, "|---|---|" + "---|" * ncol]
    worst: dict[str, tuple[float, str]] = {}
    for factor, value in _groups(records):
        at = [r for r in records if r["factor"] == factor and r["value"] == value]
        cells = []
        for p in policies:
            mean, ci = mean_ci([1000 * r["rms_position_error"] for r in at if r["policy"] == p])
            cells.append(f"{mean:.3g} ± {ci:.2g}" if math.isfinite(ci) else f"{mean:.3g}")
        base = [r for r in at if r["policy"] == "baseline"]
        if base:
            for p in learned:
                vs = versus_baseline([r for r in at if r["policy"] == p], base)
                if vs is None:
                    cells += ["—"] * 3
                    continue
                ratio = 1 + vs["change"]
                cells += [f"{ratio:.2f}", f"{vs['worst_ratio']:.2f}", f"{100 * vs['share_worse']:.0f} %"]
                if p not in worst or ratio > worst[p][0]:
                    worst[p] = (ratio, f"{factor} = {value:g}")
        label = f"{value:g}" if factor != "mix" else f"#{int(value)}"
        lines.append(f"| {factor} | {label} | " + " | ".join(cells) + " |")
    if worst:
        lines += ["", "Worst point of each policy (ratio of mean RMS position error to the baseline's):", ""]
        lines += [f"- {p}: {ratio:.2f} at {where}" for p, (ratio, where) in worst.items()]
    return "\n".join(lines) + "\n"


def _plot_factor(ax: Any, at: list[dict[str, Any]], policies: list[str], factor: str,
                 span: tuple[float, float] | None) -> None:
    values = sorted({r["value"] for r in at})
    for p in policies:  # errors are positive and spread over decades: mean and interval of log(error)
        stats = [mean_ci(np.log([r["rms_position_error"] for r in at if r["policy"] == p and r["value"] == v]))
                 for v in values]
        m = np.array([st[0] for st in stats])
        ci = np.nan_to_num(np.array([st[1] for st in stats]))
        ax.plot(values, np.exp(m), "o-", ms=3, label=p)
        ax.fill_between(values, np.exp(m - ci), np.exp(m + ci), alpha=0.2)
    if span is not None:
        lo, hi = span
        if hi > lo:
            ax.axvspan(lo, hi, color="0.85", zorder=0, label="training range")
        else:
            ax.axvline(lo, color="0.6", ls=":", zorder=0, label="training value")
    ax.set_yscale("log")
    ax.set_xlabel(f"{factor} ({FACTORS[factor]})")


def plot(records: list[dict[str, Any]], policies: list[str], ranges: dict[str, tuple[float, float]],
         out: Path) -> list[Path]:
    """One figure per factor (``robustness_<factor>.png``) and all of them in one (``robustness.png``):
    the RMS position error against the value, as the geometric mean over episodes with the 95 % interval
    of that mean (Student t on log error: the errors span decades), the training range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    factors = [f for f in dict.fromkeys(r["factor"] for r in records) if f != "mix"]
    for factor in factors:
        fig, ax = plt.subplots(figsize=(6, 3.6))
        _plot_factor(ax, [r for r in records if r["factor"] == factor], policies, factor, ranges.get(factor))
        ax.set_ylabel("RMS position error (m), geometric mean")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"robustness_{factor}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    if len(factors) > 1:
        cols = 3
        rows = -(-len(factors) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
        for ax, factor in zip(axes.flat, factors, strict=False):
            _plot_factor(ax, [r for r in records if r["factor"] == factor], policies, factor, ranges.get(factor))
        for ax in axes.flat[len(factors):]:
            ax.set_axis_off()
        for ax in axes[:, 0]:
            ax.set_ylabel("RMS pos. error (m)")
        axes.flat[0].legend(fontsize=7)
        fig.tight_layout()
        path = out / "robustness.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


if __name__ == "__main__":
    raise SystemExit(main())
