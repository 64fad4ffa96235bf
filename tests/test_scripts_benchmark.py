"""Smoke test of baselines/benchmark_speed.py: runs and prints every row; no timing assertions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import omni_gym

ROOT = Path(__file__).resolve().parents[1]


def test_benchmark_speed_script_prints_full_table():
    cmd = [sys.executable, "-m", "baselines.benchmark_speed", "--quick", "--steps", "50",
           "--repeats", "2", "--warmup", "2", "--profile", "--profile-steps", "20"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for lib in ("mujoco", "gymnasium", "numpy", "nproc"):
        assert lib in text, text
    lines = text.splitlines()
    header = [line for line in lines if line.startswith("| env | plant |")]
    assert len(header) == 1, text
    n_cols = header[0].count("|")
    rows = [line for line in lines if line.startswith("| ") and line not in header]
    expected = [(env_id, plant) for plant in ("rollers", "ideal") for env_id in omni_gym.ENV_IDS]
    expected.append(("Ant-v5", "-"))
    assert [tuple(c.strip() for c in r.split("|")[1:3]) for r in rows] == expected, text
    for r in rows:
        assert r.count("|") == n_cols, r
        assert "nan" not in r.lower() and "inf" not in r.lower(), r
    assert "Median of 2 interleaved repetitions" in text
    assert "cProfile of 20 unwrapped steps" in text and "mj_step" in text
