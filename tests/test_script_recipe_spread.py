"""baselines.experiments.recipe_spread on a tiny sweep folder: the candidate it picks follows its written
rule from the selection episodes, the picked policy runs behind the shipped authority and is judged
against the sweep's own baseline episodes, and a trial the sweep has not finished is skipped."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from baselines import evaluate, train
from baselines.experiments import recipe_spread

ROOT = Path(__file__).resolve().parents[1]


def test_recipe_spread_picks_by_its_rule_and_adds_the_authority(tmp_path):
    trial = tmp_path / "sweep" / "trials" / "default_seed0"
    cfg = yaml.safe_load((ROOT / "configs/base_residual_ppo_errors.yaml").read_text())
    cfg.update(n_timesteps=8192, checkpoint_freq=4096, eval_freq=10**6, env_kwargs={**cfg["env_kwargs"],
                                                                                    "episode_duration": 3.0})
    trial.mkdir(parents=True)
    (trial / "stage1.yaml").write_text(json.dumps(cfg))
    assert train.main(["--config", str(trial / "stage1.yaml"), "--out", str(trial / "stage1"), "--no-progress"]) == 0
    (tmp_path / "sweep" / "trials" / "default_seed1").mkdir()  # a trial still training: no eval yet
    out = tmp_path / "spread"
    argv = ["--sweep", str(tmp_path / "sweep"), "--out", str(out), "--from-steps", "0", "--select-scenarios",
            "nominal", "all", "--select-episodes", "2", "--episodes", "1",
            "--authority-from", str(ROOT / "omni_gym/pretrained/base_residual_ppo_errors_safe")]
    assert recipe_spread.main(argv) == 0
    assert json.loads((out / "summary.json").read_text())["seeds"] == []  # the sweep's eval is missing
    evaluate.main(["--env", cfg["env_id"], "--policies", "baseline", f"trained:{trial / 'stage1'}", "--scenarios",
                   *recipe_spread.SCENARIOS, "--episodes", "1", "--seed", "100", "--out", str(trial / "eval"),
                   "--workers", "1", "--no-plots"])
    assert recipe_spread.main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    (row,) = summary["seeds"]
    sel = json.loads((out / "default_seed0" / "selection" / "results.json").read_text())["episodes"]
    names = sorted({e["policy"] for e in sel} - {"baseline"})
    assert names == sorted(["s4096", "s8192", "final"])
    score = {}
    for n in names:  # the rule, recomputed: no episode worse than the baseline's first, then the mean change
        worse, chg = False, []
        for sc in ("nominal", "all"):
            rms = {(e["policy"], e["seed"]): e["rms_position_error"] for e in sel if e["scenario"] == sc}
            mine = {s: v for (p, s), v in rms.items() if p == n}
            base = {s: v for (p, s), v in rms.items() if p == "baseline"}
            worse |= any(mine[s] > base[s] for s in mine)
            chg.append(np.mean(list(mine.values())) / np.mean(list(base.values())) - 1)
        score[n] = (worse, float(np.mean(chg)))
    assert row["picked"] == min(score, key=score.get)
    safe = out / "default_seed0" / "picked_safe"
    shipped = yaml.safe_load((ROOT / "omni_gym/pretrained/base_residual_ppo_errors_safe/config.yaml").read_text())
    assert yaml.safe_load((safe / "config.yaml").read_text())["wrapper_kwargs"]["authority"] == \
        shipped["wrapper_kwargs"]["authority"]
    source = (trial / "stage1" / "policy.npz" if row["picked"] == "final" else
              trial / "stage1" / "checkpoints" / f"rl_model_policy_{row['picked'][1:]}_steps.npz")
    assert (safe / "policy.npz").read_bytes() == source.read_bytes()
    assert set(row["held_out"]) == set(recipe_spread.SCENARIOS)
    # the held-out baseline is the sweep's own (same seeds): not run again, and the change is against it
    held = json.loads((out / "default_seed0" / "eval" / "results.json").read_text())["episodes"]
    swept = json.loads((trial / "eval" / "results.json").read_text())["episodes"]
    assert {e["policy"] for e in held} == {"picked_safe"}
    for sc in recipe_spread.SCENARIOS:
        (mine,) = [e["rms_position_error"] for e in held if e["scenario"] == sc]
        (base,) = [e["rms_position_error"] for e in swept if e["scenario"] == sc and e["policy"] == "baseline"]
        assert row["held_out"][sc]["change_%"] == pytest.approx(100 * (mine / base - 1))
    assert "mean ± 95 %" in (out / "summary.md").read_text()
