"""Train a residual policy on top of the computed-torque baseline (or one from scratch) with SB3.

    python -m baselines.train --config configs/base_residual_sac.yaml [--out DIR] [--resume]

Reads top to bottom: arguments, config, the run's id, seeding, the env stack, the algorithm with its
residual initialisation, then (the model built) the run's files, callbacks, learning, saving. The
output folder holds ``policy.npz`` and ``normalizer.npz`` (the policy in the safe format of
:mod:`omni_gym.policy_files`, what evaluation loads), ``model.zip`` and ``vecnormalize.pkl`` (SB3's own,
pickled), ``config.yaml`` (the resolved config, with the run's ``run_id``), ``train_info.json`` (command,
run id, wall time, env steps; written last), ``checkpoints/`` (each with a manifest), ``eval/`` (periodic
evaluation on a separate env) and ``tb/`` (TensorBoard). Every file is written whole (a temporary name,
then a rename), and nothing in the folder changes before the model is built or loaded.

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
import errno
import json
import math
import os
import shlex
import shutil
import signal
import sys
import time
import uuid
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
from baselines.config import load_train_config
from baselines.imitation import run_imitation
from omni_gym.config import ConfigError, load_scenario
from omni_gym.policy_files import (
    Normalizer,
    atomic_write,
    file_digest,
    load_normalizer,
    load_policy_arrays,
    load_weights,
    save_normalizer,
    save_policy,
    write_text_atomic,
)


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
                   "deleted once the new model is built); without it, training into a folder that holds a run "
                   "is refused")
    p.add_argument("--trust", action="store_true", help="allow init_from to load a policy that exists only in "
                   "SB3's pickled format (model.zip, vecnormalize.pkl): unpickling runs any code the files "
                   "carry, so only for files from a source you trust")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads (≥ 1)")
    p.add_argument("--physics-threads", type=_positive_int, default=None,
                   help="physics threads of the native batched env (default: one per CPU, at most n_envs)")
    p.add_argument("--vec-env", choices=["auto", "dummy", "subproc", "native"], default=None,
                   help="override the config's vec_env: SB3's DummyVecEnv or SubprocVecEnv of single envs, or "
                        "omni_gym's batched env on mujoco.batch (native); auto = subproc for n_envs > 1, else dummy")
    return p.parse_args(argv)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {v}")
    return v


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


class InitSource:
    """The trained policy an ``init_from`` path names: its weights, normaliser and step count, read from
    the safe format (``policy.npz``, ``normalizer.npz``) or, with ``--trust``, from SB3's pickled files.
    Raises ConfigError naming the problem."""

    def __init__(self, path: Path, cfg: Any, trust: bool) -> None:
        f = run_files(path)
        self.path = f.policy if f.policy.is_file() else f.model
        self.normalizer: Normalizer | None = None
        if f.policy.is_file():
            header, self.arrays = load_policy_arrays(f.policy)
            if header.get("algo") != cfg.algo:
                raise ConfigError(f"{f.policy}: a {str(header.get('algo')).upper()} policy, not {cfg.algo.upper()}")
            self.num_timesteps = int(header.get("num_timesteps", 0))
            if cfg.normalize:
                if not f.normalizer.is_file():
                    raise ConfigError(f"{f.policy} has no normaliser {f.normalizer.name} beside it (the config "
                                      "says normalize: true)")
                self.normalizer = load_normalizer(f.normalizer)
            return
        if not f.model.is_file():
            raise ConfigError(f"no trained model at {f.policy if Path(path).is_dir() else f.model}")
        if not trust:
            raise ConfigError(f"{f.model} is in SB3's pickled format only: loading it runs any code it carries. "
                              "Pass --trust if it comes from a source you trust, or convert it first with "
                              f"`python -m baselines.export_policy {path} --trust`")
        import pickle

        from stable_baselines3 import PPO, SAC, TD3

        algo_cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg.algo]
        try:
            src = algo_cls.load(f.model, device="cpu")
        except Exception as err:  # SB3 raises many types for a bad archive
            raise ConfigError(f"{f.model}: cannot load as a {cfg.algo.upper()} model: {err}") from None
        self.arrays = {k: v.numpy() for k, v in src.policy.state_dict().items()}
        self.num_timesteps = int(src.num_timesteps)
        if cfg.normalize:
            if not f.vecnormalize.is_file():
                raise ConfigError(f"{f.model} has no normaliser {f.vecnormalize.name} beside it (the config says "
                                  "normalize: true)")
            try:
                with open(f.vecnormalize, "rb") as fh:
                    self.normalizer = Normalizer.of(pickle.load(fh))
            except Exception as err:  # noqa: BLE001 (a bad pickle raises anything)
                raise ConfigError(f"{f.vecnormalize}: cannot read the observation normaliser: {err}") from None

    def apply(self, model: Any, venv: Any, cfg: Any) -> None:
        """Copy the source into the fresh ``model`` (its policy weights and step count) and its statistics
        into the training envs' normaliser. The optimiser state is not taken (the new run's hyperparameters
        apply). PPO's exploration std restarts at ``initial_std``: a trained PPO policy's std has usually
        shrunk, and PPO's clipped update moves the mean by a fraction of the std per update."""
        load_weights(model.policy, self.arrays, self.path, "this config's policy")
        model.num_timesteps = self.num_timesteps
        if cfg.algo == "ppo":
            with torch.no_grad():
                model.policy.log_std.fill_(math.log(cfg.initial_std))
        if self.normalizer is not None:
            if self.normalizer.mean.shape != venv.observation_space.shape:
                raise ConfigError(f"{self.path}: its observation statistics are for {self.normalizer.mean.shape} "
                                  f"observations, this config's are {venv.observation_space.shape}")
            self.normalizer.apply_to(venv)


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
    out.mkdir(parents=True, exist_ok=True)
    lock = _acquire_lock(out)
    if isinstance(lock, str):
        print(f"error: {lock}", file=sys.stderr)
        return 2
    try:
        return _train(args, cfg, out, argv)
    except OSError as err:
        if err.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        latest = _latest_checkpoint(out, cfg.run_id, quiet=True) if cfg.run_id else None
        print(f"error: the disk is full ({err.strerror}{': ' + str(err.filename) if err.filename else ''}); "
              "nothing was left half-written in " + str(out) + ". "
              + (f"The newest complete checkpoint is {latest[0].name}: free some space and run again with --resume"
                 if latest else "No complete checkpoint was saved yet: free some space and start again with --force"),
              file=sys.stderr)
        return 1
    finally:
        lock.unlink(missing_ok=True)


