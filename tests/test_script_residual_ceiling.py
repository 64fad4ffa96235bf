"""baselines.experiments.residual_ceiling: the fitted affine residual on a tiny budget (ideal plant, 3 s episodes)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from baselines.experiments import residual_ceiling

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def tiny(tmp_path) -> Path:
    cfg = yaml.safe_load((REPO / "configs" / "base_residual_ppo_errors.yaml").read_text())
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "wheel_model": "ideal", "episode_duration": 3.0}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def rows(out: str) -> dict[str, list[float]]:
    table = {}
    for line in out.splitlines():
        m = re.match(r"\| (\w+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", line)
        if m:
            table[m.group(1)] = [float(m.group(i)) for i in (2, 3, 4)]
    return table


def test_oracle_equal_to_the_baseline_fits_a_zero_residual(tiny, capsys):
    """With the baseline's own gains as the oracle, r* = 0: the fit must give back the baseline exactly."""
    rc = residual_ceiling.main(["--config", str(tiny), "--gains", '{"kp": 200, "kd": 150}', "--episodes", "1",
                                "--scenarios", "nominal", "payload"])
    assert rc == 0
    table = rows(capsys.readouterr().out)
    assert set(table) == {"nominal", "payload"}
    for baseline, oracle, fitted in table.values():
        assert baseline == oracle == fitted


def test_stiffer_oracle_and_its_fit_beat_the_baseline(tiny, capsys):
    """The gain study's K_P = 400, K_D = 60, as a residual: an affine map of the errors represents it."""
    assert residual_ceiling.main(["--config", str(tiny), "--episodes", "1", "--scenarios", "nominal"]) == 0
    baseline, oracle, fitted = rows(capsys.readouterr().out)["nominal"]
    assert oracle < 0.5 * baseline and fitted < 0.7 * baseline


@pytest.mark.parametrize("gains,pattern", [('{"kq": 1}', "kq"), ("kp=1", "not JSON"), ("[1]", "JSON object")])
def test_bad_gains(tiny, capsys, gains, pattern):
    assert residual_ceiling.main(["--config", str(tiny), "--gains", gains, "--episodes", "1"]) == 2
    assert pattern in capsys.readouterr().err


def test_bad_episodes_and_scenario(tiny, capsys):
    assert residual_ceiling.main(["--config", str(tiny), "--episodes", "0"]) == 2
    assert "--episodes" in capsys.readouterr().err
    assert residual_ceiling.main(["--config", str(tiny), "--episodes", "1", "--scenarios", "nosuch"]) == 2
    assert "nosuch" in capsys.readouterr().err


def test_mlp_fit_represents_the_stiffer_oracle(tiny, capsys):
    """--fit mlp: a 64-64 tanh MLP fitted to the same residual also beats the baseline."""
    args = ["--config", str(tiny), "--episodes", "1", "--scenarios", "nominal", "--fit", "mlp", "--epochs", "300"]
    assert residual_ceiling.main(args) == 0
    out = capsys.readouterr().out
    assert "MLP [64, 64] (torch seed 0)" in out
    r2 = [float(x) for x in re.search(r"R² per action \[([^\]]+)\]", out).group(1).split(",")]
    assert len(r2) == 3 and min(r2) > 0.95  # (one epoch: R² < 0.6, from −3.5)
    baseline, oracle, fitted = rows(out)["nominal"]
    assert oracle < 0.5 * baseline and fitted < 0.8 * baseline


@pytest.mark.parametrize("extra", [["--epochs", "0"], ["--hidden", "0"]])
def test_bad_mlp_arguments(tiny, capsys, extra):
    assert residual_ceiling.main(["--config", str(tiny), "--fit", "mlp", *extra]) == 2
    assert "at least 1" in capsys.readouterr().err
