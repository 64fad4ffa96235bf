"""Smoke test of baselines/reproduce_paper.py, and its metric helpers on synthetic records."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # baselines/ is not packaged: import it from the checkout
    sys.path.insert(0, str(ROOT))
from baselines import reproduce_paper as rp  # noqa: E402

FIGURES = [
    "fig3a_wholebody_path.png", "fig3b_wholebody_error.png", "fig4_wholebody_base_forces.png",
    "fig5_wholebody_wheel_torques.png", "fig7a_vehicle_path.png", "fig7b_vehicle_error.png",
    "fig8_vehicle_wheel_torques.png",
]
SPAN_KEYS = {
    "stage", "t_start_s", "t_end_s", "duration_s", "steps", "all", "after_transient",
    "settling_time_position_s", "settling_time_orientation_s", "end_position_error_m",
    "end_orientation_error_rad", "peak_wheel_torque_Nm", "rms_wheel_torque_Nm",
    "action_clipped_fraction", "command_saturated_fraction",
}
ERROR_KEYS = {"rms_position_error_m", "max_position_error_m", "rms_orientation_error_rad",
              "max_orientation_error_rad"}


def test_reproduce_paper_quick_ideal(tmp_path):
    """The real command line, --quick on the ideal wheel model (~5 s): all figures and metrics."""
    out = tmp_path / "paper"
    cmd = [sys.executable, "-m", "baselines.reproduce_paper", "--quick", "--wheel-models", "ideal",
           "--out", str(out)]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr

    for name in FIGURES:
        path = out / name
        assert path.is_file() and path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    for task in rp.TASKS:
        assert (out / f"trajectory_{task}_ideal.npz").is_file()
    assert (out / "metrics.md").is_file()

    doc = json.loads((out / "metrics.json").read_text())
    assert {"config", "units", "results", "targets", "wall_time_s"} <= set(doc)
    assert doc["config"]["duration_scale"] == pytest.approx(0.1)
    assert set(doc["results"]) == {"wholebody", "vehicle"}
    for task, per_wheel in doc["results"].items():
        assert set(per_wheel) == {"ideal"}, task  # only the wheel model asked for
        m = per_wheel["ideal"]
        # the quick run is scaled so that it still crosses the first stage switch
        assert {"1", "2"} <= set(m["stages"]), (task, list(m["stages"]))
        for span in [*m["stages"].values(), m["episode"]]:
            assert SPAN_KEYS <= set(span), (task, SPAN_KEYS - set(span))
            assert set(span["all"]) == ERROR_KEYS and set(span["after_transient"]) == ERROR_KEYS
            assert span["all"]["rms_position_error_m"] >= 0
            assert 0 <= span["action_clipped_fraction"] <= 1
        assert m["episode"]["steps"] == sum(s["steps"] for s in m["stages"].values())
    vehicle = doc["results"]["vehicle"]["ideal"]
    assert {"final_regulation_error_m", "stage2_duration_s", "stage3_reached"} <= set(vehicle)
    assert vehicle["stage2_duration_s"] > 0
    checks = doc["targets"]
    assert checks and all({"target", "value", "limit", "pass"} <= set(c) for c in checks)

    text = res.stdout
    assert "| task | wheels | stage |" in text and "wall time" in text
    assert text.count("| vehicle | ideal |") == len(vehicle["stages"]) + 1  # stages + "all"
    assert "nan" not in (out / "metrics.md").read_text().lower()


def test_metric_helpers_on_synthetic_record():
    """Stage spans, transient exclusion and settling time on a hand-made 3-stage record (< 1 s)."""
    t = np.round(np.arange(1, 601) * 0.01, 10)  # 6 s at 10 ms
    stage = np.where(t < 2.0, 1, np.where(t < 3.0, 2, 3))
    pos = np.where(stage == 1, 0.001, 0.0)
    pos[(t >= 3.0) & (t < 4.0)] = 0.05  # 5 cm for 1 s after the stage-3 switch
    n = len(t)
    rec = {"time": t, "stage": stage, "position_error": pos, "orientation_error": np.zeros(n),
           "wheel_torques": np.ones((n, 4)),
           "action_clipped": t < 0.5, "command_saturated": np.zeros(n, bool),
           "base_pose": np.zeros((n, 3))}
    spans = rp.stage_spans(rec)
    assert [(s, t0, t1) for s, _, _, t0, t1 in spans] == [(1, 0.0, 2.0), (2, 2.0, 3.0),
                                                          (3, 3.0, 6.0)]
    assert rp.switch_times(rec) == [2.0, 3.0]

    class Args:
        transient, settle_position, settle_orientation = 1.5, 0.01, 0.05

    m = rp.task_metrics("vehicle", rec, Args)
    s1, s2, s3 = (m["stages"][k] for k in "123")
    assert s1["all"]["rms_position_error_m"] == pytest.approx(0.001)
    assert s1["action_clipped_fraction"] == pytest.approx(49 / 199)  # 0.01…0.49 of 0.01…1.99
    assert s2["after_transient"]["rms_position_error_m"] is None  # stage 2 is shorter than 1.5 s
    assert s3["all"]["max_position_error_m"] == pytest.approx(0.05)
    assert s3["after_transient"]["max_position_error_m"] == pytest.approx(0.0)  # t ≥ 4.5 s only
    assert s3["settling_time_position_s"] == pytest.approx(1.0)
    assert s1["settling_time_position_s"] == 0.0
    assert m["stage3_reached"] and m["stage2_duration_s"] == pytest.approx(1.0)
    assert m["final_regulation_error_m"] == 0.0
    assert m["episode"]["rms_wheel_torque_Nm"] == pytest.approx(1.0)
    # an error that is still above the threshold at the stage's end never settled
    assert rp.settling_time(t[:10], np.full(10, 0.02), 0.01, 0.0) is None
