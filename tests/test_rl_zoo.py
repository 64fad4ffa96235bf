"""RL Baselines3 Zoo integration: the shipped configs/zoo/*.yml train and replay with ``rl_zoo3``.

The Zoo runs as the user runs it (``python -m rl_zoo3.train`` / ``rl_zoo3.enjoy`` in a subprocess) on
the shipped hyperparameter files with short episodes (1 s) and a few hundred steps. The residual setup
is checked to act on top of the paper's baseline: the replayed policy tracks like the baseline, far
better than no action.
"""

from __future__ import annotations

import csv
import inspect
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

import omni_gym
from baselines.config import load_train_config
from omni_gym.config import load_scenario
from omni_gym.wrappers import ResidualWrapper

ROOT = Path(__file__).resolve().parents[1]

_GYM_TIME_LIMIT = (gym.wrappers.TimeLimit, gym.wrappers.common.TimeLimit)


@pytest.fixture(autouse=True)
def _undo_rl_zoo3_time_limit_patch():
    """Importing rl_zoo3 replaces Gymnasium's TimeLimit process-wide (rl_zoo3/gym_patches.py adds
    ``info["TimeLimit.truncated"]``); put Gymnasium's own back, so that the other tests run in this
    process (pytest-xdist workers) see Gymnasium as it is."""
    yield
    gym.wrappers.TimeLimit, gym.wrappers.common.TimeLimit = _GYM_TIME_LIMIT
    if hasattr(gym.envs.registration, "TimeLimit"):  # rl_zoo3 adds it there too
        del gym.envs.registration.TimeLimit
ZOO = ROOT / "configs" / "zoo"
BASE, WHOLE_BODY = omni_gym.ENV_IDS
RUN = f"{BASE.replace('/', '-')}"  # the Zoo's folder and file name for an env id with a namespace
TIMEOUT_S = 180  # one Zoo command takes ~5 s here; the limit only catches a hang

# each shipped Zoo entry and the training config of ours it mirrors
MIRRORS = {
    ("sac.yml", BASE): "base_residual_sac.yaml",
    ("sac.yml", WHOLE_BODY): "wholebody_residual_sac.yaml",
    ("ppo.yml", BASE): "base_residual_ppo.yaml",
    ("sac_scratch.yml", BASE): "base_scratch_sac.yaml",
    ("sac_scratch.yml", WHOLE_BODY): "wholebody_scratch_sac.yaml",
}
ZOO_ONLY_KEYS = {"n_timesteps", "policy", "normalize", "env_wrapper", "env_kwargs", "n_envs", "policy_kwargs"}


def _short_episodes(tmp_path: Path, name: str, seconds: float = 1.0) -> Path:
    """The shipped Zoo file with shorter episodes, everything else as shipped (``--env-kwargs`` on the
    command line would replace the whole env_kwargs, scenario included)."""
    hp = yaml.safe_load((ZOO / name).read_text())
    for entry in hp.values():
        entry["env_kwargs"]["episode_duration"] = seconds
    path = tmp_path / name
    path.write_text(yaml.safe_dump(hp))
    return path


def _zoo(script: str, *args: str, cwd: Path) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-m", f"rl_zoo3.{script}", "--gym-packages", "omni_gym",
                           "--num-threads", "1", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert proc.returncode == 0, f"rl_zoo3.{script} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def _train_and_enjoy(tmp_path: Path, conf: str, steps: int = 300) -> tuple[Path, str]:
    logs = tmp_path / "logs"
    _zoo("train", "--algo", "sac", "--env", BASE, "--conf-file", str(_short_episodes(tmp_path, conf)),
         "-n", str(steps), "--eval-freq", "-1", "--seed", "0", "--log-folder", str(logs), cwd=tmp_path)
    run = logs / "sac" / f"{RUN}_1"
    out = _zoo("enjoy", "--algo", "sac", "--env", BASE, "--folder", str(logs), "--exp-id", "1", "--no-render",
               "--deterministic", "-n", "250", cwd=tmp_path)
    return run, out


def _monitor_episodes(run: Path) -> list[dict[str, str]]:
    with open(run / "0.monitor.csv") as f:
        next(f)  # the JSON header line
        return list(csv.DictReader(f))


def test_sac_from_scratch_trains_and_replays(tmp_path):
    from stable_baselines3 import SAC

    run, out = _train_and_enjoy(tmp_path, "sac_scratch.yml")
    model = SAC.load(run / f"{RUN}.zip", buffer_size=1)
    assert model.num_timesteps == 300
    assert model.observation_space.shape == (28,)  # the env's own observation: no wrapper
    assert (run / RUN / "vecnormalize.pkl").is_file()
    assert [int(e["l"]) for e in _monitor_episodes(run)] == [100, 100, 100]  # 1 s episodes at 100 Hz
    # enjoy: 250 steps are two whole episodes
    assert "2 Episodes" in out and "Mean episode length: 100.00" in out


