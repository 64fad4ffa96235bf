"""Reproduce the paper's simulation (§5, figs. 3-5) and experiment (§6, figs. 7-8) by the baseline.

Runs the paper's computed-torque controller (``omni_gym.make_baseline``) on both tasks under nominal
conditions (no reset noise, seed 0, the paper's durations), on each wheel model:

- whole body, ``omni_gym/YoubotWholeBodyTracking-v0`` (30 s): end-effector setpoint until 15 s, then
  a lemniscate at constant height and orientation;
- vehicle, ``omni_gym/YoubotBaseTracking-v0`` (45 s): lemniscate until 25 s, regulation to the
  origin until the base is within 5 mm of it, then a circle.

Writes to ``--out``:

- the paper's figures, rollers vs ideal on the same axes, stage switches as vertical dotted lines:
  ``fig3a_wholebody_path.png`` (end-effector xy path), ``fig3b_wholebody_error.png`` (position
  and orientation error), ``fig4_wholebody_base_forces.png`` (Fx, Fy, Mz),
  ``fig5_wholebody_wheel_torques.png``, ``fig7a_vehicle_path.png`` (base xy path),
  ``fig7b_vehicle_error.png`` (x, y, ψ errors), ``fig8_vehicle_wheel_torques.png`` (panel a: FL,
  FR; panel b: RL, RR);
- ``metrics.md`` and ``metrics.json``: per task × wheel model × stage (and the whole episode), RMS
  and max position/orientation error over all steps and without the first ``--transient`` s after
  t = 0 and each stage switch, settling times, the error at the stage's end, peak and RMS wheel
  torque, fractions of saturated steps; for the vehicle also the final regulation error and the
  stage-2 duration; and the issue's targets, checked;
- ``trajectory_<task>_<wheel model>.npz``: the per-step records the figures and metrics come from.

Each record is taken after an env step: ``time`` is the simulated time of the new state, errors
are of that state, and torques are those applied during the step that led to it.

    python -m baselines.reproduce_paper --out runs/paper          # full durations, ~10 s
    python -m baselines.reproduce_paper --quick --out /tmp/paper   # 1/10 durations, smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import matplotlib
import mujoco
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import omni_gym  # noqa: E402
from omni_gym.rollout import run_episode

WHEEL_MODELS = ("rollers", "ideal")
WHEEL_NAMES = ("FL", "FR", "RL", "RR")
COLORS = {"rollers": "tab:blue", "ideal": "tab:orange"}
# rollers drawn first and wider, so that the ideal model's curve on top does not hide it
STYLE = {"rollers": {"color": COLORS["rollers"], "linewidth": 1.6},
         "ideal": {"color": COLORS["ideal"], "linewidth": 0.9}}
# fig. 8: two wheels per panel; rollers light (their contact ripple), ideal dark on top
WHEEL_COLORS = {"rollers": ("tab:green", "tab:red"), "ideal": ("darkgreen", "darkred")}
REF_STYLE = {"color": "k", "linestyle": "--", "linewidth": 0.9, "zorder": 4}  # on top
TASKS = {
    "wholebody": {
        "env_id": "omni_gym/YoubotWholeBodyTracking-v0",
        "duration": 30.0,
        "switch": {"regulation_end": 15.0},
        "stages": {1: "setpoint", 2: "lemniscate"},
    },
    "vehicle": {
        "env_id": "omni_gym/YoubotBaseTracking-v0",
        "duration": 45.0,
        "switch": {"tracking_end": 25.0},
        "stages": {1: "lemniscate", 2: "regulation", 3: "circle"},
    },
}


# ----------------------------------------------------------------------------- arguments
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("runs/paper"),
                   help="output folder for figures, metrics and trajectories")
    p.add_argument("--wheel-models", nargs="+", choices=WHEEL_MODELS, default=list(WHEEL_MODELS),
                   help="wheel models to run (each task runs on each)")
    p.add_argument("--tasks", nargs="+", choices=tuple(TASKS), default=list(TASKS),
                   help="tasks to run")
    p.add_argument("--duration-scale", type=float, default=None,
                   help="scale episode durations and stage-switch times (1; 0.1 with --quick)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: --duration-scale 0.1 unless given")
    p.add_argument("--seed", type=int, default=0, help="reset seed (no reset noise either way)")
    p.add_argument("--transient", type=float, default=2.0,
                   help="seconds after t = 0 and each stage switch left out of the 'after' metrics")
    p.add_argument("--settle-position", type=float, default=0.01,
                   help="position-error threshold of the settling time (m)")
    p.add_argument("--settle-orientation", type=float, default=0.05,
                   help="orientation-error threshold of the settling time (rad)")
    p.add_argument("--dpi", type=int, default=130, help="resolution of the PNG figures")
    args = p.parse_args(argv)
    if args.duration_scale is None:
        args.duration_scale = 0.1 if args.quick else 1.0
    if not args.duration_scale > 0 or args.transient < 0:
        p.error("--duration-scale must be > 0 and --transient ≥ 0")
    return args


# ----------------------------------------------------------------------------- rollout
def make_env(task: str, wheel_model: str, scale: float) -> gym.Env:
    spec = TASKS[task]
    switch = {k: v * scale for k, v in spec["switch"].items()}
    return gym.make(spec["env_id"], wheel_model=wheel_model, reset_noise_scale=0.0,
                    episode_duration=spec["duration"] * scale, **switch)


def rollout(env: gym.Env, policy, seed: int) -> dict[str, np.ndarray]:
    """One episode; per-step records (after each step) as arrays."""
    scale = env.unwrapped.action_scale
    saturated: list[bool] = []

    def act(obs):
        action = policy(obs)
        # the policy clips its own command to ±1 before the env sees it: record that separately
        li = policy.last_info  # without "wrench" when the observation was not finite
        hit = False
        if "wrench" in li:
            tau = li["generalized_force"]
            hit = bool(np.any(np.abs(np.concatenate([li["wrench"], tau[3:]]) / scale) > 1.0))
        saturated.append(hit)
        return action

    keys = ("time", "stage", "base_pose", "reference", "position_error", "orientation_error",
            "generalized_force", "wheel_torques", "action_clipped", "ee_position")
    ep = run_episode(env, act, seed=seed, record=keys, defaults={"ee_position": np.full(3, np.nan)})
    if ep.last_info.get("diverged"):
        print(f"  warning: simulation diverged at t = {ep.last_info['time']:.2f} s")
    rec = {k: np.asarray(ep[k], dtype=float if k != "stage" else int) for k in keys}
    rec["command_saturated"] = np.asarray(saturated, dtype=float)
    rec["action_clipped"] = rec["action_clipped"].astype(bool)
    rec["command_saturated"] = rec["command_saturated"].astype(bool)
    # signed pose errors (x − x_d, y − y_d, wrap(ψ − ψ_d)); the vehicle's reference is (x, y, ψ)
    e = rec["base_pose"] - rec["reference"]
    e[:, 2] = np.remainder(e[:, 2] + np.pi, 2 * np.pi) - np.pi
    rec["pose_error"] = e
    return rec


# ----------------------------------------------------------------------------- metrics
def stage_spans(rec: dict[str, np.ndarray]) -> list[tuple[int, int, int, float, float]]:
    """(stage, first index, end index, t_start, t_end): t_start 0 or the stage's first step."""
    t, st = rec["time"], rec["stage"]
    cuts = [0, *(np.flatnonzero(np.diff(st)) + 1).tolist(), len(st)]
    spans = []
    for k, (i0, i1) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
        t0 = 0.0 if k == 0 else float(t[i0])
        t1 = float(t[i1]) if i1 < len(t) else float(t[-1])
        spans.append((int(st[i0]), i0, i1, t0, t1))
    return spans


