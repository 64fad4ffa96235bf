"""Smoke tests of baselines/benchmark_vector.py and benchmark_training.py: every row printed, no timing
assertions (speed targets live in the printed tables, not in tests)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import omni_gym

ROOT = Path(__file__).resolve().parents[1]


def _rows(text: str, header_start: str) -> list[list[str]]:
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("| "):
            break
        rows.append([c.strip() for c in line.split("|")[1:-1]])
    return rows


def test_benchmark_vector_prints_every_row():
    out = subprocess.run([sys.executable, "-m", "baselines.benchmark_vector", "--quick"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = _rows(out.stdout, "| env | wheels | N |")
    assert len(rows) == len(omni_gym.ENV_IDS) * 2 * 2, out.stdout
    for r in rows:
        assert all(c and "nan" not in c.lower() for c in r), r
        assert r[7].endswith("%") and r[8].endswith("%"), r  # kept: median and best
    assert len(_rows(out.stdout, "| env | wheels | N | native 1 thread |")) == len(omni_gym.ENV_IDS) * 2


def test_benchmark_training_quick():
    out = subprocess.run([sys.executable, "-m", "baselines.benchmark_training", "--quick"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = _rows(out.stdout, "| config | envs |")
    assert [(r[1], r[2]) for r in rows] == [("dummy", "1"), ("subproc", "2"), ("native", "2"), ("native", "8")]
    assert all(int(r[3]) >= 64 for r in rows), rows
