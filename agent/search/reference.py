"""Plain-Python closed-loop UCT over any :class:`~agent.models.base.Model`, with pluggable parts.

This is the readable reference of the algorithm the compiled kernel implements, and the search used
for models without a compiled twin (LunarLander on Box2D). The swappable parts are plain functions,
in the style of mctx: ``select(edge_n, edge_w, node_n, c, rng) -> action``,
``leaf(model, state, t, depth_left, gamma, rng) -> value`` and
``rollout_policy(model, state, rng) -> action``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from agent.search.types import Budget, SearchConfig, SearchResult, now, refuse_guard

SelectFn = Callable[[np.ndarray, np.ndarray, int, float, np.random.Generator], int]
RolloutPolicy = Callable[[Any, Any, np.random.Generator], int]


def select_ucb1(edge_n: np.ndarray, edge_w: np.ndarray, node_n: int, c: float, rng: np.random.Generator) -> int:
    """UCB1, untried actions first (uniformly among them)."""
    untried = np.flatnonzero(edge_n == 0)
    if untried.size:
        return int(untried[rng.integers(untried.size)])
    scores = edge_w / edge_n + c * np.sqrt(math.log(node_n) / edge_n)
    return int(np.argmax(scores))


def uniform_policy(model: Any, state: Any, rng: np.random.Generator) -> int:
    """The default rollout policy: a uniformly random action."""
    return int(rng.integers(model.n_actions))


def make_rollout_leaf(policy: RolloutPolicy = uniform_policy) -> Callable:
    """A leaf evaluation that rolls ``policy`` out to the depth limit or the episode limit."""

    def leaf(model: Any, state: Any, t: int, depth_left: int, gamma: float, rng: np.random.Generator) -> float:
        g, disc = 0.0, 1.0
        for _ in range(depth_left):
            if t >= model.max_steps:
                break
            state, r, term = model.step(state, policy(model, state, rng), rng)
            g += disc * r
            disc *= gamma
            t += 1
            if term:
                break
        return g

    return leaf


def zero_leaf(model: Any, state: Any, t: int, depth_left: int, gamma: float, rng: np.random.Generator) -> float:
    """Leaf value 0: the tree alone estimates returns."""
    return 0.0


class _Node:
    __slots__ = ("state", "t", "terminal", "n", "edge_n", "edge_w", "children", "counts")

    def __init__(self, state: Any, t: int, terminal: bool, n_actions: int) -> None:
        self.state, self.t, self.terminal = state, t, terminal
        self.n = 0
        self.edge_n = np.zeros(n_actions, np.int64)
        self.edge_w = np.zeros(n_actions)
        self.children: list[dict[Any, tuple[_Node, float]]] = [{} for _ in range(n_actions)]


class ReferenceSearch:
    """Closed-loop UCT: each distinct chance outcome (``model.key`` of the next state) is a node.

    ``max_outcomes`` caps the chance children of one (node, action): past the cap, a visit reuses an
    existing outcome drawn in proportion to its frequency (needed for continuous noise, where every
    draw is new; ``1`` gives a single sampled determinisation).
    """

    def __init__(self, model: Any, config: SearchConfig | None = None, select: SelectFn = select_ucb1,
                 leaf: Callable | None = None, max_outcomes: int | None = None) -> None:
        self.model = model
        self.config = config or SearchConfig()
        self.select = select
        refuse_guard(self.config)
        self.leaf = leaf or (zero_leaf if self.config.leaf == "zero" else make_rollout_leaf())
        self.max_outcomes = max_outcomes

    def search(self, state: Any, t: int, budget: Budget, seed: int, deadline: float | None = None) -> SearchResult:
        start = now()
        deadline = budget.deadline(start) if deadline is None else deadline
        rng = np.random.default_rng(seed)
        cfg, model = self.config, self.model
        root = _Node(state, t, False, model.n_actions)
        limit = budget.iterations if budget.iterations is not None else 1 << 62
        iters = steps = nodes = max_d = 0
        slowest, t_iter = 0.0, now()  # the longest iteration so far: one that would end past the deadline is not begun
        while iters < limit and t_iter + slowest < deadline:
            node, depth, path, leaf = root, 0, [], 0.0
            while not node.terminal and depth < cfg.max_depth and node.t < model.max_steps:
                a = self.select(node.edge_n, node.edge_w, node.n, cfg.c, rng)
                outs = node.children[a]
                if self.max_outcomes is not None and len(outs) >= self.max_outcomes:
                    keys = list(outs)
                    w = np.array([outs[k][0].n + 1.0 for k in keys])
                    child, r = outs[keys[rng.choice(len(keys), p=w / w.sum())]]
                    path.append((node, a, r))
                    depth += 1
                    node = child
                    continue
                nxt, r, term = model.step(node.state, a, rng)
                steps += 1
                path.append((node, a, r))
                depth += 1
                key = model.key(nxt)
                if key in outs:
                    node = outs[key][0]
                    continue
                child = _Node(nxt, node.t + 1, term, model.n_actions)
                outs[key] = (child, r)
                nodes += 1
                if not term and depth < cfg.max_depth:
                    leaf = self.leaf(model, nxt, child.t, cfg.max_depth - depth, cfg.gamma, rng)
                break
            max_d = max(max_d, depth)
            g = leaf
            for n, a, r in reversed(path):
                g = r + cfg.gamma * g
                n.n += 1
                n.edge_n[a] += 1
                n.edge_w[a] += g
            iters += 1
            t_prev, t_iter = t_iter, now()
            slowest = max(slowest, t_iter - t_prev)
        visits = root.edge_n.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            values = np.where(visits > 0, root.edge_w / np.maximum(visits, 1), np.nan)
        return SearchResult(visits=visits, values=values, iterations=iters, elapsed_ms=(now() - start) * 1e3,
                            model_steps=steps, nodes=nodes + 1, max_depth=max_d)

    def warm_up(self) -> None:
        """Nothing to compile."""
