"""End to end: ``python -m baselines.train`` and ``python -m baselines.evaluate`` as a user runs them.

The command lines run as subprocesses from the repository root (PYTHONPATH=repo, MUJOCO_GL=egl) on
tiny configs: a copy of configs/base_residual_sac.yaml with 300 steps, the ideal plant, 1 s episodes,
16×16 networks. One training run (module fixture) feeds the output, resume and evaluation tests; the
TD3/PPO smoke runs and the error cases call the scripts' ``main`` in-process, which is the same code
without the interpreter start-up.
About 40 s on two idle cores.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from baselines import evaluate, train
from baselines.common import EVAL_SEED_BASE, TRAIN_SEED_LIMIT, load_run, make_env
from baselines.config import load_train_config
from omni_gym.config import ConfigError

REPO = Path(__file__).resolve().parents[1]
BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
RECORD_FIELDS = ("policy", "scenario", "seed", "rms_position_error", "max_position_error", "rms_orientation_error",
                 "effort", "clipped_fraction")




def tiny_config(folder: Path, source: str = "base_residual_sac.yaml", name: str = "tiny.yaml", **top) -> Path:
    """A copy of a shipped config, made tiny; ``top`` replaces top-level keys afterwards."""
    cfg = yaml.safe_load((REPO / "configs" / source).read_text())
    cfg["n_timesteps"] = 300
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "wheel_model": "ideal", "episode_duration": 1.0}
    cfg.update(eval_freq=200, eval_episodes=1, checkpoint_freq=100)
    if cfg["algo"] in ("sac", "td3"):
        cfg["hyperparams"] = {**cfg["hyperparams"], "buffer_size": 1000, "batch_size": 32}
    cfg["policy_kwargs"] = {**cfg["policy_kwargs"], "net_arch": [16, 16]}
    cfg.update(top)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def script_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}


def run_script(module: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, env=script_env(), capture_output=True,
                          text=True, timeout=timeout)


def checkpoint_steps(run: Path) -> list[int]:
    return sorted(int(p.stem.split("_")[-2]) for p in (run / "checkpoints").glob("rl_model_*_steps.zip"))


def info_of(run: Path) -> dict:
    return json.loads((run / "train_info.json").read_text())


# ================================================================================ training
@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("train")
    cfg = tiny_config(tmp)
    out = tmp / "run"
    proc = run_script("baselines.train", "--config", str(cfg), "--out", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "trained 300 env steps" in proc.stdout
    return out


def test_train_outputs(trained):
    for name in ("policy.npz", "normalizer.npz", "model.zip", "vecnormalize.pkl", "config.yaml", "train_info.json",
                 "resolved_scenario.yaml"):
        assert (trained / name).is_file(), name
    info = info_of(trained)
    assert info["env_steps"] == 300 and info["interrupted"] is False and info["resumed_from_steps"] == 0
    assert info["command"].startswith("python -m baselines.train --config")
    assert checkpoint_steps(trained) == [100, 200, 300]
    run_id = load_train_config(trained / "config.yaml").run_id
    assert run_id and info["run_id"] == run_id  # one id, in the config and the record
    for k in (100, 200, 300):
        for kind in ("vecnormalize_{}_steps.pkl", "replay_buffer_{}_steps.pkl", "policy_{}_steps.npz",
                     "normalizer_{}_steps.npz"):
            assert (trained / "checkpoints" / f"rl_model_{kind.format(k)}").is_file()
        manifest = json.loads((trained / "checkpoints" / f"rl_model_{k}_steps.json").read_text())
        assert manifest["run_id"] == run_id and manifest["steps"] == k
        assert set(manifest["files"]) == {"model", "replay_buffer", "vecnormalize", "policy", "normalizer"}
    assert (trained / "eval" / "evaluations.npz").is_file()
    assert not list(trained.rglob(".tmp-*")), "a temporary file was left behind"
    # the written config is the resolved one and loads again
    cfg = load_train_config(trained / "config.yaml")
    assert cfg.n_timesteps == 300 and cfg.env_kwargs["wheel_model"] == "ideal"
    assert cfg.policy_kwargs["net_arch"] == [16, 16]
    assert yaml.safe_load((trained / "resolved_scenario.yaml").read_text())["encoder_counts"] == 400  # scenario all
    run = load_run(trained)
    assert run.normalizer is not None and run.num_timesteps == 300
    assert run.files == (trained / "policy.npz", trained / "normalizer.npz")  # the safe files, not the pickles


def test_load_run_of_a_checkpoint(trained, tmp_path):
    """A checkpoint loads with its own normaliser and the run's config, not the final model's."""
    import pickle

    ckpt = trained / "checkpoints" / "rl_model_100_steps.zip"
    run = load_run(ckpt)
    assert run.num_timesteps == 100 and run.path == trained
    with open(trained / "checkpoints" / "rl_model_vecnormalize_100_steps.pkl", "rb") as f:
        saved = pickle.load(f).obs_rms  # SB3's own normaliser of that checkpoint: the same statistics
    final = load_run(trained).normalizer
    assert np.array_equal(run.normalizer.mean, saved.mean) and np.array_equal(run.normalizer.var, saved.var)
    assert not np.array_equal(run.normalizer.mean, final.mean)  # 100 steps of statistics, not 300
    # the pickled checkpoint alone, trusted, acts the same
    trusted = tmp_path / "trusted"
    shutil.copytree(trained, trusted)
    (trusted / "checkpoints" / "rl_model_policy_100_steps.npz").unlink()
    obs = np.random.default_rng(1).normal(size=(64, *run.policy.observation_space.shape)).astype(np.float32)
    np.testing.assert_array_equal(load_run(trusted / "checkpoints" / ckpt.name, trust=True).predict(obs),
                                  run.predict(obs))
    # its normaliser missing: named, with where it was looked for
    c = tmp_path / "c"
    shutil.copytree(trained, c)
    (c / "checkpoints" / "rl_model_normalizer_100_steps.npz").unlink()
    (c / "normalizer.npz").unlink()
    with pytest.raises(ConfigError, match=r"rl_model_normalizer_100_steps.npz is missing from .*c/checkpoints"):
        load_run(c / "checkpoints" / "rl_model_100_steps.zip")
    # a checkpoint copied out of its run, beside a config.yaml and a normalizer.npz: that normaliser
    d = tmp_path / "d"
    d.mkdir()
    for name in (ckpt.name, "rl_model_policy_100_steps.npz"):
        shutil.copy(ckpt.parent / name, d / name)
    shutil.copy(trained / "config.yaml", d / "config.yaml")
    shutil.copy(trained / "checkpoints" / "rl_model_normalizer_100_steps.npz", d / "normalizer.npz")
    out = load_run(d / ckpt.name)
    assert out.path == d and out.num_timesteps == 100 and np.array_equal(out.normalizer.mean, saved.mean)
    # a plain model zip: the folder's files
    assert load_run(trained / "model.zip").num_timesteps == 300
    # and baselines.evaluate takes the checkpoint path as a policy
    rc = evaluate.main(["--env", BASE_ID, "--policies", f"ckpt:{ckpt}", "--episodes", "1", "--workers", "1",
                        "--out", str(tmp_path / "eval"), "--no-plots"])
    assert rc == 0
    rec = json.loads((tmp_path / "eval" / "results.json").read_text())["episodes"]
    assert {r["policy"] for r in rec} == {"ckpt"}


def test_resume(trained, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    proc = run_script("baselines.train", "--config", str(run / "config.yaml"), "--out", str(run), "--no-progress",
                      "--resume", "--n-timesteps", "400")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resuming from" in proc.stdout and "rl_model_300_steps.zip" in proc.stdout
    info = info_of(run)
    assert info["env_steps"] == 400 and info["resumed_from_steps"] == 300 and not info["interrupted"]
    assert checkpoint_steps(run)[-1] == 400
    assert load_run(run).num_timesteps == 400
    assert info["run_id"] == info_of(trained)["run_id"]  # the same run, continued


# ======================================================= a run folder belongs to one run (issue 18)
def _snapshot(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def test_a_second_training_into_a_run_folder_is_refused_and_changes_nothing(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = _snapshot(run)
    cfg = tiny_config(tmp_path / "other", source="base_residual_ppo.yaml", n_timesteps=1024)
    assert train.main(["--config", str(cfg), "--out", str(run), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_resume_with_another_config_is_refused_before_anything_is_written(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = _snapshot(run)
    cfg = tiny_config(tmp_path / "other", source="base_residual_ppo.yaml")  # a PPO config on a SAC run
    assert train.main(["--config", str(cfg), "--out", str(run), "--no-progress", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "differs from the run's own" in err and "algo" in err
    assert _snapshot(run) == before and load_run(run).config.algo == "sac"


def test_a_run_folder_in_use_is_refused(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (run / ".lock").write_text(str(holder.pid))
        rc = train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                         "--n-timesteps", "400"])
        assert rc == 2 and f"another run (process {holder.pid})" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and the resume goes ahead
    assert train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                       "--n-timesteps", "400"]) == 0
    assert not (run / ".lock").exists() and info_of(run)["env_steps"] == 400


def test_resume_keeps_the_evaluation_record(trained, tmp_path):
    """The learning curve after a resume is the whole curve (it was cut to the points after the resume)."""
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    with np.load(run / "eval" / "evaluations.npz") as f:
        before = list(f["timesteps"])
    assert before and before[-1] <= 300
    assert train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                       "--n-timesteps", "600"]) == 0
    with np.load(run / "eval" / "evaluations.npz") as f:
        after = list(f["timesteps"])
    assert after[: len(before)] == before and len(after) > len(before) and after[-1] > 300


def test_force_replaces_the_run_and_checkpoint_freq_zero_is_off(trained, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    cfg = tiny_config(tmp_path / "other", n_timesteps=200, checkpoint_freq=0, eval_freq=0)
    assert train.main(["--config", str(cfg), "--out", str(run), "--no-progress", "--force"]) == 0
    assert checkpoint_steps(run) == [] and info_of(run)["env_steps"] == 200  # no checkpoint at every step
    assert not (run / "eval").exists()  # the old run's files went with it
    assert load_run(run).num_timesteps == 200
    assert info_of(run)["run_id"] != info_of(trained)["run_id"]  # a new run


# ======================================================================= the policy at step 0
@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_zero_init_actor_is_the_baseline(algo):
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_kwargs = {"wheel_model": "ideal", "episode_duration": 1.0}
    venv = DummyVecEnv([lambda: make_env(BASE_ID, env_kwargs, "nominal", True, {"alpha": 0.2})])
    kw = dict(policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu")
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, **kw)
    else:
        model = {"sac": SAC, "td3": TD3}[algo]("MlpPolicy", venv, buffer_size=100, learning_starts=0, **kw)
    obs = venv.reset()
    before, _ = model.predict(obs, deterministic=True)
    assert np.abs(before).max() > 0  # a fresh network does not output zero by itself
    train.zero_init_actor(model, algo, 0.05)
    rng = np.random.default_rng(0)
    for o in (obs, rng.normal(0, 10, obs.shape), rng.normal(0, 10, (5, obs.shape[1]))):
        action, _ = model.predict(o, deterministic=True)
        np.testing.assert_array_equal(action, 0.0)
    if algo == "sac":
        import torch

        _, log_std, _ = model.actor.get_action_dist_params(torch.as_tensor(obs, dtype=torch.float32))
        np.testing.assert_allclose(log_std.detach().numpy(), np.log(0.05), rtol=1e-6)
    # through the wrapper: the action applied is the baseline's
    for _ in range(5):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, _, infos = venv.step(action)
        np.testing.assert_array_equal(infos[0]["clipped_action"], infos[0]["baseline_action"].astype(np.float32))
    venv.close()


# ============================================================================== evaluation
@pytest.fixture(scope="module")
def evaluated(trained, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "eval"
    proc = run_script("baselines.evaluate", "--env", BASE_ID, "--policies", "baseline", f"res:{trained}",
                      "--scenarios", "nominal", "payload", "--episodes", "2", "--workers", "1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_evaluate_results(evaluated):
    data = json.loads((evaluated / "results.json").read_text())
    records = data["episodes"]
    assert len(records) == 8
    for r in records:
        for f in RECORD_FIELDS:
            assert f in r, f
        for f in RECORD_FIELDS[3:]:
            assert np.isfinite(r[f]) and r[f] >= 0, (f, r[f])
        assert r["max_position_error"] >= r["rms_position_error"]
        assert 0 <= r["clipped_fraction"] <= 1
        assert r["seed"] >= EVAL_SEED_BASE >= TRAIN_SEED_LIMIT
        assert r["steps"] == 100 and not r["diverged"]  # the run's 1 s episodes, for the baseline too
        # phases: a 1 s episode is all start transient (the first --skip = 2 s)
        assert r["phase_rms_position_error"]["start"] == pytest.approx(r["rms_position_error_full"])
        assert r["phase_rms_position_error"]["lemniscate"] is None
    combos = {(r["policy"], r["scenario"]) for r in records}
    assert combos == {(p, s) for p in ("baseline", "res") for s in ("nominal", "payload")}
    # both policies meet the same episodes: same seeds per scenario
    for s in ("nominal", "payload"):
        seeds = {p: sorted(r["seed"] for r in records if r["policy"] == p and r["scenario"] == s)
                 for p in ("baseline", "res")}
        assert seeds["baseline"] == seeds["res"] and len(set(seeds["res"])) == 2
    assert data["env_kwargs"]["episode_duration"] == 1.0



def test_evaluated_reuses_a_finished_evaluation_and_redoes_an_interrupted_one(evaluated, tmp_path):
    """evaluate.evaluated, the resumable scripts' entry: a finished results.json is returned as it is, without
    running anything; one with complete false (an interrupted run) is run again; a failing run raises."""
    argv = ["--env", BASE_ID, "--policies", "baseline", "--scenarios", "nominal", "--episodes", "1",
            "--workers", "1", "--no-plots"]
    out = tmp_path / "copy"
    shutil.copytree(evaluated, out)
    assert evaluate.evaluated(out, argv) == json.loads((evaluated / "results.json").read_text())  # 8 records
    data = json.loads((out / "results.json").read_text())
    (out / "results.json").write_text(json.dumps({**data, "complete": False}))
    again = evaluate.evaluated(out, argv)
    assert again["complete"] and [(e["policy"], e["scenario"]) for e in again["episodes"]] == [("baseline", "nominal")]
    with pytest.raises(RuntimeError, match="no/such-v0"):
        evaluate.evaluated(tmp_path / "bad", ["--env", "no/such-v0", "--policies", "baseline", "--episodes", "1"])

def test_evaluate_table_and_plots(evaluated):
    md = (evaluated / "results.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| scenario")]
    cells = {tuple(c.strip() for c in row.split("|")[1:3]) for row in rows}
    assert cells == {(s, p) for s in ("nominal", "payload") for p in ("baseline", "res")}
    for name in ("error_nominal.png", "error_payload.png", "bars.png"):
        p = evaluated / name
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_evaluate_corrupt_model(trained, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(trained, bad, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    (bad / "policy.npz").write_bytes(b"this is not a zip archive" * 10)
    proc = run_script("baselines.evaluate", "--env", BASE_ID, "--policies", f"res:{bad}", "--episodes", "1",
                      "--workers", "1", "--out", str(tmp_path / "eval"), "--no-plots")
    assert proc.returncode != 0
    assert str(bad / "policy.npz") in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "eval" / "results.json").exists()


def _copy_run(trained: Path, dest: Path) -> Path:
    shutil.copytree(trained, dest, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    return dest


def test_load_run_bad_files(trained, tmp_path):
    import zipfile

    # a policy file that is not one
    a = _copy_run(trained, tmp_path / "a")
    with zipfile.ZipFile(a / "policy.npz", "w") as z:
        z.writestr("data", "garbage")
    with pytest.raises(ConfigError, match=r"a/policy.npz: not a policy file"):
        load_run(a)
    # a truncated one
    b = _copy_run(trained, tmp_path / "b")
    data = (b / "policy.npz").read_bytes()
    (b / "policy.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match=r"b/policy.npz"):
        load_run(b)
    # a corrupt or missing normaliser
    c = _copy_run(trained, tmp_path / "c")
    (c / "normalizer.npz").write_bytes(b"\x80\x04garbage")
    with pytest.raises(ConfigError, match=r"c/normalizer.npz"):
        load_run(c)
    (c / "normalizer.npz").unlink()
    with pytest.raises(ConfigError, match="normalizer.npz is missing"):
        load_run(c)
    # no model at all
    with pytest.raises(ConfigError, match="no trained model"):
        load_run(tmp_path / "nothing")


def test_a_pickled_policy_loads_only_when_trusted(trained, tmp_path, capsys):
    """A folder with only SB3's pickles (an older run, or one from elsewhere): refused without --trust, with
    the reason; with it, it loads and acts as the safe files do; a corrupt pickle is named even then."""
    from baselines.common import UntrustedPolicy

    old = _copy_run(trained, tmp_path / "old")
    for name in ("policy.npz", "normalizer.npz"):
        (old / name).unlink()
    with pytest.raises(UntrustedPolicy, match=r"old/model.zip is in SB3's pickled format only.*runs any code"):
        load_run(old)
    obs = np.random.default_rng(0).normal(size=(32, *load_run(trained).policy.observation_space.shape))
    np.testing.assert_array_equal(load_run(old, trust=True).predict(obs.astype(np.float32)),
                                  load_run(trained).predict(obs.astype(np.float32)))
    rc = evaluate.main(["--env", BASE_ID, "--policies", f"old:{old}", "--episodes", "1", "--workers", "1",
                        "--out", str(tmp_path / "e1"), "--no-plots"])
    assert rc == 2 and "--trust" in capsys.readouterr().err and not (tmp_path / "e1" / "results.json").exists()
    rc = evaluate.main(["--env", BASE_ID, "--policies", f"old:{old}", "--episodes", "1", "--workers", "1",
                        "--out", str(tmp_path / "e2"), "--no-plots", "--trust",
                        "--env-kwargs", '{"episode_duration": 0.3}'])
    assert rc == 0
    # converted once, it loads without --trust, and acts the same
    from baselines import export_policy

    assert export_policy.main([str(old)]) == 2 and "--trust" in capsys.readouterr().err
    assert export_policy.main([str(old), "--trust"]) == 0
    np.testing.assert_array_equal(load_run(old).predict(obs.astype(np.float32)),
                                  load_run(trained).predict(obs.astype(np.float32)))
    # a crafted pickle is not run without --trust: here one that would write a file
    evil = _copy_run(trained, tmp_path / "evil")
    for name in ("policy.npz", "normalizer.npz"):
        (evil / name).unlink()
    marker = tmp_path / "pwned"
    import pickle

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    (evil / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(UntrustedPolicy):
        load_run(evil)
    assert not marker.exists()
    # and a corrupt model zip, trusted, is named
    (evil / "model.zip").write_bytes(b"garbage" * 10)
    with pytest.raises(ConfigError, match=r"evil/model.zip is not an SB3 model"):
        load_run(evil, trust=True)


def test_evaluate_model_from_another_env(trained, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(trained, other, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    cfg = yaml.safe_load((other / "config.yaml").read_text())
    cfg["env_id"] = WB_ID
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="policy.npz: its weights do not fit.*shape"):
        load_run(other)
    for env in (BASE_ID, WB_ID):
        rc = evaluate.main(["--env", env, "--policies", f"res:{other}", "--episodes", "1", "--workers", "1",
                            "--out", str(tmp_path / "eval"), "--no-plots"])
        err = capsys.readouterr().err
        assert rc != 0 and "policy.npz" in err and "shape" in err, err


def test_evaluate_run_trained_on_other_env_id(trained, tmp_path, capsys):
    rc = evaluate.main(["--env", WB_ID, "--policies", f"res:{trained}", "--episodes", "1", "--workers", "1",
                        "--out", str(tmp_path / "eval"), "--no-plots"])
    err = capsys.readouterr().err
    assert rc != 0 and BASE_ID in err, err


@pytest.mark.parametrize("argv, pattern", [
    (["--policies", "res"], "NAME:PATH"),
    (["--policies", "res:/nonexistent/run"], "no trained model"),
    (["--scenarios", "paylod"], "unknown scenario"),
    (["--env-kwargs", "{bad json"], "error"),
    (["--policies", "baseline", "expert"], "none of the learned policies was trained with an expert"),
    # checked before any episode runs (issue 18): none of these may run, pool or mislabel
    (["--episodes", "0"], "--episodes must be ≥ 1"),
    (["--workers", "0"], "--workers must be ≥ 1"),
    (["--scenarios", "nominal", "nominal"], "repeats ['nominal']"),
    (["--policies", "baseline", "baseline"], "given twice"),
    (["--policies", "baseline:/some/run"], "reserved"),
    (["--policies", "expert:/some/run"], "reserved"),
    (["--env-kwargs", '{"floor_friction": 0.3}', "--scenarios", "friction"], "also set by scenario"),
    (["--env-kwargs", '{"wheel_model": "tracks"}'], "unknown wheel_model"),
    (["--env-kwargs", "[1, 2]"], "must be a JSON object"),
])
def test_evaluate_bad_arguments(tmp_path, capsys, argv, pattern):
    rc = evaluate.main(["--env", BASE_ID, "--episodes", "1", "--workers", "1", "--out", str(tmp_path), *argv])
    assert rc == 2
    assert pattern in capsys.readouterr().err


def test_evaluate_two_policies_of_one_name_are_refused(trained, tmp_path, capsys):
    rc = evaluate.main(["--env", BASE_ID, "--policies", f"res:{trained}", f"res:{trained}", "--episodes", "1",
                        "--workers", "1", "--out", str(tmp_path)])
    assert rc == 2 and "given twice" in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()


def test_evaluate_out_that_cannot_be_written_fails_before_any_episode(tmp_path, capsys):
    as_file = tmp_path / "a_file"
    as_file.write_text("x")
    rc = evaluate.main(["--env", BASE_ID, "--episodes", "1", "--workers", "1", "--out", str(as_file)])
    assert rc == 2 and "cannot write there" in capsys.readouterr().err
    read_only = tmp_path / "ro"
    read_only.mkdir()
    read_only.chmod(0o500)
    try:
        # root writes into a mode-0500 folder; /proc/self is an existing folder nobody can create files in
        target = read_only if not os.access(read_only, os.W_OK) else Path("/proc/self")
        t0 = time.time()
        rc = evaluate.main(["--env", BASE_ID, "--episodes", "1", "--workers", "1", "--out", str(target)])
        assert rc == 2 and "cannot write there" in capsys.readouterr().err
        assert time.time() - t0 < 10  # no episode ran
    finally:
        read_only.chmod(0o700)


def test_evaluate_writes_results_as_episodes_finish(tmp_path, monkeypatch):
    """An interruption keeps what was done: results.json holds every finished episode, marked incomplete."""
    done = []
    real = evaluate.run_episode

    def second_one_interrupted(job):
        if len(done) == 1:
            raise KeyboardInterrupt
        done.append(job)
        return real(job)

    monkeypatch.setattr(evaluate, "run_episode", second_one_interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluate.main(["--env", BASE_ID, "--episodes", "2", "--workers", "1", "--no-plots", "--out", str(tmp_path),
                       "--env-kwargs", '{"wheel_model": "ideal", "episode_duration": 0.3}'])
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["complete"] is False and len(data["episodes"]) == 1


def test_evaluate_prints_the_table_when_a_plot_fails(tmp_path, monkeypatch, capsys):
    def broken_plot(*args):
        raise RuntimeError("no display")

    monkeypatch.setattr(evaluate, "plot", broken_plot)
    rc = evaluate.main(["--env", BASE_ID, "--episodes", "1", "--workers", "1", "--out", str(tmp_path),
                        "--env-kwargs", '{"wheel_model": "ideal", "episode_duration": 0.3}'])
    out = capsys.readouterr()
    assert rc == 0 and "| nominal | baseline |" in out.out and "the plots failed" in out.err
    assert json.loads((tmp_path / "results.json").read_text())["complete"] is True


def test_evaluate_baseline_alone_in_process(tmp_path):
    """The baseline row is the α = 0 wrapper: its effort equals the env's own clipped action."""
    job = {"policy": "baseline", "path": None, "scenario": "nominal", "seed": EVAL_SEED_BASE, "env_id": BASE_ID,
           "env_kwargs": {"wheel_model": "ideal", "episode_duration": 0.5}, "skip": 0.0}
    r1 = evaluate.run_episode(job)
    r2 = evaluate.run_episode(job)
    assert r1 == r2 and r1["steps"] == 50


