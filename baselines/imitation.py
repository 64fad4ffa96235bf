"""The ``imitation`` stage of ``baselines.train``: DAgger for a PPO residual, before PPO learns.

PPO explores with a small Gaussian around its mean, so it finds the corrections that pay off within a
few steps, not one that costs now and pays later. The whole-body task's largest one is of the second
kind: setting off towards the next stage before the reference jumps (``WholeBodyComputedTorque``'s
``anticipate``). This stage starts PPO from a residual fitted to such an expert instead of from zero:

1. round 0 acts with the expert (its residual ``info["expert_residual"]``, from the residual wrapper's
   ``expert``) for ``steps`` env steps; rounds 1 … ``iterations``−1 act with the fit so far
   (DAgger: the labels are the expert's residual in the states the learner itself visits);
2. after each round, PPO's mean action is regressed on every label so far (mean squared error,
   Adam, ``epochs`` passes of ``batch_size`` samples), on the observations as the learner sees them
   (normalised with the normaliser's statistics at fitting time);
3. with ``value_warmup``, the value function is fitted to the discounted returns of the last round, so
   PPO's first advantages come from a critic of roughly this policy instead of a random one.

Every env step counts: the model's step count moves on by all of them. Reads top to bottom;
:func:`run_imitation` is the whole stage.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

__all__ = ["discounted_returns", "run_imitation"]


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns G_t = r_t + γ (1 − done_t) G_{t+1} of rollouts (T, N), and which of them to trust.

    The rollout is cut at T, where G is unknown and taken as 0: the last steps of an episode still
    running then are marked untrusted (those within 5/(1 − γ) steps of T, where γ^k > e⁻⁵ of the cut
    return is missing).
    """
    T, n = rewards.shape
    G = np.zeros((T, n))
    running = np.zeros(n)
    for t in range(T - 1, -1, -1):
        running = rewards[t] + gamma * (1.0 - dones[t]) * running
        G[t] = running
    trusted = np.ones((T, n), dtype=bool)
    horizon = min(T, int(math.ceil(5.0 / max(1.0 - gamma, 1e-6))))
    for i in range(n):
        ends = np.flatnonzero(dones[:, i])
        last_end = ends[-1] if ends.size else -1
        trusted[max(last_end + 1, T - horizon):, i] = False
    return G, trusted


def _current_labels(venv, infos: list[dict[str, Any]] | None, dones: np.ndarray | None) -> np.ndarray:
    """``expert_residual`` for the observations just returned: a restarted sub-env's comes from the
    reset info (the step's info holds the finished episode's last one)."""
    resets = venv.unwrapped.reset_infos
    rows = []
    for i in range(venv.num_envs):
        info = resets[i] if infos is None or dones[i] else infos[i]
        if "expert_residual" not in info:
            raise RuntimeError("imitation: the env reports no info['expert_residual']; the residual wrapper "
                               "needs an expert (wrapper_kwargs.expert)")
        rows.append(np.asarray(info["expert_residual"], dtype=np.float64))
    return np.stack(rows)