def switch_times(rec: dict[str, np.ndarray]) -> list[float]:
    return [t0 for _, _, _, t0, _ in stage_spans(rec)[1:]]


def rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else None


def peak(x: np.ndarray) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def settling_time(t: np.ndarray, err: np.ndarray, threshold: float, t0: float) -> float | None:
    """Time after t0 from which err stays below threshold to the end of the span; None if never."""
    above = np.flatnonzero(err >= threshold)
    if above.size == 0:
        return 0.0
    if above[-1] == len(err) - 1:
        return None
    return float(t[above[-1] + 1] - t0)


def error_set(pos: np.ndarray, ori: np.ndarray) -> dict[str, float | None]:
    return {"rms_position_error_m": rms(pos), "max_position_error_m": peak(pos),
            "rms_orientation_error_rad": rms(ori), "max_orientation_error_rad": peak(ori)}


def span_metrics(rec, i0, i1, t0, t1, stage, args, after_mask) -> dict:
    t = rec["time"][i0:i1]
    pos, ori = rec["position_error"][i0:i1], rec["orientation_error"][i0:i1]
    keep = after_mask[i0:i1]
    tau = rec["wheel_torques"][i0:i1]
    return {
        "stage": stage, "t_start_s": t0, "t_end_s": t1, "duration_s": t1 - t0,
        "steps": int(i1 - i0),
        "all": error_set(pos, ori),
        "after_transient": error_set(pos[keep], ori[keep]),
        "settling_time_position_s": settling_time(t, pos, args.settle_position, t0),
        "settling_time_orientation_s": settling_time(t, ori, args.settle_orientation, t0),
        "end_position_error_m": float(pos[-1]), "end_orientation_error_rad": float(ori[-1]),
        "peak_wheel_torque_Nm": peak(tau), "rms_wheel_torque_Nm": rms(tau),
        "action_clipped_fraction": float(np.mean(rec["action_clipped"][i0:i1])),
        "command_saturated_fraction": float(np.mean(rec["command_saturated"][i0:i1])),
    }