# ============================================================================= interrupt
@pytest.mark.parametrize("sig, group, extra", [
    (signal.SIGINT, False, {}),
    (signal.SIGTERM, False, {}),
    # Ctrl-C in a terminal: the whole process group, SubprocVecEnv's workers too
    (signal.SIGINT, True, {"n_envs": 2, "vec_env": "subproc"}),
], ids=["SIGINT", "SIGTERM", "Ctrl-C-subproc"])
def test_interrupt_saves_and_resumes(tmp_path, sig, group, extra):
    cfg = tiny_config(tmp_path, n_timesteps=100_000, checkpoint_freq=200, eval_freq=0, **extra)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "baselines.train", "--config", str(cfg), "--out", str(out),
                             "--no-progress"], cwd=REPO, env=script_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=group)
    first = out / "checkpoints" / "rl_model_200_steps.json"  # the manifest: the last file of a checkpoint
    deadline = time.time() + 90
    try:
        while not first.is_file():
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            assert time.time() < deadline, "no checkpoint within 90 s"
            time.sleep(0.02)
        time.sleep(0.05)
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr[-3000:]
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert "interrupted after" in stdout
    assert (out / "policy.npz").is_file() and (out / "normalizer.npz").is_file() and (out / "model.zip").is_file()
    info = info_of(out)
    assert info["interrupted"] is True and 200 <= info["env_steps"] < 100_000
    assert load_run(out).num_timesteps == info["env_steps"]

    latest = checkpoint_steps(out)[-1]
    target = latest + 100
    proc = run_script("baselines.train", "--config", str(cfg), "--out", str(out), "--no-progress", "--resume",
                      "--n-timesteps", str(target))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"resuming from {out / 'checkpoints' / f'rl_model_{latest}_steps.zip'}" in proc.stdout
    info = info_of(out)
    assert info["env_steps"] == target and info["resumed_from_steps"] == latest and not info["interrupted"]