def _fit(params: list[torch.nn.Parameter], predict, x: np.ndarray, y: np.ndarray, epochs: int, batch_size: int,
         lr: float, generator: torch.Generator) -> float:
    """Minimise mean((predict(x) − y)²) over ``params``; returns the last epoch's mean loss."""
    xt, yt = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    opt = torch.optim.Adam(params, lr=lr)
    loss_sum = 0.0
    for _ in range(epochs):
        order = torch.randperm(len(xt), generator=generator)
        loss_sum = 0.0
        for start in range(0, len(xt), batch_size):
            idx = order[start:start + batch_size]
            loss = torch.nn.functional.mse_loss(predict(xt[idx]), yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(idx)
    return loss_sum / len(xt)


def run_imitation(model, venv, settings: dict[str, Any], gamma: float, seed: int, log=None) -> dict[str, Any]:
    """The imitation stage on a fresh PPO ``model``, acting in ``venv`` (SB3 VecEnv, VecNormalize outermost
    or none), whose residual wrapper has the expert (``baselines.train`` builds these envs for the stage
    alone, so PPO's envs never call the expert). Returns a summary (env steps, the losses, the error of
    each round's fit)."""
    from stable_baselines3.common.vec_env import VecNormalize

    if log is None:
        def log(line: str) -> None:
            print(line, flush=True)  # a long stage: show each round as it ends
    policy = model.policy
    norm = venv if isinstance(venv, VecNormalize) else None
    n = venv.num_envs
    per_round = int(math.ceil(settings["steps"] / n))
    generator = torch.Generator().manual_seed(seed)
    actor = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    critic = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())

    def mean_action(x: torch.Tensor) -> torch.Tensor:
        return policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x)))

    def value(x: torch.Tensor) -> torch.Tensor:
        return policy.value_net(policy.mlp_extractor.forward_critic(policy.extract_features(x))).squeeze(-1)

    def seen(raw: np.ndarray) -> np.ndarray:
        return norm.normalize_obs(raw) if norm is not None else raw

    xs, ys, summary = [], [], {"rounds": []}
    steps = 0
    for k in range(settings["iterations"]):
        obs = venv.reset()
        labels = _current_labels(venv, None, None)
        raw_obs = norm.get_original_obs() if norm is not None else obs
        round_x, round_y = np.empty((per_round, n, raw_obs.shape[1])), np.empty((per_round, n, labels.shape[1]))
        rewards, dones_all = np.empty((per_round, n)), np.empty((per_round, n))
        running, finished = np.zeros(n), []  # returns of the episodes that end in this round
        for t in range(per_round):
            round_x[t], round_y[t] = raw_obs, labels
            if k == 0:
                action = labels
            else:
                with torch.no_grad():
                    action = mean_action(torch.as_tensor(obs, dtype=torch.float32)).numpy()
            obs, reward, dones, infos = venv.step(np.clip(action, -1.0, 1.0).astype(np.float32))
            raw_obs = norm.get_original_obs() if norm is not None else obs
            labels = _current_labels(venv, infos, dones)
            rewards[t], dones_all[t] = (norm.get_original_reward() if norm is not None else reward), dones
            running += rewards[t]
            finished.extend(running[dones].tolist())
            running[dones] = 0.0
        steps += per_round * n
        xs.append(round_x.reshape(-1, round_x.shape[-1]))
        ys.append(round_y.reshape(-1, round_y.shape[-1]))
        with torch.no_grad():  # how far the fit that acted this round is from the expert on its own states
            gap = 0.0 if k == 0 else float(np.mean(
                (mean_action(torch.as_tensor(seen(xs[-1]), dtype=torch.float32)).clamp(-1, 1).numpy() - ys[-1]) ** 2))
        x_all, y_all = seen(np.concatenate(xs)), np.concatenate(ys)
        loss = _fit(actor, mean_action, x_all, y_all, settings["epochs"], settings["batch_size"],
                    settings["learning_rate"], generator)
        summary["rounds"].append({"acted_by": "expert" if k == 0 else f"fit {k}", "env_steps": per_round * n,
                                  "mean_reward": float(rewards.mean()),
                                  "episodes": len(finished),
                                  "episode_return_mean": float(np.mean(finished)) if finished else None,
                                  "acting_fit_mse": gap, "fit_mse": loss, "samples": len(x_all)})
        log(f"imitation round {k + 1}/{settings['iterations']} ({'expert' if k == 0 else 'fit'} acting): "
            f"{len(x_all)} labels, fit MSE {loss:.4g}" + (f", acting fit's MSE on its states {gap:.4g}" if k else ""))
    if settings["value_warmup"]:
        G, trusted = discounted_returns(rewards, dones_all, gamma)
        x_v, y_v = seen(round_x[trusted]), G[trusted]
        with torch.no_grad():  # start the value head at the mean return: its output starts near 0
            policy.value_net.bias.fill_(float(np.mean(y_v)))
        loss = _fit(critic, value, x_v, y_v, settings["epochs"], settings["batch_size"], settings["learning_rate"],
                    generator)
        summary["value_fit_mse"] = loss
        summary["value_target_std"] = float(np.std(y_v))
        log(f"imitation: value warm-up on {len(y_v)} returns, MSE {loss:.4g} (returns' std {np.std(y_v):.4g})")
    model.num_timesteps += steps
    summary["env_steps"] = steps
    return summary
