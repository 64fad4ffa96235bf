"""Identify the robot from logs: payload, floor and gearbox friction, motor strengths and the loop's delay.

    python -m baselines.record --env omni_gym/YoubotBaseTracking-v0 --scenario all --seconds 60 --seed 3 \\
        --out runs/logs/veh.npz
    python -m baselines.identify --env omni_gym/YoubotBaseTracking-v0 --log runs/logs/veh.npz --out runs/id_veh

The method is :mod:`omni_gym.identify`'s: the delay from the currents, a first fit of the rigid-body model
(filtered inverse dynamics), refined by re-simulating windows of the log on the rollers plant. Writes into
``--out``:

- ``identified.yaml``: a scenario file of the identified robot (``scenario=`` of the envs,
  ``baselines.train``/``evaluate --scenario``): one motor strength per motor, the action delay as the
  loop's delay less the session's ``latency``;
- ``identified_randomized.yaml``: a training randomization centred on it (``--spread``, default ±10 %),
  with what the logs cannot tell, and the sensing, taken from ``--prior`` (:func:`scenario_of`);
- ``report.md`` and ``fit.json``: each parameter with its 95 % interval, the pairs the logs cannot tell
  apart (correlation of their estimates beyond ±0.9), the fit's residuals and, for a simulated log, the
  truth and the error;
- ``forces.png`` (what the motion needed against what the motors gave, rigid model, at the fit) and
  ``windows.png`` (measured against re-simulated, start values and fit).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common import write_json
from omni_gym.driver import load_log
from omni_gym.identify import (
    PAYLOAD_LOCATION,
    VEHICLE,
    WHEELS,
    LogSignals,
    effective_inertia,
    identify,
    parameter_space,
)

IDENTIFIABLE = 0.01
"""The least rise of the residual (sum of squares) with a parameter moved by a tenth of its range for it to
count as identified."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True, help="the env the logs were recorded on")
    p.add_argument("--log", nargs="+", required=True, help="log files (.npz) of one robot")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter at a known value (repeatable), e.g. payload_offset_x=0.1")
    p.add_argument("--no-refine", action="store_true", help="the rigid-model fit only (seconds, not minutes)")
    p.add_argument("--window", type=float, default=0.25, help="re-simulated window length (s)")
    p.add_argument("--max-windows", type=int, default=48, help="re-simulated windows per log")
    p.add_argument("--cutoff", type=float, default=2.0, help="low-pass cutoff of the rigid-model fit (Hz)")
    p.add_argument("--threads", type=int, default=1, help="physics threads of the re-simulation")
    p.add_argument("--starts", type=int, default=None,
                   help="points the refinement starts from, the lowest minimum kept (default: 4; "
                        "omni_gym.identify.REFINEMENT_STARTS)")
    p.add_argument("--start-fits", type=int, default=None,
                   help="times each window's start velocities (twist, arm rates) are fitted to its signals at the "
                        "refined values, each followed by the refinement again (default: the whole body 1, the "
                        "vehicle 0; omni_gym.identify.START_FITS)")
    p.add_argument("--spread", type=float, default=0.1,
                   help="identified_randomized.yaml: ± this share around each identified value (default 0.1)")
    p.add_argument("--prior", default="all", help="scenario (name or YAML) the randomized file takes the sensing, "
                   "and what the logs cannot tell, from (default all)")
    p.add_argument("--no-plots", action="store_true")
    args = p.parse_args(argv)
    args.fixed = {}
    for item in args.fix:
        key, sep, value = item.partition("=")
        try:
            args.fixed[key] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            p.error(f"--fix takes NAME=VALUE with a number, got {item!r}")
    if not 0 < args.spread < 1:
        p.error(f"--spread must be in (0, 1), got {args.spread}")
    if not (args.window > 0 and args.max_windows >= 1 and args.cutoff > 0 and args.threads >= 1
            and (args.starts is None or args.starts >= 1)):
        p.error("--window, --cutoff must be positive; --max-windows, --threads, --starts at least 1")
    if args.start_fits is not None and args.start_fits < 0:
        p.error(f"--start-fits must be at least 0, got {args.start_fits}")
    return args