def task_metrics(task: str, rec: dict[str, np.ndarray], args) -> dict:
    spans = stage_spans(rec)
    t = rec["time"]
    after = np.ones(len(t), dtype=bool)
    for _, _, _, t0, _ in spans:
        after &= ~((t >= t0) & (t < t0 + args.transient))
    out = {"stages": {str(s): span_metrics(rec, i0, i1, t0, t1, s, args, after)
                      for s, i0, i1, t0, t1 in spans}}
    out["episode"] = span_metrics(rec, 0, len(t), 0.0, float(t[-1]), "all", args, after)
    if task == "vehicle":
        # regulation error at the end of stage 2: the base's distance from the origin when stage 3
        # starts (below origin_tolerance by construction), or at the episode's end without stage 3
        s2 = [s for s in spans if s[0] == 2]
        reg_err, reg_dur = None, None
        if s2:
            _, i0, i1, t0, t1 = s2[0]
            j = i1 if i1 < len(t) else i1 - 1
            reg_err = float(np.hypot(*rec["base_pose"][j, :2]))
            reg_dur = t1 - t0
        out["final_regulation_error_m"] = reg_err
        out["stage2_duration_s"] = reg_dur
        out["stage3_reached"] = any(s[0] == 3 for s in spans)
    return out


def check_targets(results: dict) -> list[dict]:
    """The issue's targets, for every wheel model run."""
    checks = []

    def add(name, value, limit):
        ok = None if value is None else bool(value < limit)
        checks.append({"target": name, "value": value, "limit": limit, "pass": ok})

    for wm, m in results.get("vehicle", {}).items():
        st1 = m["stages"].get("1", {}).get("after_transient", {})
        add(f"vehicle/{wm}: stage-1 RMS position error after transient (m)",
            st1.get("rms_position_error_m"), 0.01)
        add(f"vehicle/{wm}: final regulation error (m)", m["final_regulation_error_m"], 0.005)
        add(f"vehicle/{wm}: stage-1 RMS yaw error after transient (rad)",
            st1.get("rms_orientation_error_rad"), 0.01)
        add(f"vehicle/{wm}: episode RMS yaw error after transients (rad)",
            m["episode"]["after_transient"]["rms_orientation_error_rad"], 0.01)
    for wm, m in results.get("wholebody", {}).items():
        st1 = m["stages"].get("1")
        add(f"wholebody/{wm}: EE position error at end of stage 1 (m)",
            st1 and st1["end_position_error_m"], 0.01)
        add(f"wholebody/{wm}: EE orientation error at end of stage 1 (rad)",
            st1 and st1["end_orientation_error_rad"], 0.05)
    return checks


def fmt(x, factor=1.0, digits=1) -> str:
    return "—" if x is None else f"{x * factor:.{digits}f}"


# columns of the Markdown table: (header, key in a span's metrics, factor, digits)
ERROR_COLUMNS = [("RMS pos", "rms_position_error_m", 1e3), ("max pos", "max_position_error_m", 1e3),
                 ("RMS ori", "rms_orientation_error_rad", 1e3),
                 ("max ori", "max_orientation_error_rad", 1e3)]
