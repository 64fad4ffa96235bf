"""Validate the force mapping J_b⁺ in simulation: push tests on the rollers and the ideal plant.

Each push applies constant wheel torques τ = J_b⁺·F from rest and compares the mean body-frame
acceleration over the first 0.25 s with M_eff⁻¹·F (M_eff: planar inertia including the wheels'
spin), then reads the yaw after 1 s against the same push on the ideal plant. Also prints both M_eff
computations and the energy balance of a push. Exits with status 1 if any criterion fails.

    python -m baselines.validate_mapping
    python -m baselines.validate_mapping --arm fixed --duration 0.25 --yaw-duration 1.0

The measurements and the limits live in :mod:`omni_gym.validation`.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

from omni_gym.validation import (
    criteria,
    meff_criteria,
    power_balance,
    power_criteria,
    validate_all,
    wheel_spin_inertia,
)


@dataclass
class Args:
    arm: str = "fixed"
    """arm model: "fixed" (welded at home, what the limits are for) or "joints" (unactuated)"""
    duration: float = 0.25
    """acceleration averaging window (s)"""
    yaw_duration: float = 1.0
    """time at which the yaw is compared with the ideal plant (s)"""
    power_duration: float = 0.5
    """length of the energy-balance push (s)"""


def parse_args() -> Args:
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arm", choices=("fixed", "joints"), default=d.arm)
    p.add_argument("--duration", type=float, default=d.duration)
    p.add_argument("--yaw-duration", type=float, default=d.yaw_duration)
    p.add_argument("--power-duration", type=float, default=d.power_duration)
    return Args(**vars(p.parse_args()))


def vec(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:+.4f}" for v in x) + ")"


def verdict(passed: bool) -> str:
    return "PASS" if passed else "FAIL"


if __name__ == "__main__":
    args = parse_args()
    np.set_printoptions(precision=6, suppress=True)
    t0 = time.perf_counter()
    failures: list[str] = []

    # ---- push tests
    results = validate_all(arm=args.arm, duration=args.duration, yaw_duration=args.yaw_duration)
    print(f"Push tests, arm={args.arm}: τ = J_b⁺F from rest; acceleration = Δν/{args.duration:g} s "
          f"(ax, ay [m/s²], α [rad/s²]); yaw at {args.yaw_duration:g} s")
    header = (f"{'model':<8} {'wrench':<7} {'predicted acc':<28} {'measured acc':<28} {'ratio':>7} "
              f"{'dir err°':>8} {'unw. yaw°':>9}  criteria")
    print(header)
    print("-" * len(header))
    for r in results:
        ratio = " ".join(f"{r.ratio[i]:.4f}" for i in r.commanded_axes)
        unwanted = "-" if r.wheel_model == "ideal" else f"{r.unwanted_yaw_deg:.3f}"
        checks = criteria(r)
        marks = ", ".join(f"{c.name.split(' [')[0]} {verdict(c.passed)}" for c in checks)
        print(f"{r.wheel_model:<8} {r.label:<7} {vec(r.predicted_acc):<28} "
              f"{vec(r.measured_acc):<28} {ratio:>7} {r.direction_error_deg:>8.3f} "
              f"{unwanted:>9}  {marks}")
        failures += [f"{r.wheel_model} {r.label}: {c.name} = {c.value:.4g} > {c.limit:g}"
                     for c in checks if not c.passed]
    print("limits: rollers |ratio−1| ≤ 4 % (Fx, Fy), 6 % (Mz), direction ≤ 1°, unwanted yaw ≤ 1° "
          "(force pushes); ideal |ratio−1| ≤ 0.5 %, direction ≤ 1°")
    print("yaw after the push [rad], rollers / ideal: " + "; ".join(
        f"{r.label} {r.yaw_after:+.4f} / {r.ideal_yaw_after:+.4f}"
        for r in results if r.wheel_model == "rollers"))

    # ---- effective inertia, two ways
    M_ideal, M_rollers = results[0].M_eff_ideal, results[0].M_eff_rollers
    print("\nM_eff from the ideal plant (mj_fullM, base armature = wheel spin) [kg, kg·m, kg·m²]:")
    print(M_ideal)
    print("M_eff from the rollers model, Gᵀ M G with rollers frozen:")
    print(M_rollers)
    print("difference ideal − rollers:")
    with np.printoptions(precision=3, suppress=False):
        print(M_ideal - M_rollers)
    spin, armature = wheel_spin_inertia(arm=args.arm)
    print("wheel spin part of Gᵀ M G (diagonal) vs ideal armature: "
          f"{vec(np.diag(spin))} vs {vec(np.diag(armature))}")
    for c in meff_criteria(M_ideal, M_rollers, arm=args.arm):
        print(f"  {c.name}: {c.value:.3e} (limit {c.limit:g}) {verdict(c.passed)}")
        if not c.passed:
            failures.append(f"{c.name} = {c.value:.3e} > {c.limit:g}")

    # ---- energy balance
    print(f"\nEnergy balance over {args.power_duration:g} s on the rollers plant "
          "(work Σ∫τω dt vs ΔKE from mjENBL_ENERGY):")
    for w in ((20.0, 0.0, 0.0), (0.0, 20.0, 0.0), (0.0, 0.0, 5.0)):
        b = power_balance(w, duration=args.power_duration, arm=args.arm)
        checks = power_criteria(b)
        print(f"  F = {w}: work {b.work_in:.4f} J, ΔKE {b.delta_kinetic:.4f} J, "
              f"ΔPE {b.delta_potential:+.5f} J, lost {100 * b.lost_fraction:.2f} % "
              f"(smallest {b.window * 1e3:.0f} ms window {100 * b.min_window_loss:.2f} %)  "
              + ", ".join(f"{c.name} {verdict(c.passed)}" for c in checks))
        failures += [f"energy F = {w}: {c.name} = {c.value:.4g} (limit {c.limit:g})"
                     for c in checks if not c.passed]

    print(f"\n{len(failures)} criteria failed ({time.perf_counter() - t0:.1f} s)")
    for f in failures:
        print(f"  FAIL {f}")
    sys.exit(1 if failures else 0)
