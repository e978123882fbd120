"""AlphaZero baseline: a policy + value network, PUCT search over a generative model, self-play training.

* :class:`PolicyValueNet` — torch MLP (5 hidden ReLU layers by default) with a softmax policy head over
  the actions and a scalar value head (one linear layer with n_actions + 1 outputs, so the state_dict is
  a plain MLP chain for :mod:`agent.policies.checkpoints`). The value head predicts the discounted return
  (γ = 0.99) divided by the environment's ``value_scale``, so that targets are O(1).
* Observation encoding from **model** states (:func:`encode`): a one-hot of the cell for tabular models,
  else the environment's encoder divided by its ``obs_scale``.
* Every per-environment setting (encoding, network width, value scale, self-play settings, exploring
  starts, evaluation episodes) is the ``alphazero`` field of the environment's registered spec
  (:class:`agent.envs.spec.AlphaZeroSpec`); an environment without one has no AlphaZero.
* :class:`AlphaZeroSearch` — PUCT (``argmax Q̂ + c·P(s,a)·sqrt(N(s))/(1+N(s,a))`` with Q̂ min-max
  normalised over the tree, MuZero style; unvisited actions take the node's mean value). A new leaf is
  evaluated by the network (priors + value, no rollout); discounted returns with the rewards along the
  path are backed up. Closed loop over chance outcomes: children are keyed by ``model.key(next_state)``,
  transitions come from the model passed in (the up-to-date one). Inference runs in numpy on weights
  exported once from torch (a cached table per cell for the tabular models, a per-state cache for
  the others).
* The decision is the **most-visited** root action (AlphaZero's rule): :func:`decide_action` on a
  result, or :class:`AlphaZeroPlanner`, a drop-in :class:`~agent.pamcts.Planner` that decides by visits.
  ``SearchResult.values`` stays the honest mean return per root action (NaN where unvisited).
* :func:`train` — self-play on the stationary model (Dirichlet noise at the root, temperature for the
  first moves), targets = root visit distribution and the discounted return: Monte Carlo (bootstrapped by
  the network where a self-play episode is cut at its cap) or n-step returns bootstrapped with the search
  value, Adam on cross-entropy + MSE, optionally from exploring starts (:func:`default_train_config`).
* :func:`save_checkpoint` / :func:`load_checkpoint` — state_dict ``.pt`` plus a JSON sidecar, through
  :mod:`agent.policies.checkpoints` (kind ``alphazero``; shipped as ``agent/checkpoints/az_<env>``).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from agent.envs import default_params, get, names, specs
from agent.envs.spec import AlphaZeroSpec
from agent.models.base import GAMMA, ParamError
from agent.pamcts import Decision, Planner
from agent.policies import checkpoints as ckpt
from agent.policies.checkpoints import CheckpointError
from agent.search.types import Budget, SearchResult, now
from agent.seeding import seed_words

#: ``kind`` of the sidecar; the shipped files are ``agent/checkpoints/az_<env>.pt`` + ``.json``.
KIND = "alphazero"

#: The encoding of tabular models: a one-hot of the cell (any other encoding is an environment's encoder).
ONEHOT_ENCODING = "onehot-cell"


def available_envs() -> tuple[str, ...]:
    """The registered environments that have AlphaZero settings (``EnvSpec.alphazero``)."""
    return tuple(s.name for s in specs() if s.alphazero is not None)


def _registered(env: str) -> AlphaZeroSpec | None:
    return get(env).alphazero if env in names() else None


def alphazero_spec(env: str) -> AlphaZeroSpec:
    """The AlphaZero settings of ``env``; :class:`ParamError` naming the environments that have them."""
    spec = _registered(env)
    if spec is None:
        raise ParamError("env", f"AlphaZero is not available for {env!r}; accepted: {', '.join(available_envs())}")
    return spec


# ---------------------------------------------------------------------------------------------------------
# Network and encoding
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NetSpec:
    """Everything needed to rebuild a network and feed it: shape, encoding, value scale."""

    env: str
    obs_dim: int
    n_actions: int
    hidden: tuple[int, ...]
    encoding: str  # ONEHOT_ENCODING or the environment's (AlphaZeroSpec.encoding)
    value_scale: float
    obs_scale: tuple[float, ...] = ()


def default_spec(env: str, model: Any, hidden: tuple[int, ...] | None = None) -> NetSpec:
    """The network of ``env`` for ``model``: ``hidden`` (default: the spec's) and the spec's input and scales."""
    az = alphazero_spec(env)
    if az.obs_dim is not None:
        obs_dim = az.obs_dim
    elif getattr(model, "tables", None) is not None:
        obs_dim = model.tables.n_cells
    else:
        raise ParamError("env", f"{env}: a one-hot AlphaZero input needs a tabular model (or give obs_dim)")
    return NetSpec(env, obs_dim, model.n_actions, hidden or az.hidden, az.encoding, az.value_scale, tuple(az.obs_scale))


def _input(spec: NetSpec) -> Callable[[Any], Any]:
    """The environment's state -> vector map behind a network's (non one-hot) encoding."""
    az = alphazero_spec(spec.env)
    if az.encoder is None or az.encoding != spec.encoding:
        raise ParamError(
            "encoding", f"{spec.env} encodes AlphaZero inputs as {az.encoding!r}, the network expects {spec.encoding!r}"
        )
    return az.encoder(default_params(spec.env))  # the network is trained on the stationary params


def encode(spec: NetSpec, state: Any) -> np.ndarray:
    """The network input of a model state (float32)."""
    if spec.encoding == ONEHOT_ENCODING:
        x = np.zeros(spec.obs_dim, np.float32)
        x[int(state.cell)] = 1.0
        return x
    raw = np.asarray(_input(spec)(state), dtype=np.float64)
    return raw.astype(np.float32) / np.asarray(spec.obs_scale, np.float32)


class PolicyValueNet(nn.Module):
    """MLP trunk (ReLU) and one linear head: ``n_actions`` policy logits, then the (scaled) value.

    One head with ``n_actions + 1`` outputs is the same as separate policy and value heads on the trunk,
    and keeps the state_dict a plain chain of (weight, bias) pairs (``layers`` in the sidecar).
    """

    def __init__(self, spec: NetSpec) -> None:
        super().__init__()
        self.spec = spec
        layers: list[nn.Module] = []
        width = spec.obs_dim
        for h in spec.hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(width, spec.n_actions + 1)
        with torch.no_grad():  # start near a uniform policy and a zero value
            self.head.weight.mul_(0.01)
            self.head.bias.zero_()

    @property
    def layers(self) -> list[int]:
        return [self.spec.obs_dim, *self.spec.hidden, self.spec.n_actions + 1]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.head(self.trunk(x))
        return out[..., :-1], out[..., -1]


class NumpyEvaluator:
    """Cheap single-state inference on weights exported from a :class:`PolicyValueNet`.

    ``evaluate(state) -> (priors as a list, value in return units)``. Tabular nets are tabulated for
    every cell once; other results are cached per state (bounded).
    """

    CACHE_MAX = 50_000

    def __init__(self, net: PolicyValueNet) -> None:
        self.spec = net.spec
        sd = {k: v.detach().cpu().double().numpy() for k, v in net.state_dict().items()}
        lin = [m for m in net.trunk if isinstance(m, nn.Linear)]
        self.layers = []
        for i in range(len(lin)):
            self.layers.append((sd[f"trunk.{2 * i}.weight"].copy(), sd[f"trunk.{2 * i}.bias"].copy()))
        hw, hb = sd["head.weight"], sd["head.bias"]
        self.wp, self.bp = hw[:-1].copy(), hb[:-1].copy()
        self.wv, self.bv = hw[-1].copy(), float(hb[-1])
        self.scale = float(self.spec.value_scale)
        self.evals = 0
        self._table: tuple[list, list] | None = None
        self._cache: dict[Any, tuple[list, float]] = {}
        if self.spec.encoding == ONEHOT_ENCODING:
            x = np.eye(self.spec.obs_dim)
            pri, val = self._forward_batch(x)
            self._table = (pri.tolist(), val.tolist())
        else:
            self._inv = 1.0 / np.asarray(self.spec.obs_scale, np.float64)
            self._obs = _input(self.spec)

    def _forward_batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = x
        for w, b in self.layers:
            h = np.maximum(h @ w.T + b, 0.0)
        logits = h @ self.wp.T + self.bp
        logits -= logits.max(axis=-1, keepdims=True)
        p = np.exp(logits)
        p /= p.sum(axis=-1, keepdims=True)
        return p, (h @ self.wv + self.bv) * self.scale

    def evaluate(self, state: Any) -> tuple[list, float]:
        self.evals += 1
        if self._table is not None:
            c = state.cell
            return self._table[0][c], self._table[1][c]
        hit = self._cache.get(state)
        if hit is not None:
            return hit
        h = np.asarray(self._obs(state), dtype=np.float64) * self._inv
        for w, b in self.layers:
            h = w @ h
            h += b
            np.maximum(h, 0.0, out=h)
        logits = self.wp @ h + self.bp
        logits -= logits.max()
        p = np.exp(logits)
        p /= p.sum()
        out = (p.tolist(), float(self.wv @ h + self.bv) * self.scale)
        if len(self._cache) >= self.CACHE_MAX:
            self._cache.clear()
        self._cache[state] = out
        return out


# ---------------------------------------------------------------------------------------------------------
# PUCT search
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AlphaZeroConfig:
    """PUCT settings. ``noise_frac`` > 0 mixes Dirichlet(``dirichlet_alpha``) noise into the root priors."""

    c_puct: float = 1.25
    gamma: float = GAMMA
    max_depth: int = 500
    dirichlet_alpha: float = 0.3
    noise_frac: float = 0.0
    normalize: str = "minmax"  # Q̂: "minmax" over the tree's edge values (MuZero), or "scale": Q / value_scale

    def __post_init__(self) -> None:
        if self.normalize not in ("minmax", "scale"):
            raise ParamError("normalize", f"{self.normalize!r}; accepted: minmax, scale")
        if not (self.c_puct >= 0.0 and math.isfinite(self.c_puct)):
            raise ParamError("c_puct", f"{self.c_puct!r} is outside the accepted range [0, inf)")
        if not 0.0 <= self.gamma <= 1.0:
            raise ParamError("gamma", f"{self.gamma!r} is outside the accepted range [0, 1]")
        if not 1 <= self.max_depth <= 100_000:
            raise ParamError("max_depth", f"{self.max_depth!r} is outside the accepted range [1, 100000]")
        if not self.dirichlet_alpha > 0.0:
            raise ParamError("dirichlet_alpha", f"{self.dirichlet_alpha!r} is outside the accepted range (0, inf)")
        if not 0.0 <= self.noise_frac <= 1.0:
            raise ParamError("noise_frac", f"{self.noise_frac!r} is outside the accepted range [0, 1]")


class _Node:
    __slots__ = ("state", "t", "terminal", "prior", "n", "vsum", "edge_n", "edge_w", "children", "det")

    def __init__(self, state: Any, t: int, terminal: bool, n_actions: int) -> None:
        self.state, self.t, self.terminal = state, t, terminal
        self.prior: list | None = None  # set at expansion
        self.n = 0  # visits, the expansion included
        self.vsum = 0.0  # sum of returns from this node (the leaf evaluation included)
        self.edge_n = [0] * n_actions
        self.edge_w = [0.0] * n_actions
        self.children: list[dict] = [{} for _ in range(n_actions)]  # key -> (child, reward)
        self.det: list = [None] * n_actions  # deterministic models: the one (child, reward) per action


def is_deterministic(model: Any) -> bool:
    """True when every transition of ``model`` has a single outcome (then a child is stepped once).

    The environment's ``AlphaZeroSpec.deterministic`` where set, else read from the tables (False without)."""
    az = _registered(getattr(model, "name", ""))
    if az is not None and az.deterministic is not None:
        return az.deterministic
    tables = getattr(model, "tables", None)
    if tables is not None:
        return bool(np.all(np.max(tables.probs, axis=2) == 1.0))
    return False


class AlphaZeroSearch:
    """AlphaZero's PUCT search on ``model`` guided by ``net``; same interface as the other searches.

    ``search(state, t, budget, seed, deadline=None) -> SearchResult`` with ``visits`` and ``values``
    (mean discounted return per root action, NaN where unvisited) at the root; ``extra`` holds
    ``action`` (the most-visited action, AlphaZero's decision), ``policy`` (visit distribution),
    ``prior`` (root priors, after noise), ``root_value`` and ``net_value`` (return units).
    """

    def __init__(self, model: Any, net: PolicyValueNet | NumpyEvaluator, config: AlphaZeroConfig | None = None) -> None:
        self.model = model
        self.evaluator = net if isinstance(net, NumpyEvaluator) else NumpyEvaluator(net)
        if self.evaluator.spec.n_actions != model.n_actions:
            raise ParamError("net", f"network has {self.evaluator.spec.n_actions} actions, model {model.n_actions}")
        self.config = config or AlphaZeroConfig()
        self.deterministic = is_deterministic(model)

    def warm_up(self) -> None:
        """Nothing to compile; one evaluation touches the numpy code paths."""
        self.evaluator.evaluate(self.model.initial(np.random.default_rng(0)))

    def _expand(self, node: _Node) -> float:
        prior, value = self.evaluator.evaluate(node.state)
        node.prior = prior
        return value

    def search(self, state: Any, t: int, budget: Budget, seed: int, deadline: float | None = None) -> SearchResult:
        start = now()
        deadline = budget.deadline(start) if deadline is None else deadline
        rng = np.random.default_rng(seed)
        cfg, model, n_a = self.config, self.model, self.model.n_actions
        gamma, c, max_depth, max_steps = cfg.gamma, cfg.c_puct, cfg.max_depth, model.max_steps
        det = self.deterministic
        step, key = model.step, model.key

        root = _Node(state, t, False, n_a)
        net_value = self._expand(root)
        root.n, root.vsum = 1, net_value
        if cfg.noise_frac > 0.0:
            noise = rng.dirichlet([cfg.dirichlet_alpha] * n_a)
            root.prior = [(1 - cfg.noise_frac) * p + cfg.noise_frac * z for p, z in zip(root.prior, noise, strict=True)]
        root_prior = list(root.prior)

        if cfg.normalize == "scale":  # a fixed range: Q̂ = Q / value_scale (lo = 0, span = value_scale)
            lo, hi, track = 0.0, self.evaluator.scale, False
        else:  # min / max of the edge values seen in the tree
            lo, hi, track = math.inf, -math.inf, True
        limit = budget.iterations if budget.iterations is not None else 1 << 62
        iters = steps = nodes = max_d = 0
        actions = range(n_a)
        while iters < limit and now() < deadline:
            node, depth, path = root, 0, []
            while True:
                if node.terminal or node.t >= max_steps:
                    g = 0.0
                    break
                if depth >= max_depth:
                    g = node.vsum / node.n
                    break
                # ---- PUCT selection
                sq = c * math.sqrt(node.n)
                span = hi - lo
                fpu = node.vsum / node.n
                best, a = -math.inf, 0
                en, ew, pr = node.edge_n, node.edge_w, node.prior
                for b in actions:
                    nb = en[b]
                    q = ew[b] / nb if nb else fpu
                    qn = (min(max((q - lo) / span, 0.0), 1.0) if track else (q - lo) / span) if span > 0.0 else 0.5
                    score = qn + sq * pr[b] / (1 + nb)
                    if score > best:
                        best, a = score, b
                # ---- transition (closed loop over chance outcomes)
                hit = node.det[a] if det else None
                if hit is None:
                    nxt, r, term = step(node.state, a, rng)
                    steps += 1
                    k = key(nxt)
                    outs = node.children[a]
                    hit = outs.get(k)
                    if hit is None:
                        child = _Node(nxt, node.t + 1, term, n_a)
                        hit = (child, r)
                        outs[k] = hit
                        if det:
                            node.det[a] = hit
                path.append((node, a, hit[1]))
                depth += 1
                child = hit[0]
                if child.prior is None and not child.terminal:  # a new leaf: the network evaluates it
                    nodes += 1
                    if child.t >= max_steps:
                        child.prior = root_prior  # never selected from (episode limit)
                        g = 0.0
                    else:
                        g = self._expand(child)
                    child.n += 1
                    child.vsum += g
                    break
                node = child
            if depth > max_d:
                max_d = depth
            for nd, a, r in reversed(path):
                g = r + gamma * g
                nd.n += 1
                nd.vsum += g
                nd.edge_n[a] += 1
                nd.edge_w[a] += g
                if track:
                    q = nd.edge_w[a] / nd.edge_n[a]
                    if q < lo:
                        lo = q
                    if q > hi:
                        hi = q
            iters += 1

        visits = np.asarray(root.edge_n, dtype=np.int64)
        w = np.asarray(root.edge_w)
        with np.errstate(invalid="ignore", divide="ignore"):
            values = np.where(visits > 0, w / np.maximum(visits, 1), np.nan)
        total = visits.sum()
        policy = visits / total if total > 0 else np.asarray(root_prior)
        res = SearchResult(
            visits=visits,
            values=values,
            iterations=iters,
            elapsed_ms=(now() - start) * 1e3,
            model_steps=steps,
            nodes=nodes + 1,
            max_depth=max_d,
        )
        res.extra.update(
            prior=np.asarray(root_prior), policy=policy, root_value=root.vsum / root.n, net_value=net_value
        )
        res.extra["action"] = decide_action(res)
        return res


def decide_action(result: SearchResult) -> int:
    """AlphaZero's decision: the most-visited root action; ties go to the higher mean return.

    With no visits at all (a zero budget, or a deadline already passed) it is the highest prior.
    """
    visits = np.asarray(result.visits)
    if visits.sum() <= 0:
        prior = result.extra.get("prior")
        return int(np.argmax(prior)) if prior is not None else 0
    best = np.flatnonzero(visits == visits.max())
    if best.size == 1:
        return int(best[0])
    vals = np.nan_to_num(np.asarray(result.values, dtype=np.float64)[best], nan=-np.inf)
    return int(best[int(np.argmax(vals))])


class AlphaZeroPlanner(Planner):
    """A :class:`~agent.pamcts.Planner` that decides by AlphaZero's rule (most visits) on its search.

    Works with ``agent.experiments.evaluate.run_episode``; ``Decision.g`` is the honest mean return.
    """

    def __init__(self, search: AlphaZeroSearch) -> None:
        super().__init__(search, None, 0.0)

    def decide(self, state: Any, t: int, budget: Budget, seed: int) -> Decision:
        start = now()
        res = self.search.search(state, t, budget, seed, deadline=budget.deadline(start))
        action = decide_action(res)
        elapsed = (now() - start) * 1e3
        met = budget.ms is None or elapsed <= budget.ms
        return Decision(
            action,
            0.0,
            None,
            res.values,
            res.visits,
            res.iterations,
            elapsed,
            met,
            bool(res.visits.sum() == 0),
            res.model_steps,
        )


# ---------------------------------------------------------------------------------------------------------
# Self-play training
# ---------------------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------------------
# Checkpoints
# ---------------------------------------------------------------------------------------------------------


def default_checkpoint(env: str) -> Path:
    """The shipped checkpoint of ``env``: ``agent/checkpoints/az_<env>`` (``.pt`` + ``.json``)."""
    return ckpt.default_checkpoint(env, "az")


def sidecar_fields(net: PolicyValueNet, params: Any) -> dict:
    """The sidecar fields that describe the network (the rest — steps, seed, wall time, eval — is added)."""
    spec = net.spec
    return {
        "kind": KIND,
        "algorithm": "alphazero",
        "env": spec.env,
        "params": params.to_dict(),
        "gamma": GAMMA,
        "layers": net.layers,
        "activation": "relu",
        "heads": {"policy_logits": list(range(spec.n_actions)), "value": spec.n_actions},
        "n_actions": spec.n_actions,
        "value_scale": spec.value_scale,
        "value_target": f"discounted return (gamma={GAMMA}) / value_scale",
        "encoding": spec.encoding,
        "obs_scale": list(spec.obs_scale),
        "observation": _encoding_doc(spec),
    }


def _encoding_doc(spec: NetSpec) -> dict:
    if spec.encoding == ONEHOT_ENCODING:
        return {"from": "model state", "one_hot_of": "cell", "size": spec.obs_dim}
    az = alphazero_spec(spec.env)
    return {"from": az.source, "fields": list(az.fields), "divided_by": list(spec.obs_scale)}


def spec_from_sidecar(meta: dict, path: Any = "") -> NetSpec:
    """Rebuild the :class:`NetSpec` a sidecar describes."""
    try:
        layers = [int(n) for n in meta["layers"]]
        n_a = int(meta["n_actions"])
        if layers[-1] != n_a + 1:
            raise ValueError(f"last layer {layers[-1]} is not n_actions + 1 = {n_a + 1}")
        return NetSpec(
            env=str(meta["env"]),
            obs_dim=layers[0],
            n_actions=n_a,
            hidden=tuple(layers[1:-1]),
            encoding=str(meta["encoding"]),
            value_scale=float(meta["value_scale"]),
            obs_scale=tuple(float(v) for v in meta.get("obs_scale") or ()),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(path, f"sidecar does not describe an AlphaZero network ({e})") from None


def save_checkpoint(path: str | Path, net: PolicyValueNet, params: Any, meta: dict | None = None) -> tuple[Path, Path]:
    """Write ``<path>.pt`` (state_dict) and ``<path>.json`` (network fields + ``meta``); see
    :func:`agent.policies.checkpoints.save_checkpoint` (atomic, SHA-256 recorded)."""
    return ckpt.save_checkpoint(path, net.state_dict(), {**sidecar_fields(net, params), **(meta or {})})


def load_checkpoint(path: str | Path | None = None, env: str | None = None) -> tuple[PolicyValueNet, dict]:
    """``(network, sidecar)`` of an AlphaZero checkpoint (default: the shipped one of ``env``).

    ``torch.load(weights_only=True)``, SHA-256 and shape checks as in
    :func:`agent.policies.checkpoints.load_checkpoint`; raises :class:`CheckpointError`.
    """
    if path is None:
        if env is None:
            raise ParamError("path", "give a checkpoint path or an env")
        path = default_checkpoint(env)
    sd, meta = ckpt.load_checkpoint(path, env=env, kind=KIND)
    spec = spec_from_sidecar(meta, path)
    if spec.encoding != ONEHOT_ENCODING:
        try:
            _input(spec)
        except ParamError as e:
            raise CheckpointError(path, str(e)) from None
    net = PolicyValueNet(spec)
    try:
        net.load_state_dict(sd)
    except RuntimeError as e:
        raise CheckpointError(path, f"weights do not fit the sidecar's network ({str(e).splitlines()[0]})") from None
    net.eval()
    return net, meta


def make_planner(model: Any, net: PolicyValueNet, config: AlphaZeroConfig | None = None) -> AlphaZeroPlanner:
    """An :class:`AlphaZeroPlanner` over ``model`` (the up-to-date one), warmed up."""
    search = AlphaZeroSearch(model, net, config)
    search.warm_up()
    return AlphaZeroPlanner(search)


def load_planner(
    env: str, params: Any = None, path: str | Path | None = None, config: AlphaZeroConfig | None = None
) -> AlphaZeroPlanner:
    """The AlphaZero planner of ``env``: the network of ``path`` (default: the shipped checkpoint), trained
    on the stationary params, searching the model of ``params`` (default: stationary) — the paper's set-up,
    where transitions come from the up-to-date model."""
    from agent.envs import default_params, make_model

    net, meta = load_checkpoint(path, env=env)
    model = make_model(env, params if params is not None else default_params(env))
    tables = getattr(model, "tables", None)
    want = tables.n_cells if net.spec.encoding == ONEHOT_ENCODING and tables is not None else net.spec.obs_dim
    if net.spec.obs_dim != want or net.spec.n_actions != model.n_actions:
        shown = path if path is not None else default_checkpoint(env)
        raise CheckpointError(shown, f"the network takes {net.spec.obs_dim} inputs and has {net.spec.n_actions} "
                                     f"actions, the model needs {want} inputs and {model.n_actions} actions")
    return make_planner(model, net, config or search_config_of(meta))


def search_config_of(meta: dict) -> AlphaZeroConfig:
    """The evaluation search settings a sidecar records (``search_config``; defaults where absent)."""
    known = AlphaZeroConfig.__dataclass_fields__
    return AlphaZeroConfig(**{k: v for k, v in (meta.get("search_config") or {}).items() if k in known})


__all__ = [
    "AlphaZeroConfig",
    "AlphaZeroPlanner",
    "AlphaZeroSearch",
    "CheckpointError",
    "NetSpec",
    "NumpyEvaluator",
    "PolicyValueNet",
    "TrainConfig",
    "alphazero_spec",
    "available_envs",
    "decide_action",
    "default_checkpoint",
    "default_spec",
    "default_train_config",
    "encode",
    "load_checkpoint",
    "load_planner",
    "make_planner",
    "save_checkpoint",
    "search_config_of",
    "self_play_episode",
    "train",
]
