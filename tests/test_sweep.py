"""baselines.sweep on Ray Tune: grids and seeds of real (short) trainings, each judged on held-out seeds;
a sweep cut short resumes without rerunning what finished; trials spread over the nodes of a cluster."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="the ray extra (pip install -e '.[ray]'); CI installs it")

from baselines import sweep  # noqa: E402
from omni_gym.config import ConfigError  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CONFIG = str(ROOT / "configs" / "base_residual_ppo_errors.yaml")
# short trials: the ideal plant, 4 s episodes, one PPO update, one held-out episode
QUICK = ["--config", CONFIG, "--grid", "env_kwargs.wheel_model=ideal", "--grid", "env_kwargs.episode_duration=4.0",
         "--n-timesteps", "512", "--scenarios", "nominal", "--eval-episodes", "1"]


def _train_commands(trial: Path) -> int:
    return sum(line.startswith("$ -m baselines.train") for line in (trial / "trial.log").read_text().splitlines())


def test_grid_values_are_yaml_and_bad_grids_are_refused():
    assert sweep.parse_grid(["hyperparams.learning_rate=1e-3,3e-4", "normalize=true,false"]) == {
        "hyperparams.learning_rate": [1e-3, 3e-4], "normalize": [True, False]}
    for bad, match in (["lr"], "KEY=V1"), (["seed=1,2"], "--seeds"), (["a=1", "a=2"], "twice"):
        with pytest.raises(ConfigError, match=match):
            sweep.parse_grid(bad)
    # a value the config refuses fails before any trial runs, naming the point
    with pytest.raises(ConfigError, match="learning_rate"):
        sweep.stage_configs([CONFIG], {"hyperparams.learning_rate": -1.0}, 0, None)


def test_stages_keep_their_share_of_the_steps_and_chain():
    second = str(ROOT / "configs" / "base_residual_ppo_errors_all.yaml")
    stages = sweep.stage_configs([CONFIG, second], {}, 7, 100_000)
    assert [s["n_timesteps"] for s in stages] == [40_000, 100_000]  # 1M of 2.5M, then the whole
    assert [s["seed"] for s in stages] == [7, 7]
    assert stages[1]["init_from"] == "<the previous stage>"


def test_a_folder_holds_one_sweep(tmp_path, capsys):
    """A second sweep into a folder (other seeds) is refused before Ray starts, naming the folder; so is a
    folder that holds something else, and stages of different envs."""
    out = tmp_path / "sweep"
    specs = [{"folder": str(out / "trials" / "default_seed0"), "seed": 0, "workdir": "/somewhere"}]
    sweep.check_same_sweep(out, specs)
    sweep.check_same_sweep(out, [{**specs[0], "workdir": "/elsewhere"}])  # the same sweep: a resume
    assert sweep.main([*QUICK, "--seeds", "0", "1", "--out", str(out)]) == 2
    assert "holds another sweep" in capsys.readouterr().err
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    assert sweep.main([*QUICK, "--seeds", "0", "--out", str(tmp_path / "other")]) == 2
    assert "not empty" in capsys.readouterr().err
    wb = str(ROOT / "configs" / "wholebody_residual_ppo_imitation.yaml")
    assert sweep.main(["--config", CONFIG, "--config", wb, "--seeds", "0", "--out", str(tmp_path / "x")]) == 2
    assert "different envs" in capsys.readouterr().err


def test_interval_is_student_t():
    mean, half = sweep.interval([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert math.isnan(sweep.interval([5.0])[1])


def test_a_sweep_cut_short_resumes_without_rerunning_finished_trials(tmp_path):
    """Two seeds on one CPU (one trial at a time): the driver is interrupted once the first trial is
    done and the second is training; the same command again finishes the second and leaves the first."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "baselines.sweep", *QUICK, "--seeds", "0", "1", "--num-cpus", "1", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    trials = out / "trials"
    try:
        deadline = time.time() + 400
        while time.time() < deadline:
            done = [t for t in trials.glob("*")
                    if (t / "eval" / "results.json").is_file()
                    and json.loads((t / "eval" / "results.json").read_text()).get("complete")]
            started = [t for t in trials.glob("*") if (t / "trial.log").is_file()]
            if len(done) == 1 and len(started) == 2:
                break
            time.sleep(0.5)
        else:
            pytest.fail("the first trial did not finish in time")
        first = done[0]
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if (out / "summary.json").is_file():  # what the interrupted run wrote: one trial done, none failed
        cut = json.loads((out / "summary.json").read_text())
        assert cut["trials"] < 2 and cut["failed"] == [] and len(cut["unfinished"]) == 2 - cut["trials"]
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "resuming the sweep" in again.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 2 and summary["failed"] == [] and summary["unfinished"] == []
    assert _train_commands(first) == 1  # the finished trial was not trained again
    point = summary["points"][0]
    assert point["seeds"] == [0, 1] and math.isfinite(point["change"]["ci95"])
    assert summary["best"] == point["point"]
    assert "| wheel_model=ideal_episode_duration=4.0 | 2 |" in (out / "summary.md").read_text()


def test_trials_spread_over_the_nodes_of_a_cluster(tmp_path):
    """A head and a worker node, each a separate raylet with one CPU: two one-CPU trials run at once, one
    on each node."""
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = tmp_path / "sweep"
        assert sweep.main([*QUICK, "--seeds", "0", "1", "--address", cluster.address, "--out", str(out)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        nodes = {t["node_id"] for t in summary["points"][0]["per_seed"]}
        assert len(nodes) == 2, nodes
    finally:
        cluster.shutdown()
