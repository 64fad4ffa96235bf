"""Smoke test of baselines/soak.py: a short run prints its full table and passes; the checks it makes
(NaN, exception, memory growth) do fail the run when they should. A few seconds."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from baselines import soak

ROOT = Path(__file__).resolve().parents[1]
ENV_IDS = sorted(i for i in gym.registry if i.startswith("omni_gym/"))
TINY = ["--steps", "160", "--warmup", "2", "--scenarios", "nominal"]


def test_soak_script_prints_full_table():
    cmd = [sys.executable, "-m", "baselines.soak", "--steps", "2000", "--warmup", "20", "--reset-prob", "0.05"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    header = [line for line in text.splitlines() if line.startswith("| env |")]
    assert len(header) == 1, text
    columns = [c.strip() for c in header[0].split("|")[1:-1]]
    assert columns[4:] == ["steps", "resets", "divergences", "NaN", "exceptions", "steps/s", "RSS start MB",
                           "RSS end MB", "growth MB"]
    rows = [line for line in text.splitlines() if line.startswith("| ") and line not in header]
    cells = [[c.strip() for c in r.split("|")[1:-1]] for r in rows]
    assert all(len(c) == len(columns) for c in cells), text
    expected = [(e.removeprefix("omni_gym/"), w, a, s) for e in ENV_IDS for w in ("rollers", "ideal")
                for a in ("wrench", "wheel_torque") for s in ("nominal", "all")]
    assert [tuple(c[:4]) for c in cells[:-1]] == expected
    total = cells[-1]
    assert total[0] == "**total**" and int(total[4].replace(",", "")) == 2000
    assert sum(int(c[4].replace(",", "")) for c in cells[:-1]) == 2000
    assert int(total[5].replace(",", "")) > 0, "reset prob 0.05 over 2000 steps: resets expected"
    assert total[7] == "0" and total[8] == "0"  # NaN, exceptions
    assert "RSS after warm-up" in text and "PASS" in text


def test_rss_measurement_sees_an_allocation():
    """In a fresh interpreter: in a pytest worker, freed memory of earlier tests can hold the block."""
    code = ("import numpy as np; from baselines import soak; before = soak.rss_mb(); "
            "block = np.ones(50 * 2**20, dtype=np.uint8); print(before, soak.rss_mb())")  # 50 MB, touched
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout
    before, after = (float(x) for x in out.split())
    assert 10 < before and 40 < after - before < 70, (before, after)


class _Corrupt(gym.Wrapper):
    """Returns a NaN in the observation, or raises, from the ``at``-th step on."""

    def __init__(self, env: gym.Env, mode: str, at: int = 3) -> None:
        super().__init__(env)
        self.mode, self.at, self.n = mode, at, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.n += 1
        if self.n >= self.at:
            if self.mode == "raise":
                raise RuntimeError("injected failure")
            obs = obs.copy()
            obs[0] = np.nan
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("mode, message", [("nan", "non-finite obs"), ("raise", "injected failure")])
def test_soak_fails_on_nan_or_exception(monkeypatch, capsys, mode, message):
    make = gym.make
    monkeypatch.setattr(soak.gym, "make", lambda *a, **kw: _Corrupt(make(*a, **kw), mode))
    assert soak.main(TINY) == 1
    captured = capsys.readouterr()
    assert "FAIL" in captured.err and message in captured.err, captured.err
    assert ("steps with non-finite outputs" if mode == "nan" else "exceptions") in captured.err


def test_soak_fails_on_memory_growth(monkeypatch, capsys):
    readings = itertools.count(100.0, 25.0)  # every reading 25 MB above the last
    monkeypatch.setattr(soak, "rss_mb", lambda: next(readings))
    assert soak.main(TINY) == 1
    assert "RSS grew by" in capsys.readouterr().err


def test_soak_rejects_bad_arguments():
    for argv in (["--steps", "0"], ["--reset-prob", "1.5"]):
        with pytest.raises(SystemExit) as err:
            soak.parse_args(argv)
        assert err.value.code == 2
