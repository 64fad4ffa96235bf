"""Training killed with SIGKILL (no handler runs, nothing is saved at exit) resumes from its last checkpoint.

``tests/test_train_evaluate.py::test_interrupt_saves_and_resumes`` covers SIGINT, where train.py saves
on the way out. Here ``python -m baselines.train`` runs as a user starts it, on a tiny config (the ideal
plant, 1 s episodes, 16×16 networks) with a checkpoint every 100 steps; once the first checkpoint is
complete (SB3's CheckpointCallback writes the model, the replay buffer, then the normaliser, so the
normaliser's file, once whole, marks a complete checkpoint) the process is killed with SIGKILL, then restarted
with ``--resume``; two more tests fake a kill in the middle of the next save. About 30 s on two cores.

A checkpoint's files are each written whole (a temporary name, then a rename), and its manifest
(``rl_model_<N>_steps.json``: the run id, each file's size and SHA-256) comes last: a checkpoint without a
whole manifest was cut short, and ``--resume`` skips it.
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

import pytest
import yaml

from baselines.common import load_run

REPO = Path(__file__).resolve().parents[1]
CHECKPOINT_FREQ = 100


def tiny_config(folder: Path) -> Path:
    """configs/base_residual_sac.yaml made tiny, a checkpoint every 100 steps, no periodic evaluation."""
    cfg = yaml.safe_load((REPO / "configs" / "base_residual_sac.yaml").read_text())
    cfg.update(n_timesteps=100_000, checkpoint_freq=CHECKPOINT_FREQ, eval_freq=0)
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "wheel_model": "ideal", "episode_duration": 1.0}
    cfg["hyperparams"] = {**cfg["hyperparams"], "buffer_size": 1000, "batch_size": 32}
    cfg["policy_kwargs"] = {**cfg["policy_kwargs"], "net_arch": [16, 16]}
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def train_cmd(cfg: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "baselines.train", "--config", str(cfg), "--out", str(out), "--no-progress", *extra]


def script_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}


def checkpoints(run: Path) -> dict[str, list[int]]:
    """Step counts of the checkpoint files of each kind."""
    def steps(pattern: str) -> list[int]:
        return sorted(int(p.stem.split("_")[-2]) for p in (run / "checkpoints").glob(pattern))
    return {"model": steps("rl_model_[0-9]*_steps.zip"), "replay": steps("rl_model_replay_buffer_*_steps.pkl"),
            "normaliser": steps("rl_model_vecnormalize_*_steps.pkl"), "manifest": steps("rl_model_[0-9]*_steps.json")}


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> tuple[Path, Path]:
    """(config, run folder) of a training run SIGKILLed right after its first complete checkpoint."""
    tmp = tmp_path_factory.mktemp("kill")
    cfg = tiny_config(tmp)
    out = tmp / "run"
    proc = subprocess.Popen(train_cmd(cfg, out), cwd=REPO, env=script_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    first = out / "checkpoints" / f"rl_model_{CHECKPOINT_FREQ}_steps.json"  # renamed into place: whole
    deadline = time.monotonic() + 90
    try:
        while not first.is_file():
            assert proc.poll() is None, f"train.py exited early:\n{proc.communicate()[1][-3000:]}"
            assert time.monotonic() < deadline, "no checkpoint within 90 s"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == -signal.SIGKILL, stderr[-3000:]
    return cfg, out


def test_kill_leaves_the_checkpoint_and_nothing_else(killed_run):
    _, out = killed_run
    # no exit handler ran: no final model, normaliser or train_info
    for name in ("model.zip", "vecnormalize.pkl", "train_info.json"):
        assert not (out / name).exists(), name
    ck = checkpoints(out)
    assert CHECKPOINT_FREQ in ck["model"]
    # every checkpoint with a manifest is complete; a kill during the next save leaves no manifest for it,
    # and at most temporary files (renamed into place only once whole)
    whole = ck["manifest"]
    assert CHECKPOINT_FREQ in whole and set(whole) <= set(ck["model"]) & set(ck["replay"]) & set(ck["normaliser"])


def test_resume_after_kill_continues_from_the_checkpoint(killed_run, tmp_path):
    cfg, killed = killed_run
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    latest = checkpoints(out)["manifest"][-1]
    target = latest + 150  # not a multiple of the checkpoint interval: the final save is the run's own
    proc = subprocess.run(train_cmd(cfg, out, "--resume", "--n-timesteps", str(target)), cwd=REPO, env=script_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"resuming from {out / 'checkpoints' / f'rl_model_{latest}_steps.zip'}" in proc.stdout
    info = json.loads((out / "train_info.json").read_text())
    assert info["resumed_from_steps"] == latest, info
    assert info["env_steps"] == target and info["interrupted"] is False, info
    run = load_run(out)
    assert run.num_timesteps == target
    # the step counter went on from the checkpoint's: the next checkpoints are at its multiples
    assert checkpoints(out)["model"] == [k for k in range(CHECKPOINT_FREQ, target + 1, CHECKPOINT_FREQ)]


def test_resume_skips_a_checkpoint_cut_short_by_the_kill(killed_run, tmp_path):
    """A kill in the middle of a save leaves a truncated zip and no manifest: --resume skips that checkpoint
    (with a note) and resumes from the newest complete one (it used to take the newest zip and exit 2)."""
    cfg, killed = killed_run
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    latest = checkpoints(out)["manifest"][-1]
    for p in (out / "checkpoints").glob("rl_model_*"):  # anything the kill cut short after it
        if int(p.stem.split("_")[-2]) > latest:
            p.unlink()
    # what a kill in the middle of the next save leaves: half a model zip, no replay buffer, no normaliser
    complete = (out / "checkpoints" / f"rl_model_{latest}_steps.zip").read_bytes()
    cut = out / "checkpoints" / f"rl_model_{latest + CHECKPOINT_FREQ}_steps.zip"
    cut.write_bytes(complete[: len(complete) // 2])
    target = latest + 50
    proc = subprocess.run(train_cmd(cfg, out, "--resume", "--n-timesteps", str(target)), cwd=REPO, env=script_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"resuming from {out / 'checkpoints' / f'rl_model_{latest}_steps.zip'}" in proc.stdout
    assert f"skipping the checkpoint at {latest + CHECKPOINT_FREQ} steps, cut short" in proc.stderr
    assert json.loads((out / "train_info.json").read_text())["resumed_from_steps"] == latest


def test_resume_skips_a_checkpoint_with_a_truncated_normaliser(killed_run, tmp_path):
    """A normaliser cut short after its manifest was written (a disk that lost the file's tail): the size and
    SHA-256 in the manifest tell, and --resume skips the checkpoint."""
    cfg, killed = killed_run
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    folder = out / "checkpoints"
    latest = checkpoints(out)["manifest"][-1]
    for p in folder.glob("rl_model_*"):
        if int(p.stem.split("_")[-2]) > latest:
            p.unlink()
    nxt = latest + CHECKPOINT_FREQ
    for p in [*folder.glob(f"rl_model_{latest}_steps.*"), *folder.glob(f"rl_model_*_{latest}_steps.*")]:
        shutil.copy(p, folder / p.name.replace(f"_{latest}_steps", f"_{nxt}_steps"))
    manifest = folder / f"rl_model_{nxt}_steps.json"
    manifest.write_text(manifest.read_text().replace(f"_{latest}_steps", f"_{nxt}_steps"))
    norm = (folder / f"rl_model_vecnormalize_{latest}_steps.pkl").read_bytes()
    (folder / f"rl_model_vecnormalize_{nxt}_steps.pkl").write_bytes(norm[:-1])
    proc = subprocess.run(train_cmd(cfg, out, "--resume", "--n-timesteps", str(latest + 50)), cwd=REPO,
                          env=script_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (f"skipping the checkpoint at {nxt} steps, rl_model_vecnormalize_{nxt}_steps.pkl has changed since the "
            "checkpoint was written") in proc.stderr
    assert json.loads((out / "train_info.json").read_text())["resumed_from_steps"] == latest
