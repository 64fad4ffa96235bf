"""Train a residual policy on top of the computed-torque baseline (or one from scratch) with SB3.

    python -m baselines.train --config configs/base_residual_sac.yaml [--out DIR] [--resume]

Reads top to bottom: arguments, config, seeding, the env stack, the algorithm with its residual
initialisation, callbacks, learning, saving. The output folder holds ``model.zip``,
``vecnormalize.pkl``, ``config.yaml`` (the resolved config), ``train_info.json`` (command, wall time,
env steps), ``checkpoints/``, ``eval/`` (periodic evaluation on a separate env) and ``tb/``
(TensorBoard).

Residual-learning practice built in: the actor's output layer starts at zero, so the first policy is
exactly the baseline; exploration starts small (``initial_std``); there is no phase of uniformly random
actions before learning starts (SAC/TD3 ``learning_starts`` is forced to 0 for residual runs).
A later stage starts from a trained run with the config's ``init_from`` (``--resume`` continues one
run as saved); ``fixed_std`` holds PPO's exploration std at ``initial_std``. With ``imitation`` a PPO
residual first fits an expert controller by DAgger (:mod:`baselines.imitation`), saved as the first
checkpoint, before PPO learns on from it.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import shutil
import signal
import sys
import time
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from baselines.common import (
    TRAIN_SEED_LIMIT,
    acting_wrapper_kwargs,
    make_env,
    make_native_vec_env,
    run_files,
    write_json,
)
from baselines.imitation import run_imitation
from omni_gym.config import ConfigError, load_scenario, load_train_config


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="training config YAML (configs/*.yaml)")
    p.add_argument("--out", default=None, help="output folder (default runs/<config name>)")
    p.add_argument("--n-timesteps", type=int, default=None, help="override the config's n_timesteps")
    p.add_argument("--seed", type=int, default=None, help="override the config's seed")
    p.add_argument("--n-envs", type=int, default=None, help="override the config's n_envs")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out (its own "
                   "config: only n_timesteps may differ)")
    p.add_argument("--force", action="store_true", help="replace the run in a non-empty --out (its files are "
                   "deleted); without it, training into a folder that holds a run is refused")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--vec-env", choices=["auto", "dummy", "subproc", "native"], default=None,
                   help="override the config's vec_env: SB3's DummyVecEnv or SubprocVecEnv of single envs, or "
                        "omni_gym's batched env on mujoco.batch (native); auto = subproc for n_envs > 1, else dummy")
    return p.parse_args(argv)


def zero_init_actor(model, algo: str, initial_std: float) -> None:
    """Make the untrained policy output exactly zero residual, with small exploration."""
    with torch.no_grad():
        if algo == "sac":
            model.actor.mu.weight.zero_()
            model.actor.mu.bias.zero_()
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(math.log(initial_std))
        elif algo == "td3":
            for actor in (model.actor, model.actor_target):
                last = [m for m in actor.mu if isinstance(m, torch.nn.Linear)][-1]
                last.weight.zero_()
                last.bias.zero_()
        else:  # ppo
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()


def init_from_trained(model, algo_cls, path: Path, algo: str, initial_std: float) -> None:
    """Copy the policy of the trained model at ``path`` into the fresh ``model`` (config ``init_from``).

    The weights and the step count come from the source; the optimiser state does not (the new run's
    hyperparameters apply). PPO's exploration std restarts at ``initial_std``: a trained PPO policy's std
    has usually shrunk, and PPO's clipped update moves the mean by a fraction of the std per update.
    Raises ConfigError for a model of another algorithm or architecture.
    """
    try:
        src = algo_cls.load(path, device="cpu")
    except Exception as err:  # SB3 raises many types for a bad archive
        raise ConfigError(f"{path}: cannot load as a {algo.upper()} model: {err}") from None
    try:
        model.policy.load_state_dict(src.policy.state_dict())
    except RuntimeError as err:
        raise ConfigError(f"{path}: its policy does not fit this config's ({err})") from None
    model.num_timesteps = int(src.num_timesteps)
    if algo == "ppo":
        with torch.no_grad():
            model.policy.log_std.fill_(math.log(initial_std))


def _init_source(path: Path, normalize: bool) -> tuple[Path, Path | None]:
    """The model file and normaliser of an ``init_from`` path: a run folder (``model.zip``,
    ``vecnormalize.pkl``) or a model ``.zip``, whose normaliser is a checkpoint's
    ``rl_model_vecnormalize_<N>_steps.pkl`` or the ``vecnormalize.pkl`` beside it."""
    model, stats, _ = run_files(path)
    if not model.is_file():
        raise ConfigError(f"no trained model at {model}")
    if not _whole_model_zip(model):
        raise ConfigError(f"{model} is not a complete SB3 model archive")
    if not normalize:
        return model, None
    if not stats.is_file():
        raise ConfigError(f"{model} has no normaliser {stats.name} beside it (the config says normalize: true)")
    return model, stats


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)

    # --- config -------------------------------------------------------------------------------
    overrides = {}
    if args.n_timesteps is not None:
        overrides["n_timesteps"] = args.n_timesteps
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.n_envs is not None:
        overrides["n_envs"] = args.n_envs
    if args.vec_env is not None:
        overrides["vec_env"] = args.vec_env
    try:
        cfg = load_train_config(args.config, overrides)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("runs") / Path(args.config).stem)
    # --- the run folder belongs to one run: checked before anything in it is written -------------
    problem = _check_run_folder(out, cfg, args.resume, args.force)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.force and out.is_dir() and not args.resume:
        shutil.rmtree(out)  # asked for: the old run is replaced
    out.mkdir(parents=True, exist_ok=True)
    lock = _acquire_lock(out)
    if isinstance(lock, str):
        print(f"error: {lock}", file=sys.stderr)
        return 2
    try:
        return _train(args, cfg, out, argv)
    finally:
        lock.unlink(missing_ok=True)


def _train(args: argparse.Namespace, cfg: Any, out: Path, argv: list[str] | None) -> int:
    """The training of :func:`main` into the run folder ``out`` (locked, checked)."""
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    if cfg.seed * cfg.n_envs + cfg.n_timesteps // 1000 + cfg.n_envs >= TRAIN_SEED_LIMIT:
        print(f"error: seed {cfg.seed} reaches into the evaluation seeds (≥ {TRAIN_SEED_LIMIT})", file=sys.stderr)
        return 2
    latest = _latest_checkpoint(out) if args.resume else None
    source = None
    if cfg.init_from is not None and latest is None:
        try:
            source = _init_source(Path(cfg.init_from), cfg.normalize)
        except ConfigError as err:
            print(f"error: {args.config}: init_from: {err}", file=sys.stderr)
            return 2
    if args.resume and latest is None:
        print(f"error: --resume: no complete checkpoint in {out / 'checkpoints'}", file=sys.stderr)
        return 2
    if latest and cfg.normalize and not latest[1].is_file():
        print(f"error: --resume: checkpoint {latest[0].name} has no normaliser {latest[1].name}; "
              "resuming would pair the trained policy with fresh observation statistics (if that save was cut "
              "short, remove the checkpoint's files to resume from the one before)", file=sys.stderr)
        return 2
    resolved = cfg.to_dict()
    resolved["scenario_kwargs"] = load_scenario(cfg.scenario, cfg.env_id)  # for the record
    (out / "config.yaml").write_text(yaml.safe_dump({k: v for k, v in resolved.items() if k != "scenario_kwargs"},
                                                    sort_keys=False))
    (out / "resolved_scenario.yaml").write_text(yaml.safe_dump(resolved["scenario_kwargs"], sort_keys=False))

    # --- seeding and environments -----------------------------------------------------------
    torch.manual_seed(cfg.seed)  # SB3 seeds numpy, random and the envs from `seed`

    kind = cfg.vec_env if cfg.vec_env != "auto" else ("subproc" if cfg.n_envs > 1 else "dummy")

    def training_envs(wrapper_kwargs: dict):
        """The n_envs training envs of ``kind`` with these residual-wrapper kwargs (not normalised)."""
        if kind == "native":
            return make_native_vec_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, cfg.residual, wrapper_kwargs,
                                       cfg.n_envs)
        make = lambda: make_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, cfg.residual, wrapper_kwargs)  # noqa: E731
        if kind == "dummy":
            return DummyVecEnv([make] * cfg.n_envs)

        def make_in_worker():
            # Ctrl-C in a terminal reaches the whole process group: the workers ignore it and go on
            # serving steps until the main process, which stops training at the next step, closes them
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            return make()

        return SubprocVecEnv([make_in_worker] * cfg.n_envs)

    # the expert's labels are for the imitation stage alone (its own envs, below): the envs that PPO and
    # the evaluation step do not call the expert
    eval_wrapper = acting_wrapper_kwargs(cfg.wrapper_kwargs)
    venv = training_envs(eval_wrapper)
    # sub-env i gets seed·n_envs + i (SB3 seeds the env from the model's seed), so runs never share
    # episodes; a resumed run moves on by the steps already done, so it does not repeat them
    env_seed = cfg.seed * cfg.n_envs + (latest[2] // 1000 if latest else 0)
    if kind == "native":
        # the eval stack must mirror the training one (VecNormalize over VecMonitor) for SB3 to sync the
        # normaliser statistics into it
        eval_venv = VecMonitor(DummyVecEnv([lambda: make_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, cfg.residual,
                                                             eval_wrapper, monitor=False)]))
    else:
        eval_venv = DummyVecEnv([lambda: make_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, cfg.residual,
                                                  eval_wrapper)])
    eval_venv.seed(TRAIN_SEED_LIMIT - 1 - cfg.seed)  # a separate env, still below the evaluation seeds
    if cfg.normalize:
        stats = latest[1] if latest else (source[1] if source else None)
        if stats is not None and stats.is_file():
            try:
                venv = VecNormalize.load(str(stats), venv)
            except (ValueError, AssertionError) as err:  # another observation space
                print(f"error: {args.config}: {'init_from: ' if source else ''}{stats}: its observation "
                      f"statistics do not fit this config's observations ({err})", file=sys.stderr)
                return 2
        else:
            venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
        eval_venv = VecNormalize(eval_venv, norm_obs=True, norm_reward=False, clip_obs=10.0, training=False)

    # --- algorithm ----------------------------------------------------------------------------
    algo_cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg.algo]
    hp = dict(cfg.hyperparams)
    policy_kwargs = dict(cfg.policy_kwargs)
    if cfg.algo in ("sac", "td3") and cfg.residual:
        hp["learning_starts"] = 0  # no uniformly random actions: the baseline already acts well
    if cfg.algo == "td3":
        n_act = venv.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n_act), cfg.initial_std * np.ones(n_act))
    if cfg.algo == "ppo":
        policy_kwargs.setdefault("log_std_init", math.log(cfg.initial_std))
    if latest:
        print(f"resuming from {latest[0]}")
        model = algo_cls.load(latest[0], env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        model.set_random_seed(env_seed)
        replay = out / "checkpoints" / f"rl_model_replay_buffer_{latest[2]}_steps.pkl"
        if cfg.algo != "ppo" and replay.is_file():
            model.load_replay_buffer(replay)
    else:
        model = algo_cls(cfg.policy, venv, seed=env_seed, verbose=0, device="cpu",
                         tensorboard_log=str(out / "tb"), policy_kwargs=policy_kwargs, **hp)
        if source:
            print(f"starting from {source[0]}")
            try:
                init_from_trained(model, algo_cls, source[0], cfg.algo, cfg.initial_std)
            except ConfigError as err:
                print(f"error: {args.config}: init_from: {err}", file=sys.stderr)
                return 2
        elif cfg.residual:
            zero_init_actor(model, cfg.algo, cfg.initial_std)

    # --- imitation stage (config `imitation`): DAgger on the expert, then a checkpoint --------------
    imitation = None
    if cfg.imitation is not None and latest is None and source is None:
        t_im = time.time()
        teacher = training_envs(cfg.wrapper_kwargs)  # the same envs, reporting the expert's residual
        teacher.seed(env_seed)  # the episodes the training envs would have started with
        if cfg.normalize:  # the statistics gathered here go on to the training envs' normaliser
            teacher = VecNormalize(teacher, norm_obs=True, norm_reward=False, clip_obs=10.0)
        imitation = run_imitation(model, teacher, cfg.imitation_settings(), hp.get("gamma", model.gamma), env_seed)
        if cfg.normalize:
            venv.obs_rms = teacher.obs_rms.copy()
        teacher.close()
        imitation["wall_time_s"] = round(time.time() - t_im, 1)
        steps = model.num_timesteps
        model.save(out / "checkpoints" / f"rl_model_{steps}_steps.zip")
        if cfg.normalize:
            venv.save(str(out / "checkpoints" / f"rl_model_vecnormalize_{steps}_steps.pkl"))
        print(f"imitation: {steps} env steps in {imitation['wall_time_s']:.0f} s → checkpoint "
              f"rl_model_{steps}_steps.zip", flush=True)

    if cfg.fixed_std:
        with torch.no_grad():  # also after --resume: a loaded policy learns its std again otherwise
            model.policy.log_std.fill_(math.log(cfg.initial_std))
        model.policy.log_std.requires_grad_(False)

    # --- callbacks ------------------------------------------------------------------------------
    callbacks = []
    if cfg.checkpoint_freq > 0:  # 0: no periodic checkpoints (the final model is saved all the same)
        callbacks.append(CheckpointCallback(save_freq=max(cfg.checkpoint_freq // cfg.n_envs, 1),
                                            save_path=str(out / "checkpoints"), save_replay_buffer=cfg.algo != "ppo",
                                            save_vecnormalize=cfg.normalize))
    if cfg.eval_freq > 0:
        evaluation = EvalCallback(eval_venv, n_eval_episodes=cfg.eval_episodes,
                                  eval_freq=max(cfg.eval_freq // cfg.n_envs, 1),
                                  log_path=str(out / "eval"), best_model_save_path=str(out / "eval"),
                                  deterministic=True, verbose=0)
        if imitation is not None:  # the learning curve's first point: the policy the imitation stage left
            _evaluate_imitation(model, venv, eval_venv, evaluation, cfg.eval_episodes, out / "eval")
        if latest:  # a resume keeps the run's evaluation record and its best model
            _continue_evaluations(evaluation, out / "eval" / "evaluations.npz")
        callbacks.append(evaluation)

    # --- learn (Ctrl-C or SIGTERM: stop after the env step under way, save what there is) ------------
    class StopOnSignal(BaseCallback):
        """Ends ``learn`` at the next env step once a stop is requested (SB3 stops when a callback's
        ``on_step`` is False), so a signal never lands inside a checkpoint write or a logger flush."""

        def _on_step(self) -> bool:
            return not _stop["requested"]

    done_steps = model.num_timesteps
    remaining = max(cfg.n_timesteps - done_steps, 0)
    t0 = time.time()
    _stop["requested"] = False
    previous = {sig: signal.signal(sig, _request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        model.learn(remaining, callback=CallbackList([StopOnSignal(), *callbacks]), progress_bar=not args.no_progress,
                    reset_num_timesteps=latest is None and source is None and imitation is None,
                    tb_log_name=f"{cfg.algo}_{'residual' if cfg.residual else 'scratch'}")
    except KeyboardInterrupt:  # a second signal: stop at once
        _stop["requested"] = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    interrupted = _stop["requested"]
    if interrupted:
        print("interrupted: saving the current model", file=sys.stderr)
    wall = time.time() - t0 + (imitation["wall_time_s"] if imitation else 0.0)

    # --- save ------------------------------------------------------------------------------------
    model.save(out / "model.zip")
    if cfg.normalize:
        venv.save(str(out / "vecnormalize.pkl"))
    info_file = out / "train_info.json"
    write_json(info_file, {
        "command": "python -m baselines.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
        "config": str(args.config),
        "env_steps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "resumed_from_steps": int(done_steps) - (imitation["env_steps"] if imitation else 0),
        "init_from": str(source[0]) if source else None,
        "imitation": imitation,
        "interrupted": interrupted,
        "torch_threads": args.threads,
        "vec_env": kind,
    })
    print(f"{'interrupted after' if interrupted else 'trained'} {model.num_timesteps} env steps in {wall:.0f} s "
          f"→ {out / 'model.zip'}")
    venv.close()
    eval_venv.close()
    return 130 if interrupted else 0



def _continue_evaluations(evaluation: Any, record: Path) -> None:
    """Start a resumed run's EvalCallback from the run's own record (``evaluations.npz``): SB3's callback
    writes only what it evaluated itself, so a resume would otherwise cut the learning curve to the points
    after it, and replace the best model by the best of those."""
    if not record.is_file():
        return
    with np.load(record) as data:
        evaluation.evaluations_timesteps = [int(t) for t in data["timesteps"]]
        evaluation.evaluations_results = [list(r) for r in data["results"]]
        evaluation.evaluations_length = [list(r) for r in data["ep_lengths"]]
    if evaluation.evaluations_results:
        evaluation.best_mean_reward = float(max(np.mean(r) for r in evaluation.evaluations_results))


_SAME_ON_RESUME_EXCEPT = ("n_timesteps",)
"""Config keys a --resume may change (to train on past the first target)."""


def _check_run_folder(out: Path, cfg: Any, resume: bool, force: bool) -> str | None:
    """Why training into ``out`` must not start (None: it may): a file, another run's non-empty folder
    without --resume or --force, or a --resume with a config other than the saved one."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a run folder"
    holder = _lock_holder(out)
    if holder is not None:
        return f"--out {out}: another run (process {holder}) is writing into it"
    if resume and force:
        return "--resume continues a run and --force replaces it: give one"
    existing = out.is_dir() and any(out.iterdir())
    if existing and not (resume or force):
        return (f"--out {out} already holds a run; --resume continues it (with its own config), --force "
                "replaces it, or pick another --out")
    saved = out / "config.yaml"
    if resume and saved.is_file():
        try:
            old = yaml.safe_load(saved.read_text()) or {}
        except yaml.YAMLError as err:
            return f"--resume: {saved} does not parse ({err})"
        new = yaml.safe_load(yaml.safe_dump({k: v for k, v in cfg.to_dict().items() if k != "scenario_kwargs"},
                                            sort_keys=False))
        differ = sorted(k for k in set(old) | set(new) if k not in _SAME_ON_RESUME_EXCEPT and old.get(k) != new.get(k))
        if differ:
            return (f"--resume: the config differs from the run's own ({saved}) in {differ}; a resume continues "
                    "the same run (only n_timesteps may change)")
    return None


