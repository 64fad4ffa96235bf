"""Learning curves of training runs, side by side, from their periodic evaluations and TensorBoard logs.

    python -m baselines.plot_learning_curves --runs residual:runs/base_residual_sac scratch:runs/base_scratch_sac \\
        --baseline-config configs/base_residual_sac.yaml --out docs/figures/learning_base.png

Each run folder is one written by ``baselines.train``. Plotted per run: the training episodes' return
(``rollout/ep_rew_mean``, with exploration), the deterministic evaluation return (``eval/``) and, for
a run with an imitation stage, the mean return of each round's episodes (``train_info.json``).
With ``--baseline-config`` the baseline's mean return on the same env and scenario (8 training-range
seeds) is drawn as a line, so both curves read against it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True, help="NAME:RUN_FOLDER pairs")
    p.add_argument("--baseline-config", default=None, help="training config whose env to measure the baseline in")
    p.add_argument("--baseline-episodes", type=int, default=8)
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--symlog", action="store_true", help="symmetric log y axis (returns over decades)")
    return p.parse_args(argv)


def training_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    steps, values = [], []
    for events in sorted((run / "tb").glob("*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        if "rollout/ep_rew_mean" in acc.Tags()["scalars"]:
            for e in acc.Scalars("rollout/ep_rew_mean"):
                steps.append(e.step)
                values.append(e.value)
    return np.asarray(steps), np.asarray(values)


def imitation_rounds(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """The imitation stage's rounds (``train_info.json``): env steps at each round's end and the mean
    return of the episodes that ended in it (empty without an imitation stage)."""
    import json

    info_file = run / "train_info.json"
    info = json.loads(info_file.read_text()) if info_file.is_file() else {}
    rounds = (info.get("imitation") or {}).get("rounds", [])
    steps = np.cumsum([r["env_steps"] for r in rounds]) if rounds else np.zeros(0)
    keep = [i for i, r in enumerate(rounds) if r.get("episode_return_mean") is not None]
    return steps[keep], np.asarray([rounds[i]["episode_return_mean"] for i in keep])


def baseline_return(config: str, episodes: int) -> float:
    from baselines.common import make_env
    from baselines.config import load_train_config

    cfg = load_train_config(config)
    env = make_env(cfg.env_id, cfg.env_kwargs, cfg.scenario, True, {"alpha": 0.0, "append_baseline_action": False},
                   monitor=False)
    returns = []
    for seed in range(episodes):
        env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, r, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
            total += r
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for spec in args.runs:
        name, folder = spec.split(":", 1)
        run = Path(folder)
        steps, values = training_curve(run)
        line = ax.plot(steps, values, alpha=0.5, label=f"{name}: training episodes")[0]
        rounds = imitation_rounds(run)
        if rounds[0].size:
            ax.plot(*rounds, "s--", color=line.get_color(), alpha=0.7, label=f"{name}: imitation rounds")
        ev = run / "eval" / "evaluations.npz"
        if ev.is_file():
            data = np.load(ev)
            ax.plot(data["timesteps"], data["results"].mean(axis=1), "o-", color=line.get_color(),
                    label=f"{name}: evaluation")
    if args.baseline_config:
        ax.axhline(baseline_return(args.baseline_config, args.baseline_episodes), color="k", ls="--",
                   label="baseline alone")
    if args.symlog:
        ax.set_yscale("symlog")
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
