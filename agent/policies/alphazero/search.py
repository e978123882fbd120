"""AlphaZero baseline: PUCT over a generative model, guided by the network; the planner that decides by visits."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.models.base import GAMMA, ParamError
from agent.pamcts import Decision, Planner
from agent.policies.alphazero.network import NumpyEvaluator, PolicyValueNet, _registered
from agent.search.types import Budget, SearchResult, now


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
