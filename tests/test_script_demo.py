"""Smoke test of the main job (baselines/demo.py): the shipped policies load and are evaluated."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import omni_gym

ROOT = Path(__file__).resolve().parents[1]


def test_demo_evaluates_every_shipped_policy(tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "baselines.demo", "--out", str(out), "--episodes", "1", "--scenarios", "nominal",
           "--rollout-seconds", "0.5"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "no shipped policy" not in proc.stdout, proc.stdout
    summary = (out / "summary.md").read_text()
    for env_id in omni_gym.ENV_IDS:
        assert env_id in summary
        # on the paper's reference, whatever the shipped policy trained on
        assert json.loads((out / env_id.split("/")[1] / "results.json").read_text())["reference"] == "paper"
    rows = [line for line in summary.splitlines() if line.startswith("| nominal | residual | 1 |")]  # 1 episode
    assert len(rows) == len(omni_gym.ENV_IDS), summary
    phase_rows = [line for line in summary.splitlines() if line.startswith("| nominal | residual |")]
    assert len(phase_rows) == 2 * len(omni_gym.ENV_IDS), summary  # the metrics and the per-phase tables
    # the short robustness sweep: every factor at nominal and at its preset end, for each env
    assert summary.count("robustness (nominal and preset end of each factor)") == len(omni_gym.ENV_IDS)
    assert summary.count("| floor_friction | 0.2 |") == len(omni_gym.ENV_IDS), summary
    assert (out / "rollout.png").stat().st_size > 10_000