def truth_of(meta: dict[str, Any], env_id: str, n_arm: int) -> dict[str, float] | None:
    """The parameters a simulated log was recorded with (its ``meta["scenario"]``), or None. Raises where
    the log's payload sits elsewhere than the fit puts it (on the vehicle's base plate; in the whole body's
    gripper): the fit would come out wrong without saying so."""
    sc = meta.get("scenario")
    if not sc:
        return None
    from omni_gym.config import load_scenario

    recorded = load_scenario(meta["scenario_name"], env_id)
    where, there = PAYLOAD_LOCATION[env_id], recorded.get("payload_location", "base")
    if sc.get("payload_mass") and there != where:
        raise ValueError(f"the log was simulated with its payload at payload_location={there!r} "
                         f"({meta['scenario_name']}); the fit of {env_id} puts it at {where!r}: record with "
                         f"payload_location: {where}")
    offset = recorded.get("payload_offset", (0.0, 0.0, 0.0))
    strength = sc["motor_strength"]
    out = {"payload_mass": sc["payload_mass"], "payload_offset_x": offset[0], "payload_offset_y": offset[1],
           "floor_friction": 1.0 if sc["floor_friction"] is None else sc["floor_friction"],
           "wheel_friction": sc["wheel_friction"], "wheel_viscous_friction": sc["wheel_viscous_friction"],
           **{f"motor_strength_{w}": strength[i] for i, w in enumerate(WHEELS)},
           **{f"motor_strength_a{j + 1}": strength[4 + j] for j in range(n_arm)}}
    return {k: float(v) for k, v in out.items() if k in parameter_space(env_id, "rollers", n_arm)}


def scenario_of(values: dict[str, float], env_id: str, action_delays: list[int], spread: float = 0.0,
                prior: dict[str, Any] | None = None, sensitivity: dict[str, float] | None = None) -> dict[str, Any]:
    """A scenario (mismatch arguments) of fitted ``values``: with ``spread`` 0 the identified robot itself
    (``motor_strength`` one value per motor), with ``spread`` s > 0 a randomization centred on it for
    training: each value v becomes the range [v(1 − s), v(1 + s)] (the motor strengths one range from the
    weakest motor's less s to the strongest's plus s; the payload's position and the delay stay points).
    A parameter the logs cannot tell (``sensitivity`` below :data:`IDENTIFIABLE`) takes the ``prior``
    scenario's value or range instead of its meaningless fit; the sensing (``encoder_counts``,
    ``obs_noise_std``) is the ``prior``'s, what the robot's sensors are known to be."""
    prior, sensitivity = prior or {}, sensitivity or {}

    def unknown(*names: str) -> bool:
        return any(sensitivity.get(n, 1.0) < IDENTIFIABLE for n in names) and spread > 0

    def value(v: float) -> float | list[float]:
        return round(v, 5) if spread == 0 else [round(max(0.0, v * (1 - spread)), 5), round(v * (1 + spread), 5)]

    out: dict[str, Any] = {"payload_mass": prior.get("payload_mass", 0.0) if unknown("payload_mass")
                           else value(values["payload_mass"]),
                           "payload_location": PAYLOAD_LOCATION[env_id]}
    if unknown("payload_offset_x", "payload_offset_y"):
        out["payload_offset"] = list(prior.get("payload_offset", (0.0, 0.0, 0.0)))
    else:
        out["payload_offset"] = [round(values.get("payload_offset_x", 0.0), 5),
                                 round(values.get("payload_offset_y", 0.0), 5), 0.0]
    for key in ("floor_friction", "wheel_friction", "wheel_viscous_friction"):
        if key in values:
            out[key] = prior.get(key) if unknown(key) else value(values[key])
    strengths = [v for k, v in values.items() if k.startswith("motor_strength_")]
    if spread == 0:
        out["motor_strength"] = [round(v, 5) for v in strengths]
    else:
        out["motor_strength"] = [round(min(strengths) * (1 - spread), 5), round(max(strengths) * (1 + spread), 5)]
    out["action_delay"] = (action_delays[0] if len(set(action_delays)) == 1
                           else [min(action_delays), max(action_delays)])
    for key in ("encoder_counts", "obs_noise_std"):
        if prior.get(key) is not None:
            out[key] = prior[key]
    return {k: v for k, v in out.items() if v is not None}


def combination_error(combination: dict[str, Any], values: dict[str, float], truth: dict[str, float]) -> float:
    """The error of one of :func:`omni_gym.identify.combinations` at the fitted ``values`` against the
    ``truth``: Σ wᵢ (p̂ᵢ − pᵢ) / sᵢ, to first order the relative error of Π pᵢ^wᵢ (sᵢ its unit)."""
    return float(sum(w * (values[n] - truth[n]) / combination["scale"][n] for n, w in combination["weights"].items()))