def test_residual_sac_trains_on_top_of_the_baseline(tmp_path):
    from rl_zoo3.utils import create_test_env, get_saved_hyperparams
    from stable_baselines3 import SAC

    run, out = _train_and_enjoy(tmp_path, "sac.yml")
    assert "2 Episodes" in out
    assert "omni_gym.wrappers.ResidualWrapper" in (run / RUN / "config.yml").read_text()  # what enjoy rebuilds
    model = SAC.load(run / f"{RUN}.zip", buffer_size=1)
    assert model.observation_space.shape == (28 + 3,)  # the baseline's action appended

    # replay as rl_zoo3.enjoy builds it (saved hyperparameters, wrapper, normaliser), one episode
    hp, stats = get_saved_hyperparams(str(run / RUN), test_mode=True)
    env_kwargs = hp.pop("env_kwargs")
    venv = create_test_env(BASE, stats_path=stats, seed=0, should_render=False, hyperparams=hp,
                           env_kwargs=env_kwargs)
    obs, errors, infos = venv.reset(), [], [{}]
    for _ in range(100):
        obs, _, done, infos = venv.step(model.predict(obs, deterministic=True)[0])
        errors.append(infos[0]["position_error"])
        if done[0]:
            break
    venv.close()
    assert len(errors) == 100 and "baseline_action" in infos[0] and "residual" in infos[0]
    residual_error = float(np.mean(errors))

    def mean_error(env: gym.Env) -> float:
        env.reset(seed=0)
        errs = []
        while True:
            *_, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
            errs.append(info["position_error"])
            if terminated or truncated:
                return float(np.mean(errs))

    baseline_error = mean_error(ResidualWrapper(gym.make(BASE, **env_kwargs), alpha=0.0))
    idle_error = mean_error(gym.make(BASE, **env_kwargs))
    # an (almost untrained) residual of at most α = 0.1 on the baseline tracks like the baseline
    assert residual_error == pytest.approx(baseline_error, rel=0.25)
    assert residual_error < 0.5 * idle_error


def _as_lists(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


@pytest.mark.parametrize("name", ["sac.yml", "ppo.yml", "sac_scratch.yml"])
def test_shipped_zoo_files(name):
    """Both envs in every file; our training configs' values; keys the algorithm takes; envs that build."""
    from rl_zoo3.utils import ALGOS, get_wrapper_class

    hp = yaml.safe_load((ZOO / name).read_text())
    assert set(hp) == set(omni_gym.ENV_IDS)
    algo = name.split(".")[0].split("_")[0]
    accepted = set(inspect.signature(ALGOS[algo].__init__).parameters)
    for env_id, entry in hp.items():
        assert set(entry) - ZOO_ONLY_KEYS <= accepted, f"{name}/{env_id}: keys {algo.upper()} does not take"
        assert eval(entry["normalize"]) == {"norm_obs": True, "norm_reward": False, "clip_obs": 10.0}
        policy_kwargs = eval(entry["policy_kwargs"])
        assert isinstance(policy_kwargs, dict)
        mirror = MIRRORS.get((name, env_id))
        cfg = load_train_config(ROOT / "configs" / (mirror or "base_residual_ppo.yaml"))
        if mirror is None:  # the untuned whole-body PPO: the vehicle's PPO with the whole body's env settings
            env_cfg = load_train_config(ROOT / "configs" / "wholebody_residual_sac.yaml")
            cfg.env_kwargs, cfg.wrapper_kwargs = env_cfg.env_kwargs, env_cfg.wrapper_kwargs
        assert cfg.algo == algo
        for key, value in cfg.hyperparams.items():
            assert entry[key] == value, f"{name}/{env_id}: {key}"
        assert entry["n_timesteps"] == cfg.n_timesteps and entry.get("n_envs", 1) == cfg.n_envs
        assert policy_kwargs.pop("net_arch") == cfg.policy_kwargs["net_arch"]
        if algo == "ppo":
            assert policy_kwargs.pop("log_std_init") == pytest.approx(math.log(cfg.initial_std), abs=1e-4)
        assert policy_kwargs == {}
        # the training scenario written out: it must stay what omni_gym/scenarios says
        assert entry["env_kwargs"] == _as_lists({**cfg.env_kwargs, **load_scenario(cfg.scenario, env_id)})
        if cfg.residual:
            assert entry["env_wrapper"] == [{"omni_gym.wrappers.ResidualWrapper": cfg.wrapper_kwargs}]
            if algo == "sac":
                assert entry["learning_starts"] == 0  # as baselines.train: no uniformly random residuals
        else:
            assert "env_wrapper" not in entry  # baselines.train's scratch wrapper (α = 1, nothing appended)
            assert cfg.wrapper_kwargs == {"alpha": 1.0, "append_baseline_action": False}
        wrap = get_wrapper_class(entry) or (lambda e: e)
        env = wrap(gym.make(env_id, **entry["env_kwargs"]))
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.isfinite(obs).all()
        env.close()
