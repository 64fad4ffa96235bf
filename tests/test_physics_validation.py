"""Physics validation of τ = J_b⁺·F (omni_gym.validation): the base must accelerate at M_eff⁻¹·F.

Limits from the validation issue, defined once in :mod:`omni_gym.validation`:
rollers plant |ratio − 1| ≤ 4 % (Fx, Fy), 6 % (Mz), direction ≤ 1°, unwanted yaw after 1 s of a 20 N
push ≤ 1°; ideal plant |ratio − 1| ≤ 0.5 %; the two M_eff computations agree; the roller contacts
dissipate a little (< 10 %) and never hand energy back.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from omni_gym import validation as v
from omni_gym.robot.params import DEFAULT_PARAMS

WRENCHES = v.VALIDATION_WRENCHES
FORCE_WRENCHES = tuple(w for w in WRENCHES if w[0] or w[1])


def _id(w: tuple[float, float, float]) -> str:
    return ",".join(f"{a}={x:g}" for a, x in zip(v.AXES, w, strict=True) if x)


@pytest.fixture(scope="module")
def results() -> dict[tuple[str, tuple[float, float, float]], v.PushResult]:
    """Every push of validate_all, run once (about 0.5 s)."""
    return {(r.wheel_model, r.wrench): r for r in v.validate_all()}


# ----------------------------------------------------------------------------- rollers plant
@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_rollers_acceleration_matches_prediction(results, wrench):
    r = results["rollers", wrench]
    for i in r.commanded_axes:
        tol = v.RATIO_TOL_MOMENT if i == 2 else v.RATIO_TOL_FORCE
        assert abs(r.ratio[i] - 1.0) <= tol, (
            f"{v.AXES[i]}: measured {r.measured_acc[i]:.4f} vs predicted {r.predicted_acc[i]:.4f}")


@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_rollers_acceleration_direction(results, wrench):
    r = results["rollers", wrench]
    assert r.direction_error_deg <= v.DIRECTION_TOL_DEG, (r.measured_acc, r.predicted_acc)


@pytest.mark.parametrize("wrench", FORCE_WRENCHES, ids=_id)
def test_rollers_unwanted_yaw(results, wrench):
    r = results["rollers", wrench]
    assert r.yaw_duration == pytest.approx(1.0)
    assert r.unwanted_yaw_deg <= v.UNWANTED_YAW_TOL_DEG, (r.yaw_after, r.ideal_yaw_after)


@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_rollers_criteria_all_pass(results, wrench):
    failed = [c for c in v.criteria(results["rollers", wrench]) if not c.passed]
    assert not failed


# ----------------------------------------------------------------------------- ideal plant
@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_ideal_acceleration_matches_prediction(results, wrench):
    r = results["ideal", wrench]
    for i in r.commanded_axes:
        assert abs(r.ratio[i] - 1.0) <= v.RATIO_TOL_IDEAL
    assert r.direction_error_deg <= v.DIRECTION_TOL_DEG
    assert r.unwanted_yaw_deg == 0.0


@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_both_plants_share_the_ideal_reference(results, wrench):
    ro, ide = results["rollers", wrench], results["ideal", wrench]
    assert ro.ideal_yaw_after == ide.yaw_after
    np.testing.assert_array_equal(ro.wheel_torques, ide.wheel_torques)


# ----------------------------------------------------------------------------- effective inertia
def test_meff_wheel_spin_matches_ideal_armature():
    """The spin part of Gᵀ M G is exactly the ideal plant's armature I_w·diag(J_b·J_bᵀ)."""
    spin, armature = v.wheel_spin_inertia()
    np.testing.assert_allclose(spin, armature, rtol=0, atol=v.SPIN_RTOL * armature.max())


def test_meff_is_symmetric_positive_definite(results):
    r = results["rollers", WRENCHES[0]]
    Mi = r.M_eff_ideal
    assert np.allclose(Mi, Mi.T) and np.all(np.linalg.eigvalsh(Mi) > 0)


def test_meff_two_ways_agree(results):
    """The ideal plant's mass matrix (armature = wheel spin) equals Gᵀ M G of the rollers model."""
    r = results["rollers", WRENCHES[0]]
    assert v.meff_mismatch(r.M_eff_ideal, r.M_eff_rollers) <= v.MEFF_RTOL
    assert all(c.passed for c in v.meff_criteria(r.M_eff_ideal, r.M_eff_rollers))


# ----------------------------------------------------------------------------- energy
@pytest.mark.parametrize("wrench", WRENCHES, ids=_id)
def test_power_balance_rollers(wrench):
    """Σ∫τ_i ω_i dt − ΔKE over 0.5 s is non-negative and under 10 % of the work (about 2–6 %)."""
    b = v.power_balance(wrench, duration=0.5)
    assert b.work_in > 0
    assert 0.0 <= b.lost_fraction <= v.POWER_LOSS_TOL, b
    assert b.min_window_loss >= 0.0, b  # no 50 ms window in which the contacts give energy back
    assert abs(b.delta_potential) <= 0.01 * b.work_in  # the base stays on its contacts


# ----------------------------------------------------------------------------- contact settings
def test_default_mujoco_contact_loses_more_force(results):
    """MuJoCo's default contact (solref 0.02 1, solimp 0.9 0.95 0.001) loses far more force."""
    soft = dataclasses.replace(DEFAULT_PARAMS, contact=dataclasses.replace(
        DEFAULT_PARAMS.contact, solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001)))
    for w in WRENCHES:
        stiff = results["rollers", w]
        r = v.push_test(w, params=soft)
        for i in r.commanded_axes:
            assert r.ratio[i] < stiff.ratio[i] - 0.05, (w, r.ratio[i], stiff.ratio[i])
            assert r.ratio[i] < 0.92
    assert v.power_balance(params=soft).lost_fraction > 2 * v.power_balance().lost_fraction


# ----------------------------------------------------------------------------- script
def test_validate_mapping_script_runs():
    """Smoke run of the real command line; exit status 1 exactly when a criterion is reported."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-m", "baselines.validate_mapping"], cwd=root,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode in (0, 1), out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith(("rollers ", "ideal "))]
    assert len(rows) == 2 * len(WRENCHES), out.stdout
    assert "M_eff from the ideal plant" in out.stdout and "Energy balance" in out.stdout
    assert (out.returncode == 1) == ("  FAIL " in out.stdout)