def _lock_holder(out: Path) -> int | None:
    """The id of another live process holding ``out``'s lock, or None."""
    try:
        pid = int((out / ".lock").read_text().strip() or 0)
    except (OSError, ValueError):
        return None
    return pid if pid and pid != os.getpid() and _alive(pid) else None


def _acquire_lock(out: Path) -> Path | str:
    """``out/.lock`` with this process's id, or why not: another live process holds it (a stale lock, of a
    process that is gone, is taken over)."""
    lock = out / ".lock"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            holder = _lock_holder(out)
            if holder is not None:
                return f"--out {out}: another run (process {holder}) is writing into it"
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return lock
    return f"--out {out}: could not take its lock {lock}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

def _evaluate_imitation(model, venv, eval_venv, evaluation, episodes: int, folder: Path) -> None:
    """Evaluate the model as ``evaluation`` (an EvalCallback) would, and enter the result as its first
    point: ``eval/evaluations.npz`` then starts at the end of the imitation stage (and has that point
    even if PPO never runs)."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    sync_envs_normalization(venv, eval_venv)
    returns, lengths = evaluate_policy(model, eval_venv, n_eval_episodes=episodes, deterministic=True,
                                       return_episode_rewards=True)
    evaluation.evaluations_timesteps.append(model.num_timesteps)
    evaluation.evaluations_results.append(returns)
    evaluation.evaluations_length.append(lengths)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "evaluations.npz", timesteps=evaluation.evaluations_timesteps,
             results=evaluation.evaluations_results, ep_lengths=evaluation.evaluations_length)
    print(f"imitation: evaluation return {np.mean(returns):.1f} over {episodes} episode(s)", flush=True)


_stop = {"requested": False}
"""Set by SIGINT / SIGTERM while ``learn`` runs (``StopOnSignal`` in ``main`` reads it)."""


def _request_stop(signum, frame) -> None:
    """SIGINT (Ctrl-C) or SIGTERM (a killed job): ask training to stop and save at the next env step; a
    second signal while it is stopping interrupts at once (and still saves)."""
    if _stop["requested"]:
        raise KeyboardInterrupt
    _stop["requested"] = True
    print(f"{signal.Signals(signum).name}: stopping after this env step (again: at once)", file=sys.stderr,
          flush=True)


def _latest_checkpoint(out: Path) -> tuple[Path, Path, int] | None:
    """(model, vecnormalize, steps) of the newest checkpoint not cut short, or None.

    SB3's CheckpointCallback writes the model zip, the replay buffer (SAC/TD3), then the normaliser; a
    run killed during those writes (SIGKILL: no handler runs) leaves a truncated file and none of the
    later ones. A checkpoint is taken as cut short, and skipped with a note on stderr, when its zip is
    not a whole model zip or its replay buffer or normaliser is there but not a whole pickle. The
    normaliser may be absent (``main`` refuses to resume without it when the config normalizes: a
    missing file alone does not tell a cut-short save from a deleted file); the replay buffer is optional.
    """
    folder = out / "checkpoints"
    ckpts = sorted(folder.glob("rl_model_[0-9]*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]))
    for model in reversed(ckpts):
        steps = int(model.stem.split("_")[-2])
        norm = folder / f"rl_model_vecnormalize_{steps}_steps.pkl"
        replay = folder / f"rl_model_replay_buffer_{steps}_steps.pkl"
        if not _whole_model_zip(model):
            cut: str | None = f"{model.name} is not a whole SB3 model zip"
        else:
            torn = [f.name for f in (replay, norm) if f.is_file() and not _whole_pickle(f)]
            cut = f"{torn[0]} is not a whole pickle" if torn else None
        if cut is None:
            return model, norm, steps
        print(f"note: --resume: skipping the checkpoint at {steps} steps, cut short: {cut}", file=sys.stderr)
    return None


def _whole_model_zip(path: Path) -> bool:
    """True if ``path`` is a readable SB3 model zip: its central directory lists SB3's ``data`` entry and every
    entry passes its CRC check. (``zipfile.is_zipfile`` is not enough: the torch ``.pth`` entries are zips
    themselves, so a model zip cut after one of them still ends in a valid end-of-archive record.)"""
    try:
        with zipfile.ZipFile(path) as z:
            return "data" in z.namelist() and z.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error):
        return False


def _whole_pickle(path: Path) -> bool:
    """True if ``path`` ends with pickle's STOP opcode (every whole pickle does; a file cut at a random byte
    does 1 time in 256, and then fails to load as before)."""
    with path.open("rb") as f:
        f.seek(0, 2)
        if f.tell() == 0:
            return False
        f.seek(-1, 2)
        return f.read(1) == b"."


if __name__ == "__main__":
    raise SystemExit(main())