# ===================================================================== other algorithms
@pytest.mark.parametrize("source, extra", [
    ("base_residual_td3.yaml", {}),
    ("base_residual_ppo.yaml", {"n_envs": 1, "hyperparams": {"n_steps": 64, "batch_size": 32, "n_epochs": 2,
                                                             "learning_rate": 0.0003, "gamma": 0.98}}),
    # the native batched env, with periodic evaluation (normaliser statistics synced into the eval env)
    ("base_residual_ppo.yaml", {"n_envs": 4, "vec_env": "native",
                                "hyperparams": {"n_steps": 16, "batch_size": 32, "n_epochs": 2}}),
    ("base_residual_sac.yaml", {"n_envs": 2, "vec_env": "native"}),
])
def test_td3_and_ppo_train(tmp_path, capsys, source, extra):
    cfg = tiny_config(tmp_path, source, n_timesteps=200, eval_freq=100, checkpoint_freq=100, **extra)
    out = tmp_path / "run"
    rc = train.main(["--config", str(cfg), "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err[-3000:]
    info = info_of(out)
    assert info["env_steps"] >= 200
    assert info["vec_env"] == extra.get("vec_env", "dummy")
    assert (out / "eval" / "evaluations.npz").is_file()
    run = load_run(out)
    assert run.config.algo == load_train_config(cfg).algo
    assert checkpoint_steps(out)


def test_train_bad_config_exits_2(tmp_path, capsys):
    cfg = tiny_config(tmp_path, algo="ddpg")
    assert train.main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "algo" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_train_seed_into_eval_seeds_refused(tmp_path, capsys):
    cfg = tiny_config(tmp_path)
    assert train.main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--seed", str(TRAIN_SEED_LIMIT)]) == 2
    assert "evaluation seeds" in capsys.readouterr().err


def test_resume_skips_a_checkpoint_with_a_file_missing(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (run / "checkpoints" / "rl_model_vecnormalize_300_steps.pkl").unlink()
    rc = train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                     "--n-timesteps", "350"])
    assert rc == 0  # from the checkpoint before, whose files are all there
    err = capsys.readouterr().err
    assert "skipping the checkpoint at 300 steps, cut short: rl_model_vecnormalize_300_steps.pkl is missing" in err
    assert info_of(run)["resumed_from_steps"] == 200


# ==================================================================== init_from (a later stage)
@pytest.fixture(scope="module")
def ppo_trained(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("ppo")
    cfg = tiny_config(tmp, "base_residual_ppo_errors.yaml", n_timesteps=128, eval_freq=0, checkpoint_freq=64,
                      n_envs=2, hyperparams={"n_steps": 32, "batch_size": 32, "n_epochs": 2, "learning_rate": 0.01},
                      policy_kwargs={"net_arch": {"pi": [], "vf": [16]}})
    out = tmp / "run"
    assert train.main(["--config", str(cfg), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.mark.parametrize("source", ["folder", "checkpoint"])
def test_init_from_takes_weights_stats_and_steps(ppo_trained, tmp_path, capsys, source):
    import torch

    path = ppo_trained if source == "folder" else ppo_trained / "checkpoints" / "rl_model_128_steps.zip"
    src = load_run(path)
    w = src.policy.action_net.weight.detach().clone()
    assert w.abs().max() > 0, "the source run did not move off zero; the test would prove nothing"
    cfg = load_train_config(ppo_trained / "config.yaml").to_dict()
    cfg.update(init_from=str(path), n_timesteps=int(src.num_timesteps), initial_std=0.3, n_envs=4, scenario="all")
    cfg_file = tmp_path / "stage2.yaml"
    cfg_file.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "stage2"
    # n_timesteps = the source's steps: nothing left to learn, so the saved model is the initialised one
    assert train.main(["--config", str(cfg_file), "--out", str(out), "--no-progress"]) == 0, capsys.readouterr().err
    run = load_run(out)
    assert torch.equal(run.policy.action_net.weight, w)
    assert run.num_timesteps == src.num_timesteps
    assert torch.allclose(run.policy.log_std.exp(), torch.full((3,), 0.3))  # exploration restarted
    expected = src.normalizer
    # carried over, not fresh: the reset observations of the new envs are added to the source's count
    assert expected.count > 100 and run.normalizer.count == pytest.approx(expected.count + 4)
    np.testing.assert_allclose(run.normalizer.mean, expected.mean, atol=0.2)
    assert info_of(out)["init_from"] == str(src.files[0])


@pytest.mark.parametrize("case,pattern", [
    ("missing", "no trained model"),
    ("truncated", "not a policy file"),
    ("no_normaliser", "no normaliser"),
    ("other_architecture", "do not fit this config's policy"),
    ("other_observation", "do not fit this config's policy"),
    ("pickled_only", "--trust"),
])
def test_init_from_errors(ppo_trained, tmp_path, capsys, case, pattern):
    path = tmp_path / "src"
    shutil.copytree(ppo_trained, path)
    cfg = load_train_config(ppo_trained / "config.yaml").to_dict()
    if case == "missing":
        path = tmp_path / "nowhere"
    elif case == "truncated":
        data = (path / "policy.npz").read_bytes()
        (path / "policy.npz").write_bytes(data[: len(data) // 2])
    elif case == "no_normaliser":
        (path / "normalizer.npz").unlink()
    elif case == "pickled_only":
        (path / "policy.npz").unlink()
    elif case == "other_architecture":
        cfg["policy_kwargs"] = {"net_arch": {"pi": [8], "vf": [16]}}
    else:
        cfg["wrapper_kwargs"] = {**cfg["wrapper_kwargs"], "observation_keys": ["pose_error"]}
    cfg["init_from"] = str(path)
    cfg_file = tmp_path / "stage2.yaml"
    cfg_file.write_text(yaml.safe_dump(cfg))
    assert train.main(["--config", str(cfg_file), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "init_from" in err and pattern in err, err


def test_fixed_std_holds_the_exploration_std(ppo_trained, tmp_path, capsys):
    import torch

    cfg = load_train_config(ppo_trained / "config.yaml").to_dict()
    cfg.update(fixed_std=True, initial_std=0.2, init_from=str(ppo_trained), n_timesteps=256)
    cfg_file = tmp_path / "fixed.yaml"
    cfg_file.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "fixed"
    assert train.main(["--config", str(cfg_file), "--out", str(out), "--no-progress"]) == 0, capsys.readouterr().err
    run = load_run(out)
    assert run.num_timesteps == 256
    assert torch.equal(run.policy.log_std, torch.full((3,), np.log(0.2), dtype=torch.float32))
    # the same run with the std learned moves it (so the check above can fail)
    cfg.update(fixed_std=False)
    cfg_file.write_text(yaml.safe_dump(cfg))
    assert train.main(["--config", str(cfg_file), "--out", str(tmp_path / "learned"), "--no-progress"]) == 0
    assert not torch.equal(load_run(tmp_path / "learned").policy.log_std,
                           torch.full((3,), np.log(0.2), dtype=torch.float32))


def test_fixed_std_is_for_ppo(tmp_path):
    cfg = yaml.safe_load(tiny_config(tmp_path).read_text())  # SAC
    cfg["fixed_std"] = True
    (tmp_path / "sac.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="sac.yaml.*fixed_std is for PPO"):
        load_train_config(tmp_path / "sac.yaml")


def test_init_from_must_be_a_path(tmp_path):
    cfg = yaml.safe_load(tiny_config(tmp_path).read_text())
    cfg["init_from"] = 3
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="bad.yaml.*init_from"):
        load_train_config(tmp_path / "bad.yaml")


def test_plot_learning_curves(trained, tmp_path):
    """The learning-curve script reads a run's TensorBoard log and evaluations and writes a PNG."""
    from baselines import plot_learning_curves

    out = tmp_path / "curves.png"
    assert plot_learning_curves.main(["--runs", f"res:{trained}", "--out", str(out)]) == 0
    assert out.is_file() and out.stat().st_size > 1000
    steps, values = plot_learning_curves.training_curve(trained)
    assert steps.size == values.size


# ===================================================================== the imitation stage (DAgger)
def test_discounted_returns():
    from baselines.imitation import discounted_returns

    rewards = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 1.0]])
    dones = np.array([[0, 0], [1, 0], [0, 0], [0, 0]], dtype=float)
    G, trusted = discounted_returns(rewards, dones, gamma=0.5)
    np.testing.assert_allclose(G[:, 0], [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4])
    np.testing.assert_allclose(G[:, 1], [1 + 0.5 + 0.25 + 0.125, 1 + 0.5 + 0.25, 1.5, 1])
    # 5/(1 − γ) = 10 steps ≥ T: only the episode that ended inside the rollout is trusted
    np.testing.assert_array_equal(trusted, [[True, False], [True, False], [False, False], [False, False]])


@pytest.fixture(scope="module")
def imitated(tmp_path_factory) -> tuple[Path, str]:
    tmp = tmp_path_factory.mktemp("imitation")
    cfg = tiny_config(tmp, "wholebody_residual_ppo_imitation.yaml", n_timesteps=1200, eval_freq=400,
                      checkpoint_freq=400, n_envs=4,
                      hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 2, "learning_rate": 0.0003},
                      policy_kwargs={"net_arch": {"pi": [32, 32], "vf": [32, 32]}},
                      imitation={"iterations": 2, "steps": 400, "epochs": 40, "batch_size": 64})
    data = yaml.safe_load(cfg.read_text())
    data["env_kwargs"].update(episode_duration=1.0, regulation_end=0.4)  # the jump inside the 1 s episodes
    cfg.write_text(yaml.safe_dump(data))
    out = tmp / "run"
    proc = run_script("baselines.train", "--config", str(cfg), "--out", str(out), "--no-progress", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc.stdout


def test_imitation_stage_fits_the_expert(imitated):
    """The checkpoint after the imitation stage acts much nearer the expert than the zero residual (the
    baseline) does, on episodes it was not fitted on; its steps count in the run's total."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.common import make_native_vec_env
    from baselines.imitation import _current_labels

    out, stdout = imitated
    info = info_of(out)["imitation"]
    assert [r["acted_by"] for r in info["rounds"]] == ["expert", "fit 1"]
    assert info["env_steps"] == 800 and info["rounds"][-1]["samples"] == 800
    assert "imitation round 2/2" in stdout
    assert checkpoint_steps(out)[0] == 800 and info_of(out)["env_steps"] >= 1200
    # the learning curve starts where the imitation stage ended; each round's episodes have a return
    evals = np.load(out / "eval" / "evaluations.npz")
    assert evals["timesteps"][0] == 800 and len(evals["timesteps"]) >= 2
    assert all(r["episodes"] >= 4 and r["episode_return_mean"] < 0 for r in info["rounds"])
    cfg = load_train_config(out / "config.yaml")
    model = PPO.load(out / "checkpoints" / "rl_model_800_steps.zip", device="cpu")
    venv = make_native_vec_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, True, cfg.wrapper_kwargs, 4)
    venv = VecNormalize.load(str(out / "checkpoints" / "rl_model_vecnormalize_800_steps.pkl"), venv)
    venv.training = False
    venv.seed(777)
    obs = venv.reset()
    labels = _current_labels(venv, None, None)
    err_fit, err_zero = [], []
    for _ in range(100):
        with torch.no_grad():
            act = model.policy.get_distribution(torch.as_tensor(obs, dtype=torch.float32)).distribution.mean.numpy()
        act = np.clip(act, -1, 1)
        err_fit.append(np.mean((act - labels) ** 2))
        err_zero.append(np.mean(labels ** 2))
        obs, _, dones, infos = venv.step(act.astype(np.float32))
        labels = _current_labels(venv, infos, dones)
    venv.close()
    assert np.mean(err_zero) > 1e-3  # the expert differs from the baseline on these episodes
    assert np.mean(err_fit) < 0.3 * np.mean(err_zero), (np.mean(err_fit), np.mean(err_zero))
    # the critic was warmed up: better than a constant at the mean
    assert info["value_fit_mse"] < 0.5 * info["value_target_std"] ** 2


def test_resume_skips_the_imitation_stage(imitated, tmp_path):
    out, _ = imitated
    run = tmp_path / "run"
    shutil.copytree(out, run)
    for p in (run / "checkpoints").glob("rl_model_*"):  # back to the checkpoint after the stage
        if "_800_steps." not in p.name:
            p.unlink()
    proc = run_script("baselines.train", "--config", str(run / "config.yaml"), "--out", str(run), "--resume",
                      "--no-progress", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resuming from" in proc.stdout and "imitation round" not in proc.stdout
    assert info_of(run)["env_steps"] >= 1200 and info_of(run)["imitation"] is None


def test_evaluate_the_expert_beside_the_baseline(imitated, tmp_path):
    """``--policies expert`` runs the imitation expert of the learned policy's config, in its env: on
    these 1 s episodes with the jump at 0.4 s it tracks better than the baseline, as the expert should."""
    out, _ = imitated
    rc = evaluate.main(["--env", WB_ID, "--policies", "baseline", "expert", f"imitated:{out}", "--episodes", "2",
                        "--workers", "1", "--skip", "0.3", "--no-plots", "--out", str(tmp_path)])
    assert rc == 0
    records = json.loads((tmp_path / "results.json").read_text())["episodes"]
    by = {p: np.mean([r["rms_position_error"] for r in records if r["policy"] == p])
          for p in ("baseline", "expert", "imitated")}
    assert by["expert"] < 0.9 * by["baseline"], by
    assert "| expert |" in (tmp_path / "results.md").read_text()


def test_plot_learning_curves_with_imitation_rounds(imitated, tmp_path):
    from baselines import plot_learning_curves

    out, _ = imitated
    steps, returns = plot_learning_curves.imitation_rounds(out)
    np.testing.assert_array_equal(steps, [400, 800])
    assert returns.shape == (2,) and (returns < 0).all()
    png = tmp_path / "curves.png"
    assert plot_learning_curves.main(["--runs", f"imitated:{out}", "--out", str(png)]) == 0 and png.is_file()
    assert plot_learning_curves.imitation_rounds(tmp_path)[0].size == 0  # no train_info: no rounds


# ============================================= run ids, whole files, a full disk (issue 18)
def test_resume_continues_only_its_own_run(trained, tmp_path, capsys):
    """A newer checkpoint of another run (copied in, or left by another run) is never resumed."""
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    other = tmp_path / "other"
    shutil.copytree(trained, other)
    # the other run, resumed under its own new id, to 400 steps: its checkpoint at 400 is of another run
    cfg = yaml.safe_load((other / "config.yaml").read_text())
    cfg["run_id"] = "another-run"
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    for m in (other / "checkpoints").glob("rl_model_*_steps.json"):
        m.write_text(m.read_text().replace(info_of(trained)["run_id"], "another-run"))
    assert train.main(["--config", str(other / "config.yaml"), "--out", str(other), "--no-progress", "--resume",
                       "--n-timesteps", "400"]) == 0
    for p in (other / "checkpoints").glob("*_400_steps.*"):
        shutil.copy(p, run / "checkpoints" / p.name)
    capsys.readouterr()
    assert train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                       "--n-timesteps", "450"]) == 0
    err = capsys.readouterr().err
    assert "skipping the checkpoint at 400 steps, it belongs to run another-run" in err
    assert info_of(run)["resumed_from_steps"] == 300
    # a checkpoint file changed after it was written is not resumed either
    ck = run / "checkpoints" / "rl_model_300_steps.zip"
    data = bytearray(ck.read_bytes())
    data[len(data) // 2] ^= 0xFF
    ck.write_bytes(bytes(data))
    for p in [*(run / "checkpoints").glob("*_400_steps.*"), *(run / "checkpoints").glob("*_450_steps.*")]:
        p.unlink()  # the resume above wrote its own checkpoint at 400
    assert train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                       "--n-timesteps", "450"]) == 0
    assert "rl_model_300_steps.zip has changed since" in capsys.readouterr().err
    assert info_of(run)["resumed_from_steps"] == 200


def test_resume_of_a_run_without_run_id_is_refused(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["run_id"] = None
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    before = _snapshot(run)
    assert train.main(["--config", str(run / "config.yaml"), "--out", str(run), "--no-progress", "--resume",
                       "--n-timesteps", "400"]) == 2
    assert "has no run_id" in capsys.readouterr().err and _snapshot(run) == before


def test_force_changes_nothing_until_the_new_model_is_built(ppo_trained, tmp_path, capsys):
    """--force with a config whose model cannot be built (init_from of another architecture) leaves the
    old run whole; it used to delete it first."""
    run = tmp_path / "run"
    shutil.copytree(ppo_trained, run)
    before = _snapshot(run)
    cfg = load_train_config(ppo_trained / "config.yaml").to_dict()
    cfg.update(init_from=str(ppo_trained), policy_kwargs={"net_arch": {"pi": [8], "vf": [16]}}, run_id=None)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    assert train.main(["--config", str(bad), "--out", str(run), "--no-progress", "--force"]) == 2
    assert "do not fit" in capsys.readouterr().err
    assert _snapshot(run) == before and load_run(run).num_timesteps == 128


def test_threads_must_be_positive(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train.main(["--config", str(tiny_config(tmp_path)), "--out", str(tmp_path / "run"), "--threads", "0"])
    assert "--threads: expected an integer ≥ 1" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_full_disk_is_reported_and_the_run_resumes(tmp_path, capsys, monkeypatch):
    """ENOSPC while a checkpoint is written: a clear error naming the newest whole checkpoint, no half-written
    file, and the run resumes from that checkpoint once there is space."""
    import errno

    from omni_gym import policy_files as policy_io

    cfg = tiny_config(tmp_path, n_timesteps=300, eval_freq=0, checkpoint_freq=100)
    out = tmp_path / "run"
    real = policy_io.atomic_write
    calls = {"n": 0}

    def full_after_a_while(path, write):
        calls["n"] += 1
        if "_200_steps" in Path(path).name and Path(path).suffix == ".npz":
            def partial(p):
                Path(p).write_bytes(b"half a file")
                raise OSError(errno.ENOSPC, "No space left on device", str(p))
            return real(path, partial)
        return real(path, write)

    monkeypatch.setattr(policy_io, "atomic_write", full_after_a_while)
    monkeypatch.setattr(train, "atomic_write", full_after_a_while)
    monkeypatch.setattr(train, "save_policy", lambda path, *a: policy_io.save_policy(path, *a))
    rc = train.main(["--config", str(cfg), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1 and "the disk is full (No space left on device" in err, err
    assert "The newest complete checkpoint is rl_model_100_steps.zip" in err and "--resume" in err
    assert not list(out.rglob(".tmp-*")) and not (out / "checkpoints" / "rl_model_200_steps.json").exists()
    assert not (out / ".lock").exists()
    monkeypatch.undo()
    assert train.main(["--config", str(cfg), "--out", str(out), "--no-progress", "--resume"]) == 0
    assert info_of(out)["resumed_from_steps"] == 100 and load_run(out).num_timesteps == 300


def test_physics_threads_reach_the_native_env():
    """``--physics-threads`` (what baselines.sweep budgets per trial) sets the batched env's physics threads;
    without it the env takes one per CPU."""
    from baselines.common import make_native_vec_env

    for nthread, expected in ((1, 1), (None, min(os.cpu_count() or 1, 4))):
        venv = make_native_vec_env("omni_gym/YoubotBaseTracking-v0", {"wheel_model": "ideal"}, "nominal", True,
                                   {"alpha": 1.0}, 4, nthread=nthread)
        assert venv.venv.venv.unwrapped.core.physics.nthread == expected
        venv.close()
    with pytest.raises(SystemExit):
        train.parse_args(["--config", "x.yaml", "--physics-threads", "0"])
