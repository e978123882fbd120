"""UCT search over the compiled models (CartPole, FrozenLake, Cliff Walking).

:class:`UCTSearch` owns the tree arrays (reused across decisions, grown on demand) and runs the
numba kernel in chunks so that a wall-clock budget is honoured: it is anytime, and returns root
statistics by the deadline.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.models.cartpole import CartPoleModel
from agent.models.compiled import CompiledModel
from agent.models.tabular import Tables, TabularModel
from agent.search import kernel as K
from agent.search.types import Budget, SearchConfig, SearchResult, now, refuse_guard, run_anytime

_SEL = {"ucb1": K.SEL_UCB1}
_LEAF = {"rollout": K.LEAF_ROLLOUT, "zero": K.LEAF_ZERO}
_ROLL = {"uniform": K.ROLL_UNIFORM, "table": K.ROLL_TABLE}
_SHARE = {"none": K.SHARE_NONE, "cell-step": K.SHARE_CELL_T, "cell": K.SHARE_CELL}



def has_kernel(model: Any) -> bool:
    """Whether a compiled kernel can search ``model``: CartPole, a model with transition tables, or a
    :class:`~agent.models.compiled.CompiledModel` (searched by :class:`agent.search.compiled.CompiledUCT`)."""
    return (isinstance(model, CartPoleModel | CompiledModel)
            or isinstance(getattr(model, "tables", None), Tables))


class TreeSearch:
    """What the compiled searches share: tree arrays in preallocated numpy arrays (reused across decisions,
    doubled when full) and an anytime search that runs the kernel in chunks until the budget is spent.

    A subclass allocates the arrays (``_alloc(capacity)``), starts a search (``_start(state, t, seed)``) and
    runs ``n`` more iterations (``_run(n)``); ``counts`` is [nodes, iterations, model steps, max depth].
    """

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (self.node_state, self.node_t, self.node_term, self.node_reward, self.node_n, self.edge_n,
                self.edge_w, self.child)

    def _grow(self) -> None:
        old = self._arrays()
        n = old[0].shape[0]
        self._alloc(2 * n)
        for new, src in zip(self._arrays(), old, strict=True):
            new[:n] = src

    def _grow_if_full(self) -> None:
        if self.counts[0] >= self.node_state.shape[0]:
            self._grow()

    @property
    def tree_bytes(self) -> int:
        """Bytes held by the tree arrays (the search's memory footprint)."""
        return sum(x.nbytes for x in self._arrays())

    def search(self, state, t: int, budget: Budget, seed: int, deadline: float | None = None) -> SearchResult:
        """Search from model state ``state`` at episode step ``t``.

        ``deadline`` (a ``perf_counter`` time) overrides the one derived from ``budget.ms``, so a
        caller can reserve part of its budget for its own work.
        """
        start = now()
        if deadline is None:
            deadline = budget.deadline(start)
        while budget.iterations is not None and budget.iterations + 1 > self.node_state.shape[0]:
            self._grow()
        self._start(state, t, seed)
        limit = budget.iterations if budget.iterations is not None else 1 << 62
        if deadline == float("inf") and budget.iterations is not None:
            self._run(limit)  # the arrays were grown to hold every iteration's node: one kernel call
        if self.counts[1] < limit:
            self._rate = run_anytime(self._run, lambda: int(self.counts[1]), limit, deadline, self._rate,
                                     self._grow_if_full)
        visits, values = K.root_stats(self.edge_n, self.edge_w)
        return SearchResult(visits=visits, values=values, iterations=int(self.counts[1]),
                            elapsed_ms=(now() - start) * 1000.0, model_steps=int(self.counts[2]),
                            nodes=int(self.counts[0]), max_depth=int(self.counts[3]))

    def warm_up(self) -> None:
        """Compile (or load from cache) and exercise the kernel so the first real decision is fast."""
        state = self.model.initial(np.random.default_rng(0))
        self.search(state, 0, Budget(iterations=64), seed=0)


class UCTSearch(TreeSearch):
    """Compiled closed-loop UCT bound to one model (and so to one params value)."""

    def __init__(self, model: CartPoleModel | TabularModel, config: SearchConfig | None = None,
                 capacity: int = 1 << 15, rollout_policy: np.ndarray | None = None) -> None:
        self.model = model
        self.config = config or SearchConfig()
        if isinstance(model, CartPoleModel):
            self.kind = K.KIND_CARTPOLE
            self.fp = model.params.as_array()
            one = np.zeros((1, 1, 1))
            self.tables = (one, np.zeros((1, 1, 1), np.int64), one, one, np.zeros((1, 1, 1), np.bool_))
            self.dim, self.n_outcomes = 4, 1
        elif isinstance(getattr(model, "tables", None), Tables):
            t = model.tables
            self.kind = K.KIND_TABULAR
            self.fp = np.zeros(1)
            self.tables = (t.probs, t.nxt, t.rbase, t.rstep, t.done)
            self.dim, self.n_outcomes = 1, t.probs.shape[2]
        else:
            raise TypeError(f"no compiled kernel for {type(model).__name__}; use ReferenceSearch")
        self.n_actions = model.n_actions
        refuse_guard(self.config)
        if self.config.selection not in _SEL:
            raise ValueError(f"selection={self.config.selection!r} is for compiled models; accepted here: ucb1")
        if self.config.rollout == "table":
            if self.kind != K.KIND_TABULAR or rollout_policy is None:
                raise ValueError("rollout='table' needs a tabular model and rollout_policy[cell, action]")
            self.policy = np.ascontiguousarray(rollout_policy, dtype=np.float64)
        else:
            self.policy = np.zeros((1, 1))
        self.share = _SHARE[self.config.share]
        if self.share != K.SHARE_NONE and self.kind != K.KIND_TABULAR:
            raise ValueError(f"share={self.config.share!r} needs a tabular model (states of CartPole never repeat)")
        n_keys = 1
        if self.share == K.SHARE_CELL:
            n_keys = model.tables.n_cells
        elif self.share == K.SHARE_CELL_T:
            n_keys = model.tables.n_cells * (model.max_steps + 1)
        self.tt = np.full(n_keys, -1, np.int32)
        depth = self.config.max_depth + 1
        self.path_nodes = np.zeros(depth, np.int64)
        self.path_actions = np.zeros(depth, np.int64)
        self.path_rewards = np.zeros(depth)
        self.bufs = (np.zeros(self.dim), np.zeros(self.dim), np.zeros(self.dim))
        self.counts = np.zeros(4, np.int64)
        self._alloc(capacity)
        self._rate = 50_000.0  # iterations/s estimate, refined by every timed search

    def _alloc(self, capacity: int) -> None:
        a, k = self.n_actions, self.n_outcomes
        self.node_state = np.zeros((capacity, self.dim))
        self.node_t = np.zeros(capacity, np.int64)
        self.node_term = np.zeros(capacity, np.bool_)
        self.node_reward = np.zeros(capacity)
        self.node_n = np.zeros(capacity, np.int64)
        self.edge_n = np.zeros((capacity, a), np.int64)
        self.edge_w = np.zeros((capacity, a))
        self.child = np.full((capacity, a, k), -1, np.int32)

    def _run(self, n: int) -> None:
        cfg = self.config
        K.run_iterations(self.kind, self.fp, *self.tables, self.node_state, self.node_t, self.node_term,
                         self.node_reward, self.node_n, self.edge_n, self.edge_w, self.child, self.counts,
                         n, cfg.c, cfg.gamma, cfg.max_depth, self.model.max_steps, _SEL[cfg.selection],
                         _LEAF[cfg.leaf], _ROLL[cfg.rollout], self.policy, self.path_nodes,
                         self.path_actions, self.path_rewards, *self.bufs, self.share, self.tt)

    def _start(self, state: Any, t: int, seed: int) -> None:
        K.start_search(int(seed) % (2**32), self.model.state_vector(state), t, self.node_state, self.node_t,
                       self.node_term, self.node_reward, self.node_n, self.edge_n, self.edge_w, self.child,
                       self.counts)
        if self.share != K.SHARE_NONE:
            self.tt[:] = -1
            cell = int(self.node_state[0, 0])
            self.tt[cell if self.share == K.SHARE_CELL else cell * (self.model.max_steps + 1) + t] = 0

    def rebind(self, model: CartPoleModel, exact: bool = True) -> None:
        """Search ``model`` (CartPole at other parameters) from now on, keeping the tree arrays; it decides
        as a fresh search on ``model`` would (``exact``: accepted for the tabular searches' signature)."""
        if self.kind != K.KIND_CARTPOLE or not isinstance(model, CartPoleModel):
            raise TypeError("rebind re-parameterises a CartPole search; build a new search for tables")
        self.model = model
        self.fp = model.params.as_array()