OTHER_COLUMNS = [("settle pos (s)", "settling_time_position_s", 1.0),
                 ("settle ori (s)", "settling_time_orientation_s", 1.0),
                 ("end pos", "end_position_error_m", 1e3),
                 ("end ori", "end_orientation_error_rad", 1e3),
                 ("peak τ", "peak_wheel_torque_Nm", 1.0), ("RMS τ", "rms_wheel_torque_Nm", 1.0),
                 ("clip %", "action_clipped_fraction", 100.0),
                 ("cmd sat %", "command_saturated_fraction", 100.0)]


def metrics_markdown(results: dict, checks: list[dict], args) -> str:
    headers = ["task", "wheels", "stage", "t (s)", *(h for h, _, _ in ERROR_COLUMNS),
               *(f"{h} after" for h, _, _ in ERROR_COLUMNS), *(h for h, _, _ in OTHER_COLUMNS)]
    lines = [
        f"Baseline controller, nominal conditions (reset noise 0, seed {args.seed}), duration "
        f"scale {args.duration_scale:g}. Errors in mm and mrad; 'after' columns leave out the "
        f"first {args.transient:g} s of the episode and after each stage switch. Settling: time "
        f"after the stage start from which the error stays below {1e3 * args.settle_position:g} "
        f"mm / {1e3 * args.settle_orientation:g} mrad to the stage's end (— never). 'end': error "
        "at the stage's last step. τ: wheel torques applied (N·m, info['wheel_torques']). clip: "
        "the env's action_clipped (wheel torques scaled into ±τ_max and the back-EMF envelope); "
        "cmd sat: the policy clipped its own command to ±1 before the env saw it (% of steps).",
        "",
        "| " + " | ".join(headers) + " |",
        "|---|---|---|---|" + "---:|" * (len(headers) - 4),
    ]
    for task, per_wheel in results.items():
        for wm, m in per_wheel.items():
            rows = [(f"{s} {TASKS[task]['stages'].get(int(s), '')}", v)
                    for s, v in m["stages"].items()]
            rows.append(("all", m["episode"]))
            for label, v in rows:
                cells = [task, wm, label, f"{v['t_start_s']:.2f}–{v['t_end_s']:.2f}"]
                for part in ("all", "after_transient"):
                    cells += [fmt(v[part][key], f, 2) for _, key, f in ERROR_COLUMNS]
                cells += [fmt(v[key], f, 2 if f != 100.0 else 1) for _, key, f in OTHER_COLUMNS]
                lines.append("| " + " | ".join(cells) + " |")
    vehicle = results.get("vehicle", {})
    if vehicle:
        lines += ["", "| vehicle | final regulation error (mm) | stage-2 duration (s) "
                  "| stage 3 reached |", "|---|---:|---:|---|"]
        for wm, m in vehicle.items():
            at_least = "" if m["stage3_reached"] else "≥ "  # stage 2 lasted to the episode's end
            lines.append(f"| {wm} | {fmt(m['final_regulation_error_m'], 1e3, 2)} "
                         f"| {at_least}{fmt(m['stage2_duration_s'], 1, 2)} "
                         f"| {'yes' if m['stage3_reached'] else 'no'} |")
    lines += ["", "| issue target | value | limit | pass |", "|---|---:|---:|---|"]
    for c in checks:
        verdict = "—" if c["pass"] is None else ("yes" if c["pass"] else "**no**")
        lines.append(f"| {c['target']} | {fmt(c['value'], 1, 5)} | {c['limit']:g} | {verdict} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- figures
def mark_switches(ax, recs: dict) -> None:
    for wm, rec in recs.items():
        for ts in switch_times(rec):
            ax.axvline(ts, color=COLORS[wm], linestyle=":", linewidth=1.0)


def plot_reference_path(ax, rec, label="reference") -> None:
    """The reference's xy path, one curve per stage (the reference jumps at stage switches)."""
    for k, (_, i0, i1, _, _) in enumerate(stage_spans(rec)):
        r = rec["reference"][i0:i1]
        ax.plot(r[:, 0], r[:, 1], **REF_STYLE, label=label if k == 0 else None)
        if np.ptp(r[:, :2], axis=0).max() < 1e-9:  # a setpoint: show it as a marker
            ax.plot(r[0, 0], r[0, 1], "kx", markersize=9, mew=2)


def time_axes(nrows: int, ncols: int = 1, height: float = 2.2, width: float = 9.0):
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height * nrows), sharex=True,
                             squeeze=False)
    return fig, axes


