"""Convert a policy saved in SB3's pickled format to omni_gym's safe format, once, and check the result.

    python -m baselines.export_policy PATH [PATH ...] --trust

PATH is a run folder or a checkpoint (``RUN/checkpoints/rl_model_<N>_steps.zip``), as ``baselines.evaluate``
takes it. Its ``model.zip`` and ``vecnormalize.pkl`` are unpickled (which runs any code they carry: hence
``--trust``, which is required), and ``policy.npz`` and ``normalizer.npz`` are written beside them
(``rl_model_policy_<N>_steps.npz``, ``rl_model_normalizer_<N>_steps.npz`` for a checkpoint; see
``omni_gym.policy_files``). Then the policy is loaded again from the new files alone, and both are asked for
the actions of the same 512 observations: they must be identical, or the new files are removed.
From then on the folder loads without ``--trust``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from baselines.common import _load_pickled, acting_wrapper_kwargs, load_run, make_env, run_files
from baselines.config import load_train_config
from omni_gym.config import ConfigError
from omni_gym.policy_files import save_normalizer, save_policy


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", help="run folders or checkpoints in SB3's pickled format")
    p.add_argument("--trust", action="store_true", help="required: the pickles are loaded, which runs their code")
    p.add_argument("--overwrite", action="store_true", help="replace safe files that are already there")
    args = p.parse_args(argv)
    if not args.trust:
        print("error: converting unpickles model.zip and vecnormalize.pkl, which runs any code they carry; pass "
              "--trust if the files come from a source you trust", file=sys.stderr)
        return 2
    for path in args.paths:
        try:
            export(path, args.overwrite)
        except ConfigError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    return 0


def export(path: str, overwrite: bool = False) -> None:
    """Write the safe files of the pickled policy at ``path`` and check that they act identically."""
    f = run_files(path)
    if not f.model.is_file():
        raise ConfigError(f"no SB3 model at {f.model}")
    if f.policy.is_file() and not overwrite:
        raise ConfigError(f"{f.policy} is already there (--overwrite replaces it)")
    cfg = load_train_config(f.folder / "config.yaml")
    env = make_env(cfg.env_id, cfg.env_kwargs, "nominal", cfg.residual, acting_wrapper_kwargs(cfg.wrapper_kwargs),
                   monitor=False)
    policy, normalizer, steps = _load_pickled(cfg, f, env.observation_space)
    env.close()
    save_policy(f.policy, policy, cfg.algo, steps, cfg.run_id)
    written = [f.policy]
    if normalizer is not None:
        save_normalizer(f.normalizer, normalizer)
        written.append(f.normalizer)
    safe = load_run(path)
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 1.0, (512, *safe.policy.observation_space.shape)).astype(np.float32)
    if normalizer is not None:
        obs = obs * np.sqrt(normalizer.var + normalizer.epsilon).astype(np.float32) + normalizer.mean.astype(np.float32)
    old = policy.predict(normalizer.normalize(obs) if normalizer is not None else obs, deterministic=True)[0]
    new = safe.predict(obs)
    if not np.array_equal(old, new):
        for w in written:
            w.unlink(missing_ok=True)
        raise ConfigError(f"{path}: the safe files do not act as the pickled model does (max difference "
                          f"{np.abs(old - new).max():.3g}); nothing was written")
    print(f"{path}: wrote {', '.join(str(w) for w in written)} ({steps} env steps); 512 actions identical")


if __name__ == "__main__":
    raise SystemExit(main())