def _train(args: argparse.Namespace, cfg: Any, out: Path, argv: list[str] | None) -> int:
    """The training of :func:`main` into the run folder ``out`` (locked, checked)."""
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    if cfg.seed * cfg.n_envs + cfg.n_timesteps // 1000 + cfg.n_envs >= TRAIN_SEED_LIMIT:
        print(f"error: seed {cfg.seed} reaches into the evaluation seeds (≥ {TRAIN_SEED_LIMIT})", file=sys.stderr)
        return 2
    # --- which run this is: a new one (a new id), or the folder's own, resumed --------------------
    latest = None
    if args.resume:
        saved = load_train_config(out / "config.yaml")
        if saved.run_id is None:
            print(f"error: --resume: {out / 'config.yaml'} has no run_id (a run of an older omni_gym): its "
                  "checkpoints cannot be told from another run's. Start a new run from it instead, with "
                  "init_from: <its checkpoint .zip> in the config", file=sys.stderr)
            return 2
        cfg.run_id = saved.run_id
        latest = _latest_checkpoint(out, cfg.run_id)
        if latest is None:
            print(f"error: --resume: no complete checkpoint of run {cfg.run_id} in {out / 'checkpoints'}",
                  file=sys.stderr)
            return 2
    else:
        cfg.run_id = uuid.uuid4().hex
    source = None
    if cfg.init_from is not None and latest is None:
        try:
            source = InitSource(Path(cfg.init_from), cfg, args.trust)
        except ConfigError as err:
            print(f"error: {args.config}: init_from: {err}", file=sys.stderr)
            return 2

    # --- seeding and environments -----------------------------------------------------------
    torch.manual_seed(cfg.seed)  # SB3 seeds numpy, random and the envs from `seed`

    kind = cfg.vec_env if cfg.vec_env != "auto" else ("subproc" if cfg.n_envs > 1 else "dummy")

    def training_envs(wrapper_kwargs: dict):
        """The n_envs training envs of ``kind`` with these residual-wrapper kwargs (not normalised)."""
        if kind == "native":
            return make_native_vec_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, cfg.residual, wrapper_kwargs,
                                       cfg.n_envs, nthread=args.physics_threads)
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
    env_seed = cfg.seed * cfg.n_envs + (latest[1] // 1000 if latest else 0)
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
        if latest:
            try:
                venv = VecNormalize.load(str(latest[2]["vecnormalize"]), venv)
            except (ValueError, AssertionError) as err:  # another observation space
                print(f"error: --resume: {latest[2]['vecnormalize']}: its observation statistics do not fit this "
                      f"config's observations ({err})", file=sys.stderr)
                return 2
        else:
            venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
        eval_venv = VecNormalize(eval_venv, norm_obs=True, norm_reward=False, clip_obs=10.0, training=False)

    # --- algorithm ----------------------------------------------------------------------------
    algo_cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg.algo]
    hp = dict(cfg.hyperparams)
    policy_kwargs = cfg.sb3_policy_kwargs()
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
        if "replay_buffer" in latest[2]:
            model.load_replay_buffer(latest[2]["replay_buffer"])
    else:
        model = algo_cls(cfg.policy, venv, seed=env_seed, verbose=0, device="cpu",
                         tensorboard_log=str(out / "tb"), policy_kwargs=policy_kwargs, **hp)
        if source:
            print(f"starting from {source.path}")
            try:
                source.apply(model, venv, cfg)
            except ConfigError as err:
                print(f"error: {args.config}: init_from: {err}", file=sys.stderr)
                return 2
        elif cfg.residual:
            zero_init_actor(model, cfg.algo, cfg.initial_std)

    # --- the model is built or loaded: now the folder is this run's -------------------------------
    if args.force and not args.resume:  # asked for: the old run is replaced
        for entry in out.iterdir():
            if entry.name != ".lock":
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    write_text_atomic(out / "resolved_scenario.yaml",  # for the record
                      yaml.safe_dump(load_scenario(cfg.scenario, cfg.env_id), sort_keys=False))

    def checkpoint() -> None:
        save_checkpoint(model, out / "checkpoints", cfg.run_id, cfg.algo, replay=cfg.algo != "ppo",
                        normalize=cfg.normalize)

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
        checkpoint()
        print(f"imitation: {model.num_timesteps} env steps in {imitation['wall_time_s']:.0f} s → checkpoint "
              f"rl_model_{model.num_timesteps}_steps.zip", flush=True)

    if cfg.fixed_std:
        with torch.no_grad():  # also after --resume: a loaded policy learns its std again otherwise
            model.policy.log_std.fill_(math.log(cfg.initial_std))
        model.policy.log_std.requires_grad_(False)

    # --- callbacks ------------------------------------------------------------------------------
    class Checkpoints(BaseCallback):
        """A checkpoint every ``checkpoint_freq`` env steps (:func:`save_checkpoint`: whole, with a manifest)."""

        def _on_step(self) -> bool:
            if self.n_calls % max(cfg.checkpoint_freq // cfg.n_envs, 1) == 0:
                checkpoint()
            return True

    callbacks = []
    if cfg.checkpoint_freq > 0:  # 0: no periodic checkpoints (the final model is saved all the same)
        callbacks.append(Checkpoints())
    if cfg.eval_freq > 0:
        evaluation = _whole_file_eval_callback(eval_venv, cfg, out / "eval")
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

    # --- save: every file whole (atomic), train_info.json last ----------------------------------
    atomic_write(out / "model.zip", model.save)
    save_policy(out / "policy.npz", model.policy, cfg.algo, model.num_timesteps, cfg.run_id)
    if cfg.normalize:
        atomic_write(out / "vecnormalize.pkl", lambda p: venv.save(str(p)))
        save_normalizer(out / "normalizer.npz", Normalizer.of(venv))
    write_json(out / "train_info.json", {
        "command": "python -m baselines.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
        "config": str(args.config),
        "run_id": cfg.run_id,
        "env_steps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "resumed_from_steps": int(done_steps) - (imitation["env_steps"] if imitation else 0),
        "init_from": str(source.path) if source else None,
        "imitation": imitation,
        "interrupted": interrupted,
        "torch_threads": args.threads,
        "vec_env": kind,
    })
    print(f"{'interrupted after' if interrupted else 'trained'} {model.num_timesteps} env steps in {wall:.0f} s "
          f"→ {out / 'policy.npz'}")
    venv.close()
    eval_venv.close()
    return 130 if interrupted else 0


def save_checkpoint(model: Any, folder: Path, run_id: str, algo: str, replay: bool, normalize: bool) -> None:
    """A checkpoint at the model's step count N: SB3's files (``rl_model_N_steps.zip``, the replay buffer,
    the normaliser pickle, as SB3's CheckpointCallback names them: what ``--resume`` loads), the safe
    format (``rl_model_policy_N_steps.npz``, ``rl_model_normalizer_N_steps.npz``: what evaluation loads),
    each written whole, then the manifest ``rl_model_N_steps.json``: the run id and each file's size and
    SHA-256. The manifest comes last, so a checkpoint without one was cut short; ``--resume`` takes only
    checkpoints whose manifest names its run and whose files match it."""
    steps = int(model.num_timesteps)
    files: dict[str, Path] = {"model": folder / f"rl_model_{steps}_steps.zip"}
    atomic_write(files["model"], model.save)
    if replay:
        files["replay_buffer"] = folder / f"rl_model_replay_buffer_{steps}_steps.pkl"
        atomic_write(files["replay_buffer"], model.save_replay_buffer)
    files["policy"] = folder / f"rl_model_policy_{steps}_steps.npz"
    save_policy(files["policy"], model.policy, algo, steps, run_id)
    if normalize:
        vn = model.get_vec_normalize_env()
        files["vecnormalize"] = folder / f"rl_model_vecnormalize_{steps}_steps.pkl"
        atomic_write(files["vecnormalize"], lambda p: vn.save(str(p)))
        files["normalizer"] = folder / f"rl_model_normalizer_{steps}_steps.npz"
        save_normalizer(files["normalizer"], Normalizer.of(vn))
    manifest = {"run_id": run_id, "steps": steps,
                "files": {kind: {"name": p.name, **file_digest(p)} for kind, p in files.items()}}
    write_text_atomic(folder / f"rl_model_{steps}_steps.json", json.dumps(manifest, indent=1))


def _whole_file_eval_callback(eval_venv: Any, cfg: Any, folder: Path) -> Any:
    """SB3's EvalCallback, whose ``evaluations.npz`` and ``best_model.zip`` are written whole: SB3 writes
    them in place, so a kill during a write would cut the run's learning curve or its best model."""
    from stable_baselines3.common.callbacks import EvalCallback

    class WholeFileEvalCallback(EvalCallback):
        def _init_callback(self) -> None:
            super()._init_callback()
            self.log_path = str(folder / ".evaluations.tmp")  # np.savez appends .npz
            self.best_model_save_path = str(folder / ".best_model.tmp")
            os.makedirs(self.best_model_save_path, exist_ok=True)

        def _on_step(self) -> bool:
            go_on = super()._on_step()
            for tmp, final in ((folder / ".evaluations.tmp.npz", folder / "evaluations.npz"),
                               (folder / ".best_model.tmp" / "best_model.zip", folder / "best_model.zip")):
                if tmp.is_file():
                    with open(tmp, "rb+") as f:
                        os.fsync(f.fileno())
                    os.replace(tmp, final)
            return go_on

    return WholeFileEvalCallback(eval_venv, n_eval_episodes=cfg.eval_episodes,
                                 eval_freq=max(cfg.eval_freq // cfg.n_envs, 1), log_path=str(folder),
                                 best_model_save_path=str(folder), deterministic=True, verbose=0)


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


_SAME_ON_RESUME_EXCEPT = ("n_timesteps", "run_id")
"""Config keys a --resume may change (to train on past the first target), or that the recipe leaves out
(the run id is the folder's)."""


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
        new = yaml.safe_load(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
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
    atomic_write(folder / "evaluations.npz", lambda p: np.savez(p, timesteps=evaluation.evaluations_timesteps,
                                                                results=evaluation.evaluations_results,
                                                                ep_lengths=evaluation.evaluations_length))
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


def _latest_checkpoint(out: Path, run_id: str, quiet: bool = False) -> tuple[Path, int, dict[str, Path]] | None:
    """(model zip, steps, files by kind) of the newest checkpoint of run ``run_id`` that is whole, or None.

    A checkpoint counts only if its manifest (:func:`save_checkpoint`, written last) is there, names this run,
    and every file it lists has the recorded size and SHA-256. Others are skipped with a note on stderr
    (``quiet``: without): one cut short by a kill (no manifest), one of another run (copied in, or left
    by a run that wrote into the folder before), one whose files changed since.
    """
    folder = out / "checkpoints"
    ckpts = sorted(folder.glob("rl_model_[0-9]*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]))
    for model in reversed(ckpts):
        steps = int(model.stem.split("_")[-2])
        problem, files = _check_manifest(folder / f"rl_model_{steps}_steps.json", run_id)
        if problem is None:
            return model, steps, files
        if not quiet:
            print(f"note: --resume: skipping the checkpoint at {steps} steps, {problem}", file=sys.stderr)
    return None


def _check_manifest(manifest: Path, run_id: str) -> tuple[str | None, dict[str, Path]]:
    """(why the checkpoint of ``manifest`` is not a whole checkpoint of ``run_id`` (None: it is), its files)."""
    if not manifest.is_file():
        return "cut short: it has no manifest (the last file a checkpoint writes)", {}
    try:
        data = json.loads(manifest.read_text())
        listed = {kind: (manifest.parent / entry["name"], entry) for kind, entry in data["files"].items()}
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        return f"its manifest {manifest.name} does not parse ({err})", {}
    if data.get("run_id") != run_id:
        return f"it belongs to run {data.get('run_id')}, not to this run ({run_id})", {}
    for path, entry in listed.values():
        if not path.is_file():
            return f"cut short: {path.name} is missing", {}
        if path.stat().st_size != entry.get("bytes") or file_digest(path)["sha256"] != entry.get("sha256"):
            return f"{path.name} has changed since the checkpoint was written", {}
    return None, {kind: path for kind, (path, _) in listed.items()}


if __name__ == "__main__":
    raise SystemExit(main())