def finish(fig, path: Path, dpi: int) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_torques(axes, recs, wheels, per_wheel_color: bool) -> None:
    """Wheel torques, one panel per entry of ``wheels`` (a tuple of wheel indices)."""
    for ax, idx in zip(axes, wheels, strict=True):
        for wm, rec in recs.items():
            for j, w in enumerate(idx):
                if per_wheel_color:
                    kw = {"color": WHEEL_COLORS[wm][j], "linewidth": 0.8,
                          "alpha": 0.55 if wm == "rollers" else 1.0}
                    label = f"{WHEEL_NAMES[w]} {wm}"
                else:
                    kw, label = STYLE[wm], wm
                ax.plot(rec["time"], rec["wheel_torques"][:, w], label=label, **kw)
        tau_max = 5.0
        for s in (-1, 1):
            ax.axhline(s * tau_max, color="gray", linewidth=0.8, linestyle="-.")
        mark_switches(ax, recs)
        ax.set_ylabel("torque (N·m)")
        ax.grid(alpha=0.3)


def wholebody_figures(recs: dict, out: Path, dpi: int) -> list[Path]:
    paths = []
    any_rec = next(iter(recs.values()))
    # fig. 3a: end-effector xy path
    fig, ax = plt.subplots(figsize=(7, 6))
    plot_reference_path(ax, any_rec)
    for wm, rec in recs.items():
        ee = rec["ee_position"]
        ax.plot(ee[:, 0], ee[:, 1], **STYLE[wm], label=f"end effector, {wm}")
        ax.plot(ee[0, 0], ee[0, 1], "o", color=COLORS[wm], markersize=4)
        for ts in switch_times(rec):
            i = np.searchsorted(rec["time"], ts)
            ax.plot(ee[i, 0], ee[i, 1], "s", color=COLORS[wm], markersize=6, mfc="none")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Fig. 3a: end-effector path in the xy plane (□ stage switch, ○ start)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(out / "fig3a_wholebody_path.png")
    finish(fig, paths[-1], dpi)
    # fig. 3b: position and orientation error
    fig, axes = time_axes(2, height=2.8)
    for wm, rec in recs.items():
        axes[0, 0].semilogy(rec["time"], rec["position_error"], **STYLE[wm], label=wm)
        axes[1, 0].semilogy(rec["time"], rec["orientation_error"], **STYLE[wm], label=wm)
    axes[0, 0].axhline(0.01, color="gray", linestyle="-.", linewidth=0.8, label="1 cm")
    axes[1, 0].axhline(0.05, color="gray", linestyle="-.", linewidth=0.8, label="0.05 rad")
    axes[0, 0].set_ylabel("‖p − p_d‖ (m)")
    axes[1, 0].set_ylabel("orientation error (rad)")
    axes[1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title("Fig. 3b: end-effector error (position norm, rotation angle)")
    for ax in axes[:, 0]:
        mark_switches(ax, recs)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
    paths.append(out / "fig3b_wholebody_error.png")
    finish(fig, paths[-1], dpi)
    # fig. 4: generalized base forces (body frame wrench applied, J_b τ_m)
    fig, axes = time_axes(3)
    for k, (name, unit) in enumerate((("Fx", "N"), ("Fy", "N"), ("Mz", "N·m"))):
        ax = axes[k, 0]
        for wm, rec in recs.items():
            ax.plot(rec["time"], rec["generalized_force"][:, k], **STYLE[wm], label=wm)
        mark_switches(ax, recs)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("Fig. 4: generalized forces of the vehicle (body frame, J_b τ_m)")
    axes[-1, 0].set_xlabel("time (s)")
    paths.append(out / "fig4_wholebody_base_forces.png")
    finish(fig, paths[-1], dpi)
    # fig. 5: the four wheel torques
    fig, axes = time_axes(2, 2, height=2.8, width=11)
    plot_torques(axes.ravel(), recs, [(w,) for w in range(4)], per_wheel_color=False)
    for w, ax in enumerate(axes.ravel()):
        ax.set_title(f"wheel {w + 1} ({WHEEL_NAMES[w]})", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle("Fig. 5: wheel torques (applied; dash-dot: ±τ_max = ±5 N·m)")
    paths.append(out / "fig5_wholebody_wheel_torques.png")
    finish(fig, paths[-1], dpi)
    return paths


def vehicle_figures(recs: dict, out: Path, dpi: int) -> list[Path]:
    paths = []
    any_rec = next(iter(recs.values()))
    # fig. 7a: base xy path
    fig, ax = plt.subplots(figsize=(8, 5.5))
    plot_reference_path(ax, any_rec)
    for wm, rec in recs.items():
        p = rec["base_pose"]
        ax.plot(p[:, 0], p[:, 1], **STYLE[wm], label=f"base, {wm}")
        for ts in switch_times(rec):
            i = np.searchsorted(rec["time"], ts)
            ax.plot(p[i, 0], p[i, 1], "s", color=COLORS[wm], markersize=6, mfc="none")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Fig. 7a: vehicle path in the xy plane (□ stage switch)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(out / "fig7a_vehicle_path.png")
    finish(fig, paths[-1], dpi)
    # fig. 7b: x, y, ψ errors; symlog so that mm-level tracking and the 1 m stage-3 jump both show
    fig, axes = time_axes(3, height=2.5)
    for k, (name, unit, lin) in enumerate((("x − x_d", "m", 1e-3), ("y − y_d", "m", 1e-3),
                                           ("ψ − ψ_d", "rad", 1e-4))):
        ax = axes[k, 0]
        for wm, rec in recs.items():
            ax.plot(rec["time"], rec["pose_error"][:, k], **STYLE[wm], label=wm)
        ax.set_yscale("symlog", linthresh=lin)
        mark_switches(ax, recs)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("Fig. 7b: vehicle pose error (symmetric log scale, linear within ±1 mm / "
                         "±0.1 mrad)", fontsize=10)
    axes[-1, 0].set_xlabel("time (s)")
    paths.append(out / "fig7b_vehicle_error.png")
    finish(fig, paths[-1], dpi)
    # fig. 8: wheel torques, (a) wheels 1-2, (b) wheels 3-4, as the paper splits them
    fig, axes = time_axes(2, height=3.2, width=10)
    plot_torques(axes[:, 0], recs, [(0, 1), (2, 3)], per_wheel_color=True)
    axes[0, 0].set_title("Fig. 8a: wheel torques, wheels 1-2 (FL, FR); light rollers, dark ideal",
                         fontsize=10)
    axes[1, 0].set_title("Fig. 8b: wheel torques, wheels 3-4 (RL, RR)", fontsize=10)
    for ax in axes[:, 0]:
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("time (s)")
    paths.append(out / "fig8_vehicle_wheel_torques.png")
    finish(fig, paths[-1], dpi)
    return paths


FIGURES = {"wholebody": wholebody_figures, "vehicle": vehicle_figures}


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    t_start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"python {platform.python_version()}, mujoco {mujoco.__version__}, "
          f"gymnasium {gym.__version__}, omni_gym {omni_gym.__version__}; "
          f"duration scale {args.duration_scale:g}, seed {args.seed}")

    results: dict[str, dict] = {}
    figures: list[Path] = []
    for task in args.tasks:
        recs = {}
        for wm in [w for w in WHEEL_MODELS if w in args.wheel_models]:
            env = make_env(task, wm, args.duration_scale)
            policy = omni_gym.make_baseline(env)
            t0 = time.perf_counter()
            rec = rollout(env, policy, args.seed)
            env.close()
            print(f"{task:9s} {wm:7s}: {len(rec['time'])} steps, "
                  f"{rec['time'][-1]:.2f} s simulated, {time.perf_counter() - t0:.1f} s wall")
            np.savez_compressed(args.out / f"trajectory_{task}_{wm}.npz", **rec)
            recs[wm] = rec
        results[task] = {wm: task_metrics(task, rec, args) for wm, rec in recs.items()}
        figures += FIGURES[task](recs, args.out, args.dpi)

    checks = check_targets(results)
    table = metrics_markdown(results, checks, args)
    (args.out / "metrics.md").write_text(table)
    wall = time.perf_counter() - t_start
    doc = {"config": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
           "units": "SI: m, rad, s, N·m; fractions of steps in [0, 1]",
           "results": results, "targets": checks, "wall_time_s": wall}
    (args.out / "metrics.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    print()
    print(table)
    for p in figures:
        print(f"wrote {p}")
    print(f"wrote {args.out / 'metrics.md'}, {args.out / 'metrics.json'}")
    print(f"wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
