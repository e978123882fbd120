"""The stale Q's DQN: double DQN training."""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from agent.policies.dqn.encoding import _spec, encoding, make_encoder
from agent.policies.dqn.evaluation import episode_limit, episode_seed, greedy_returns
from agent.policies.dqn.inference import export_weights, forward
from agent.policies.dqn.network import DQNConfig, ReplayBuffer, layer_sizes, mlp

# ---------------------------------------------------------------------------------------------
# Training


@dataclass
class TrainResult:
    """A trained network: its ``state_dict`` (the selected one), and the sidecar fields so far."""

    state_dict: dict[str, torch.Tensor]
    meta: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)


ProgressFn = Callable[[dict[str, Any]], None]

#: Streams of ``SeedSequence([seed, stream, episode])``: training episodes, selection (screening)
#: episodes and the final re-selection's episodes — none of them the evaluation's (``EVAL_SEED``).
TRAIN_STREAM, SELECT_STREAM, RESELECT_STREAM = 1, 2, 3


def train(config: DQNConfig, seed: int = 0, progress: ProgressFn | None = None, report_every: int = 250,
          params: Any = None, init: dict[str, torch.Tensor] | None = None,
          max_wall_s: float | None = None) -> TrainResult:
    """Train Double DQN on ``config.env``; returns the best network by greedy evaluation.

    By default it trains from scratch on the stationary params. Fine-tuning (the paper's "re-train
    the stale DDQN on the changed environment"): ``params`` are the changed params, ``init`` the
    shipped network's weights, and ``max_wall_s`` stops the run after that many seconds (checked
    every step). ``progress``, if given, is called every ``report_every`` steps (and after each
    evaluation) with
    ``{"step", "steps", "steps_per_s", "episodes", "recent_return", "epsilon", "eval", "best_eval"}``.
    """
    from agent.envs import make_world

    cfg = config
    env = cfg.env
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
    params = params if params is not None else _spec(env).default_params()
    enc = make_encoder(env, params)
    layers = layer_sizes(env, cfg.hidden, params)
    online = mlp(layers)
    if init is not None:
        online.load_state_dict(init)
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam(online.parameters(), lr=cfg.lr, fused=True)  # fused: ~30 % less overhead
    loss_fn = nn.functional.smooth_l1_loss if cfg.loss == "huber" else nn.functional.mse_loss
    buf = ReplayBuffer(cfg.buffer_size, layers[0])
    acting = export_weights(online.state_dict())  # numpy copy of the online net, refreshed after updates
    n_actions = layers[-1]
    limit = episode_limit(env, params)

    world = make_world(env, params)
    episode = 0
    world.reset(episode_seed(seed, TRAIN_STREAM, episode))
    obs = enc(world.model_state())
    ep_return, recent = 0.0, deque(maxlen=20)
    best: dict[str, Any] | None = None
    best_sd = copy.deepcopy(online.state_dict())
    top: list[tuple[float, int, dict[str, torch.Tensor]]] = []  # (screen mean, step, weights), best first
    history: list[dict[str, Any]] = []
    decay_steps = max(1, int(cfg.eps_fraction * cfg.steps))
    t0 = time.perf_counter()
    step = 0

    def report(eval_now: dict | None = None) -> None:
        if progress is not None:
            el = time.perf_counter() - t0
            progress(
                {
                    "step": step,
                    "steps": cfg.steps,
                    "steps_per_s": step / el if el > 0 else 0.0,
                    "episodes": episode,
                    "recent_return": float(np.mean(recent)) if recent else None,
                    "epsilon": eps,
                    "eval": eval_now,
                    "best_eval": None if best is None else best["mean"],
                }
            )

    while step < cfg.steps:
        eps = cfg.eps_end + (cfg.eps_start - cfg.eps_end) * max(0.0, 1.0 - step / decay_steps)
        if rng.random() < eps:
            action = int(rng.integers(n_actions))
        else:
            action = int(np.argmax(forward(acting, obs)))
        _, reward, term, trunc = world.step(action)
        step += 1
        next_obs = enc(world.model_state())
        buf.add(obs, action, reward, next_obs, term)  # truncation is not termination
        ep_return += reward
        obs = next_obs
        if term or trunc or world.t >= limit:
            recent.append(ep_return)
            ep_return = 0.0
            episode += 1
            world.reset(episode_seed(seed, TRAIN_STREAM, episode))
            obs = enc(world.model_state())

        if step >= cfg.learning_starts and step % cfg.train_every == 0:
            if cfg.lr_final is not None:
                frac = (step - cfg.learning_starts) / max(1, cfg.steps - cfg.learning_starts)
                for g in opt.param_groups:
                    g["lr"] = cfg.lr + (cfg.lr_final - cfg.lr) * frac
            for _ in range(cfg.gradient_steps):
                o, a, r, o2, d = buf.sample(rng, cfg.batch_size)
                with torch.no_grad():
                    a_star = online(o2).argmax(dim=1, keepdim=True)  # online net picks ...
                    q_next = target(o2).gather(1, a_star).squeeze(1)  # ... target net evaluates
                    y = r + cfg.gamma * (1.0 - d) * q_next
                q = online(o).gather(1, a.unsqueeze(1)).squeeze(1)
                loss = loss_fn(q, y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(online.parameters(), cfg.max_grad_norm)
                opt.step()
            acting = export_weights(online.state_dict())
        if step >= cfg.learning_starts and step % cfg.target_every == 0:
            with torch.no_grad():
                if cfg.tau >= 1.0:
                    target.load_state_dict(online.state_dict())
                else:
                    for pt, po in zip(target.parameters(), online.parameters(), strict=True):
                        pt.lerp_(po, cfg.tau)

        if step % cfg.eval_every == 0 or step == cfg.steps:
            w = export_weights(online.state_dict())
            rets = greedy_returns(
                env, lambda s, w=w: forward(w, enc(s)), cfg.eval_episodes, episode_seed(seed, SELECT_STREAM), params
            )
            last_eval = {
                "step": step,
                "mean": float(rets.mean()),
                "min": float(rets.min()),
                "wall_s": time.perf_counter() - t0,
            }
            history.append(last_eval)
            if best is None or last_eval["mean"] >= best["mean"]:
                best = last_eval
                best_sd = copy.deepcopy(online.state_dict())
            if cfg.reselect_top and (len(top) < cfg.reselect_top or last_eval["mean"] >= top[-1][0]):
                top.append((last_eval["mean"], step, copy.deepcopy(online.state_dict())))
                top.sort(key=lambda x: (-x[0], -x[1]))  # ties: the later network first
                del top[cfg.reselect_top:]
            report(last_eval)
            if cfg.target_return is not None and best["mean"] >= cfg.target_return:
                break
        elif step % report_every == 0:
            report()
        if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
            break

    reselect = None
    if top:
        # The screening's best is biased upwards (the maximum of noisy means): re-evaluate the best
        # few on many fresh episodes and keep the best of those.
        reselect = []
        for screen, at, sd in top:
            w = export_weights(sd)
            rets = greedy_returns(env, lambda s, w=w: forward(w, enc(s)), cfg.reselect_episodes,
                                  episode_seed(seed, RESELECT_STREAM), params)
            reselect.append({"step": at, "screen_mean": screen, "mean": float(rets.mean()),
                             "stderr": float(rets.std(ddof=1) / math.sqrt(len(rets))) if len(rets) > 1 else 0.0})
        pick = max(range(len(top)), key=lambda i: (reselect[i]["mean"], top[i][1]))
        best = next(h for h in history if h["step"] == top[pick][1])
        best_sd = top[pick][2]
    wall = time.perf_counter() - t0
    meta = {
        "kind": "dqn",
        "algorithm": "double-dqn",
        "env": env,
        "params": params.to_dict(),
        "gamma": cfg.gamma,
        "layers": layers,
        "activation": "relu",
        "encoding": encoding(env),
        "steps": step,
        "selected_step": best["step"] if best else step,
        "seed": int(seed),
        "train_wall_s": wall,
        "config": asdict(cfg),
        "selection": {"episodes": cfg.eval_episodes, "best": best, "history": history,
                      **({"reselect": {"episodes": cfg.reselect_episodes, "candidates": reselect}}
                         if reselect else {})},
        "torch_threads": torch.get_num_threads(),
    }
    return TrainResult(best_sd, meta, history)