def combination_name(weights: dict[str, float], least: float = 0.15) -> str:
    """``payload_mass^+0.71 · motor_strength_a4^−0.70``: the weights of at least ``least``, largest first."""
    big = sorted(((n, w) for n, w in weights.items() if abs(w) >= least), key=lambda nw: -abs(nw[1]))
    return " · ".join(f"{n}^{w:+.2f}" for n, w in big)


def scenario_yaml(scenario: dict[str, Any], description: str) -> str:
    """A scenario file: ``description`` then the arguments, one per line (JSON values, which YAML reads)."""
    import json

    lines = [f"description: {json.dumps(description, ensure_ascii=False)}"]
    lines += [f"{k}: {json.dumps(v, ensure_ascii=False)}" for k, v in scenario.items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    try:
        loaded = [load_log(p) for p in args.log]
        logs = [LogSignals.from_log(data, meta) for data, meta in loaded]
        for path, (_, meta) in zip(args.log, loaded, strict=True):
            if meta.get("env_id", args.env) != args.env:
                raise ValueError(f"{path} was recorded on {meta['env_id']}, not {args.env}")
        if len({log.n_arm for log in logs}) != 1:
            raise ValueError("the logs have different numbers of arm joints")
        n_arm = logs[0].n_arm
        truths = [truth_of(meta, args.env, n_arm) for _, meta in loaded]  # before the fit: refuses a misplaced payload
        from omni_gym.config import load_scenario

        prior = load_scenario(args.prior, args.env)
        started = time.time()
        fit, rigid, sims = identify(logs, args.env, fixed=args.fixed, cutoff=args.cutoff, refine=not args.no_refine,
                                    window=args.window, max_windows=args.max_windows, nthread=args.threads,
                                    starts=args.starts, start_fits=args.start_fits)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    seconds = time.time() - started
    out.mkdir(parents=True, exist_ok=True)
    truth = truths[0] if truths[0] is not None and all(t == truths[0] for t in truths) else None
    action_delays = [max(0, d - int(meta.get("latency", 0))) for d, (_, meta) in zip(fit.delay, loaded, strict=True)]
    names = ", ".join(Path(p).name for p in args.log)
    (out / "identified.yaml").write_text(scenario_yaml(
        scenario_of(fit.values, args.env, action_delays, prior=prior),
        f"The robot identified by baselines.identify from {names}; motor_strength per motor (FL, FR, RL, RR"
        f"{', then the arm joints' if n_arm else ''})."))
    (out / "identified_randomized.yaml").write_text(scenario_yaml(
        scenario_of(fit.values, args.env, action_delays, args.spread, prior, fit.sensitivity),
        f"Training randomization centred on the robot identified from {names}: ±{100 * args.spread:g} % around "
        f"each identified value; what the logs could not tell, and the sensing, from scenario {args.prior!r}."))

    rows = []
    for name in [*args.fixed, *fit.names]:
        v = fit.values[name]
        row = {"name": name, "value": v, "interval": fit.interval.get(name), "fixed": name in args.fixed,
               "sensitivity": fit.sensitivity.get(name)}
        if truth is not None:
            t = truth[name]
            lo, hi = parameter_space(args.env, "rollers", n_arm)[name][1:]
            row.update(truth=t, error=v - t, relative_error=(v - t) / t if t else None,
                       error_of_range=(v - t) / (hi - lo))
        rows.append(row)
    combos = []
    if args.env == VEHICLE:  # what the base's motion pins down where payload and strength trade off
        ef = effective_inertia(args.env, fit.values)
        et = effective_inertia(args.env, truth) if truth is not None else None
        for key in [k for k in ("mass_x", "yaw_inertia", "floor_grip") if k in ef and (et is None or k in et)]:
            combos.append({"name": f"effective_{key}", "value": ef[key], **({} if et is None else
                           {"truth": et[key], "relative_error": ef[key] / et[key] - 1})})
    pinned = [{"weights": c["weights"], "sensitivity": c["sensitivity"],
               "identified": bool(c["sensitivity"] >= IDENTIFIABLE),
               **({} if truth is None else {"error": combination_error(c, fit.values, truth)})}
              for c in fit.combinations]
    true_delays = [meta.get("total_delay_periods") for _, meta in loaded]
    report = {"env_id": args.env, "logs": args.log, "seconds": round(seconds, 1), "parameters": rows,
              "delay_periods": fit.delay, "true_delay_periods": true_delays, "action_delay": action_delays,
              "confounded": fit.confounded, "combinations": combos, "pinned": pinned,
              "rigid_model_rms": {"start": fit.rms_start.tolist(), "fit": fit.rms_fit.tolist()},
              "iterations": fit.iterations, "refined": not args.no_refine, "refinement_minima": fit.start_costs,
              "start_fits": [{"before": b, "after": a} for b, a in fit.start_fits],
              "slip_tests": fit.floor,
              "slipping_windows": [{"starts_s": [round(float(t), 3) for t in sim.slip_starts * sim.log.period],
                                    "windows": int(sim.n_windows), "handling": sim.slipping} for sim in sims],
              "command": "python -m baselines.identify "
              + " ".join(argv or sys.argv[1:])}
    write_json(out / "fit.json", report)
    (out / "report.md").write_text(report_markdown(report))
    if not args.no_plots:
        plot(out, fit, rigid[0], sims[0] if sims else None, args.env)
    print(report_markdown(report))
    plots = "" if args.no_plots else ", forces.png, windows.png"
    print(f"wrote {out / 'identified.yaml'}, report.md, fit.json{plots}")
    return 0


def _slipping_lines(logs: list[dict[str, Any]]) -> list[str]:
    """The report's lines on the windows that would start where the wheels slip, per log that has any."""
    handling = {"drop": "those are left out", "mocap": "those start from the motion capture's twist",
                "keep": "those start from the wheels' twist all the same"}
    lines = []
    for k, w in enumerate(logs):
        if w["starts_s"]:
            lines += ["", f"Log {k + 1}: the wheels slip (their twist and the motion capture's disagree: "
                      f"omni_gym.identify.SLIP_TWIST) where windows would start at "
                      f"{', '.join(f'{t:g}' for t in w['starts_s'])} s; {handling[w.get('handling', 'drop')]} "
                      f"({w['windows']} windows fitted)."]
    return lines


def report_markdown(r: dict[str, Any]) -> str:
    sim = any("truth" in row for row in r["parameters"])
    head = "| parameter | identified | ± 95 % (of its value) | residual rise at ±10 % of its range |" + (
        " truth | error | error / range |" if sim else "")
    lines = [f"# Identified: {r['env_id']}", "", f"From {', '.join(r['logs'])} in {r['seconds']} s "
             f"({'rigid model, then re-simulated windows' if r['refined'] else 'rigid model only'})."
             + (f" The refinement started from {len(r['refinement_minima'])} points and reached residuals of "
                + ", ".join(f"{c:,.0f}" for c in r["refinement_minima"]) + "; the lowest is kept."
                if len(r.get("refinement_minima", [])) > 1 else "")
             + (" Each window's start velocities were fitted to its signals "
                + ", then ".join(f"(its misfit {f['before']:,.0f} → {f['after']:,.0f})" for f in r["start_fits"]) + "."
                if r.get("start_fits") else ""), "",
             f"Delay (control periods, from the currents): {r['delay_periods']}"
             + (f"; truth {r['true_delay_periods']}" if any(d is not None for d in r['true_delay_periods']) else ""),
             *_slipping_lines(r.get("slipping_windows", [])),
             "", head, "|---|---:|---:|---:|" + ("---:|---:|---:|" if sim else "")]
    for row in r["parameters"]:
        ci = "fixed" if row["fixed"] else ("∞" if row["interval"] is None or not math.isfinite(row["interval"])
                                           else f"{row['interval']:.3g}" + (
                                               f" ({100 * row['interval'] / abs(row['value']):.1f} %)"
                                               if row["value"] else ""))
        rise = "–" if row["sensitivity"] is None else f"{100 * row['sensitivity']:.0f} %" + (
            " (not identifiable)" if row["sensitivity"] < IDENTIFIABLE else "")
        line = f"| {row['name']} | {row['value']:.4g} | {ci} | {rise} |"
        if sim:
            rel = "–" if row.get("relative_error") is None else f"{100 * row['relative_error']:+.1f} %"
            line += f" {row['truth']:.4g} | {rel} | {100 * row['error_of_range']:+.1f} % |"
        lines.append(line)
    if r["combinations"]:
        lines += ["", "The base's inertia over the wheels' mean motor strength (kg, kg·m²; a heavier payload and "
                  "weaker motors slow the base alike, this is what its motion measures; the floor's grip, the "
                  "friction times the robot's weight over the mean strength, is what a slip test measures):", ""]
        for c in r["combinations"]:
            lines.append(f"- {c['name']}: {c['value']:.4g}" + (f" (truth {c['truth']:.4g}, "
                         f"{100 * c['relative_error']:+.1f} %)" if "truth" in c else ""))
    if r.get("pinned"):
        lines += ["", "What the logs pin down (omni_gym.identify.combinations): the fit's curvature in units of each "
                  "parameter's value, stiffest combination first. A combination Π pᵢ^wᵢ (weights below 0.15 left "
                  "out of its name) is identified when moving along it by a tenth raises the residual by at least "
                  f"{100 * IDENTIFIABLE:.0f} %; where it is not, the logs measure only the others.", "",
                  "| combination | residual rise at ±10 % | identified |" + (" error |" if sim else ""),
                  "|---|---:|---|" + ("---:|" if sim else "")]
        for c in r["pinned"]:
            rise = "–" if not math.isfinite(c["sensitivity"]) else f"{100 * c['sensitivity']:.3g} %"
            lines.append(f"| {combination_name(c['weights'])} | {rise} | {'yes' if c['identified'] else 'no'} |"
                         + (f" {100 * c['error']:+.1f} % |" if sim else ""))
    slip = r.get("slip_tests")
    if slip:
        est = ", ".join("–" if v is None else f"{v:.3f}" for v in slip["per_test"])
        onset = ", ".join("–" if v is None else f"{v:.2f}" for v in slip["onset_s"])
        lines += ["", f"The floor friction is from the log's slip tests (torque along the wheels' null space until "
                  f"they slip): {slip['slipped']} of {slip['tests']} slipped, after {onset} s; each one's estimate "
                  f"{est}; the interval is their spread."]
    lines += ["", "Pairs the logs cannot tell apart (|correlation| > 0.9): "
              + (", ".join(f"{a} & {b} ({c:+.2f})" for a, b, c in r["confounded"]) or "none"),
              "", "A parameter whose move by a tenth of its search range raises the residual's sum of squares by "
              f"less than {100 * IDENTIFIABLE:.0f} % is not identifiable from these logs: its value is a guess.",
              "", "The 95 % intervals assume the residual is white noise; it is not (what the model misses is "
              "correlated in time), so they are lower bounds on the uncertainty: the error column of a simulated "
              "log is the honest measure. Over baselines.identify_study's draws (docs/robot.md, \"How far the "
              "report's intervals go\") they held the truth in 79 of 100 on the vehicle and 84 of 130 on the "
              "whole body, and errors reached 18 and 129 times the half-width.", ""]
    return "\n".join(lines)


def plot(out: Path, fit: Any, rigid: Any, sim: Any, env_id: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = {k: v for k, v in fit.values.items() if k in rigid.space}
    start = rigid.start_values()
    t = rigid.rows * rigid.log.period
    need, got, got0 = rigid.needed(values), rigid.applied(values), rigid.applied(start)
    names = ["Fx (N)", "Fy (N)", "Mz (N·m)"] + [f"joint {j + 1} (N·m)" for j in range(rigid.log.n_arm)]
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.0 * len(names)), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, need[:, i], "k", lw=1, label="needed by the motion")
        ax.plot(t, got0[:, i], "C1", lw=0.8, alpha=0.7, label="applied, start values")
        ax.plot(t, got[:, i], "C0", lw=0.8, label="applied, identified")
        ax.set_ylabel(names[i], fontsize=8)
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle(f"{env_id}: generalized forces, rigid model (low-passed)")
    fig.tight_layout()
    fig.savefig(out / "forces.png", dpi=90)
    plt.close(fig)
    if sim is None:
        return
    space = parameter_space(env_id, "rollers", rigid.log.n_arm)
    pred = sim.simulate([{k: v[0] for k, v in space.items()}, fit.values])
    labels = ["wheel FL (rad)", "x (m)", "y (m)", "ψ (rad)"]
    cols = [0, 4, 5, 6]
    fig, axes = plt.subplots(len(cols), 3, figsize=(11, 8), sharex="col")
    for c, w in enumerate(np.linspace(0, sim.n_windows - 1, 3).round().astype(int)):
        tw = (sim.starts[w] + np.arange(1, sim.W + 1)) * sim.log.period
        for r, (col, lab) in enumerate(zip(cols, labels, strict=True)):
            ax = axes[r, c]
            ax.plot(tw, sim.measured[w, :, col], "k", lw=1.2, label="measured")
            ax.plot(tw, pred[0, w, :, col], "C1", lw=0.8, label="start values")
            ax.plot(tw, pred[1, w, :, col], "C0", lw=0.8, label="identified")
            if c == 0:
                ax.set_ylabel(lab, fontsize=8)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{env_id}: re-simulated windows on the rollers plant")
    fig.tight_layout()
    fig.savefig(out / "windows.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
