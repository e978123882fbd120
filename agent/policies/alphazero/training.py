"""AlphaZero baseline: self-play training on the stationary model."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from agent.models.base import GAMMA, ParamError
from agent.policies.alphazero.network import (
    NumpyEvaluator,
    PolicyValueNet,
    _registered,
    alphazero_spec,
    default_spec,
    encode,
)
from agent.policies.alphazero.search import AlphaZeroConfig, AlphaZeroSearch, decide_action
from agent.search.types import Budget
from agent.seeding import seed_words


@dataclass(frozen=True)
class TrainConfig:
    """Self-play settings (per environment: :func:`default_train_config`)."""

    iterations: int = 20  # rounds of (self-play episodes, then gradient steps)
    episodes_per_iter: int = 4
    simulations: int = 50  # PUCT iterations per self-play decision
    max_episode_steps: int | None = None  # cap on self-play episode length (None: the model's limit)
    temperature_moves: int = 10  # sample ∝ visits for the first moves, then the most-visited action
    noise_frac: float = 0.25
    dirichlet_alpha: float = 0.3
    c_puct: float = 1.25
    normalize: str = "minmax"
    hidden: tuple[int, ...] | None = None
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch_size: int = 128
    grad_steps_per_iter: int = 100
    buffer_size: int = 20_000
    value_weight: float = 1.0
    exploring_starts: float = 0.0  # fraction of self-play episodes started from :func:`exploring_start`
    td_steps: int | None = None  # value target: None = Monte Carlo return; n = n-step return + search value


def default_train_config(env: str, iterations: int | None = None) -> TrainConfig:
    """The self-play settings of ``env``: its spec's ``alphazero.train`` over the :class:`TrainConfig`
    defaults (the shipped checkpoints were trained with these); ``iterations`` replaces the rounds."""
    train = dict(alphazero_spec(env).train)
    known = TrainConfig.__dataclass_fields__
    unknown = sorted(set(train) - set(known))
    if unknown:
        raise ParamError(unknown[0], f"unknown AlphaZero train setting of {env}; accepted: {', '.join(known)}")
    cfg = TrainConfig(**train)
    if iterations is not None:
        if iterations < 0:
            raise ParamError("iterations", f"{iterations!r} is outside the accepted range [0, inf)")
        cfg = TrainConfig(**{**asdict(cfg), "iterations": iterations})
    return cfg


def _seed(*ints: int) -> int:
    return seed_words(*ints)


@dataclass
class Episode:
    obs: list = field(default_factory=list)
    policies: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    ret: float = 0.0  # undiscounted return
    terminated: bool = False
    bootstrap: float = 0.0  # network value of the last state if the episode was cut (return units)
    search_values: list = field(default_factory=list)  # Q of the most-visited root action, per step


def exploring_start(model: Any, rng: np.random.Generator) -> Any:
    """A start state off the usual start distribution (stationary dynamics, wider coverage).

    The environment's ``AlphaZeroSpec.exploring_start`` where set; else, tabular: a uniformly random
    non-absorbing cell with 0 moves made; otherwise the model's initial state.
    """
    az = _registered(getattr(model, "name", ""))
    if az is not None and az.exploring_start is not None:
        return az.exploring_start(model, rng)
    tables = getattr(model, "tables", None)
    if tables is not None:
        from agent.models.tabular import TabularState

        cells = np.arange(tables.n_cells)
        absorbing = np.all(tables.done[:, :, 0] & (tables.nxt[:, :, 0] == cells[:, None]), axis=1)
        live = cells[~absorbing]
        return TabularState(int(live[rng.integers(live.size)]), 0)
    return model.initial(rng)


def self_play_episode(model: Any, evaluator: NumpyEvaluator, tcfg: TrainConfig, seed: int) -> Episode:
    """One episode on ``model``: PUCT with root noise, sampled moves first, then most-visited moves."""
    rng = np.random.default_rng(_seed(seed, 0))
    explore = tcfg.exploring_starts > 0.0 and rng.random() < tcfg.exploring_starts
    cfg = AlphaZeroConfig(
        c_puct=tcfg.c_puct, dirichlet_alpha=tcfg.dirichlet_alpha, noise_frac=tcfg.noise_frac, normalize=tcfg.normalize
    )
    search = AlphaZeroSearch(model, evaluator, cfg)
    cap = min(model.max_steps, tcfg.max_episode_steps or model.max_steps)
    budget = Budget(iterations=tcfg.simulations)
    ep = Episode()
    state, t = (exploring_start(model, rng) if explore else model.initial(rng)), 0
    while True:
        res = search.search(state, t, budget, _seed(seed, 1, t))
        pi = res.extra["policy"]
        ep.obs.append(encode(evaluator.spec, state))
        ep.policies.append(np.asarray(pi, np.float32))
        best = decide_action(res)
        ep.search_values.append(float(res.values[best]) if res.visits[best] > 0 else res.extra["net_value"])
        if t < tcfg.temperature_moves:
            a = int(rng.choice(model.n_actions, p=pi))
        else:
            a = best
        state, r, term = model.step(state, a, rng)
        t += 1
        ep.rewards.append(r)
        ep.ret += r
        if term:
            ep.terminated = True
            break
        if t >= model.max_steps:  # the real episode limit: nothing follows
            break
        if t >= cap:  # cut short for training: bootstrap with the network
            ep.bootstrap = evaluator.evaluate(state)[1]
            break
    return ep


def episode_targets(ep: Episode, gamma: float, scale: float, td_steps: int | None = None) -> np.ndarray:
    """Scaled value targets of every step of ``ep``.

    ``td_steps`` None: the Monte Carlo discounted return (plus γ^k · bootstrap where the episode was cut).
    ``td_steps`` n: the n-step return bootstrapped with the search value n steps later (MuZero's target),
    the Monte Carlo tail where fewer than n steps remain.
    """
    rewards = np.asarray(ep.rewards, np.float64)
    n_steps = rewards.size
    mc = np.zeros(n_steps)
    g = ep.bootstrap
    for i in range(n_steps - 1, -1, -1):
        g = rewards[i] + gamma * g
        mc[i] = g
    if td_steps is None:
        return (mc / scale).astype(np.float32)
    n = int(td_steps)
    z = mc.copy()
    disc = gamma ** np.arange(n)
    for i in range(max(0, n_steps - n)):
        z[i] = float(disc @ rewards[i : i + n]) + gamma**n * ep.search_values[i + n]
    return (z / scale).astype(np.float32)


def train(
    env: str,
    model: Any,
    tcfg: TrainConfig,
    seed: int,
    on_iteration: Callable[[int, dict], None] | None = None,
    net: PolicyValueNet | None = None,
    max_wall_s: float | None = None,
) -> tuple[PolicyValueNet, dict]:
    """Self-play training on ``model`` (the stationary one); returns the network and a log.

    ``max_wall_s``: stop after the first round that ends past this many seconds (``log["stopped_early"]``).
    """
    t_start = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(_seed(seed, 99))
    net = net or PolicyValueNet(default_spec(env, model, tcfg.hidden))
    spec = net.spec
    opt = torch.optim.Adam(net.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    buf_obs: deque = deque(maxlen=tcfg.buffer_size)
    buf_pi: deque = deque(maxlen=tcfg.buffer_size)
    buf_z: deque = deque(maxlen=tcfg.buffer_size)
    log: dict = {"iterations": [], "env_steps": 0, "grad_steps": 0, "episodes": 0, "stopped_early": False}
    for it in range(tcfg.iterations):
        t0 = time.perf_counter()
        evaluator = NumpyEvaluator(net)
        rets = []
        for e in range(tcfg.episodes_per_iter):
            ep = self_play_episode(model, evaluator, tcfg, _seed(seed, it, e))
            buf_obs.extend(ep.obs)
            buf_pi.extend(ep.policies)
            buf_z.extend(episode_targets(ep, GAMMA, spec.value_scale, tcfg.td_steps).tolist())
            rets.append(ep.ret)
            log["env_steps"] += len(ep.rewards)
            log["episodes"] += 1
        obs = torch.from_numpy(np.stack(buf_obs))
        pis = torch.from_numpy(np.stack(buf_pi))
        zs = torch.tensor(list(buf_z), dtype=torch.float32)
        pl = vl = 0.0
        net.train()
        for _ in range(tcfg.grad_steps_per_iter):
            idx = torch.from_numpy(rng.integers(0, len(zs), size=min(tcfg.batch_size, len(zs))))
            logits, v = net(obs[idx])
            p_loss = -(pis[idx] * torch.log_softmax(logits, dim=-1)).sum(-1).mean()
            v_loss = ((v - zs[idx]) ** 2).mean()
            loss = p_loss + tcfg.value_weight * v_loss
            opt.zero_grad()
            loss.backward()
            opt.step()
            pl += p_loss.item()
            vl += v_loss.item()
        net.eval()
        log["grad_steps"] += tcfg.grad_steps_per_iter
        k = max(1, tcfg.grad_steps_per_iter)
        row = {
            "iteration": it,
            "mean_return": float(np.mean(rets)),
            "policy_loss": pl / k,
            "value_loss": vl / k,
            "buffer": len(zs),
            "wall_s": time.perf_counter() - t0,
        }
        log["iterations"].append(row)
        if on_iteration is not None:
            on_iteration(it, row)
        if max_wall_s is not None and time.perf_counter() - t_start > max_wall_s and it + 1 < tcfg.iterations:
            log["stopped_early"] = True
            break
    return net, log
