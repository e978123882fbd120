"""UCT over a :class:`~agent.models.compiled.CompiledModel`, in compiled code: :class:`CompiledUCT`.

Its tree arrays and anytime search are :class:`agent.search.uct.TreeSearch`'s; it runs
:func:`agent.search.vector_kernel.run_iterations` in chunks, so a wall-clock budget is honoured. With
``leaf="bootstrap"`` it values its leaves by the stale Q network that :meth:`CompiledUCT.bind_value` gives
it (PA-MCTS's :class:`~agent.pamcts.Planner` binds its stale Q where the search takes one).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from agent.models.compiled import CompiledModel
from agent.search import vector_kernel as V
from agent.search.types import SearchConfig, now
from agent.search.uct import TreeSearch

_LEAF = {"rollout": V.LEAF_ROLLOUT, "zero": V.LEAF_ZERO, "bootstrap": V.LEAF_BOOTSTRAP}
_ROLL = {"uniform": V.ROLL_UNIFORM, "greedy": V.ROLL_GREEDY, "reach": V.ROLL_REACH}
_SEL = {"ucb1": 0, "ucb1-normalized": 1, "ucb1-siblings": 2}


class _Kernels:
    """``run_iterations``, ``fortify`` and ``plan_return`` of one model's dynamics, without their ``step`` and
    ``features`` arguments: the specialised ones numba keeps on disk (:mod:`agent.search.specialized`) where the model's
    functions are importable, else the generic ones bound to them (compiled in every process)."""

    def __init__(self, dyn: Any) -> None:
        from agent.search import specialized

        mod = specialized.kernels(dyn)
        self.specialised = mod is not None
        if mod is not None:
            self.run_iterations, self.fortify, self.plan_return = mod.run_iterations, mod.fortify, mod.plan_return
        else:
            self.run_iterations = functools.partial(V.run_iterations, dyn.step, dyn.features)
            self.fortify = functools.partial(V.fortify, dyn.step, dyn.features)
            self.plan_return = functools.partial(V.plan_return, dyn.step, dyn.features)


class CompiledUCT(TreeSearch):
    """Compiled UCT bound to one compiled model (and so to one params value)."""

    def __init__(self, model: CompiledModel, config: SearchConfig | None = None, capacity: int = 1 << 14) -> None:
        self.model = model
        self.config = config or SearchConfig()
        if self.config.rollout not in _ROLL:
            raise ValueError(f"rollout={self.config.rollout!r} needs a tabular model; accepted here: "
                             "uniform, greedy, reach")
        if self.config.share != "none":
            raise ValueError(f"share={self.config.share!r} needs a tabular model")
        dyn = model.dynamics
        self.dim = int(dyn.dim)
        self.n_actions = model.n_actions
        self.q_flat = np.zeros(1)
        self.q_sizes = np.array([dyn.n_features, model.n_actions], np.int64)
        self.has_q = False
        depth = self.config.max_depth + 1
        self.path_nodes = np.zeros(depth, np.int64)
        self.path_actions = np.zeros(depth, np.int64)
        self.path_rewards = np.zeros(depth)
        self.path_disc = np.zeros(depth)
        self.bufs = tuple(np.zeros(self.dim) for _ in range(5))
        self.feat = np.zeros(dyn.n_features)
        self.counts = np.zeros(4, np.int64)
        self.bounds = np.zeros(2)
        self._alloc(capacity)
        self._rate = 20_000.0
        self._kernels = _Kernels(model.dynamics)
        self.plan = np.zeros(model.max_steps + 1, np.int64)  # the fortified rollout's plan (config.guard)
        self.cand = np.zeros_like(self.plan)
        self.plan_t, self.plan_len = -2, 0  # the step the plan starts at, its length
        # without a stale Q: the search's best trajectory (config.guard; V.run_iterations' traj, best_plan, best)
        span = self.config.max_depth + max(self.config.repeat, self._roll_repeat(V.ROLL_UNIFORM)) + 1
        self.traj, self.best_plan = np.zeros(span, np.int64), np.zeros(span, np.int64)
        self.best = np.array([-np.inf, 0.0])
        self.guard_s = 0.0  # wall time of the last guard, which a timed decision keeps free for the next

    @property
    def takes_value(self) -> bool:
        """Whether the leaves (``leaf="bootstrap"``) or rollouts (``rollout="greedy"``) use the stale Q."""
        return self.config.leaf == "bootstrap" or self.config.rollout in ("greedy", "reach")

    def bind_value(self, q_fn: Any) -> bool:
        """Value leaves by ``q_fn``'s network from now on (a :class:`~agent.policies.dqn.StaleQ` on the
        model's ``features``); returns whether it could (a Q source without exported weights cannot)."""
        packed = getattr(q_fn, "packed", None)
        if packed is None or not self.takes_value:
            return False
        flat, sizes = packed
        if int(sizes[0]) != self.feat.shape[0] or int(sizes[-1]) != self.n_actions:
            return False
        self.q_flat, self.q_sizes, self.has_q = flat, sizes, True
        return True

    @property
    def guards(self) -> bool:
        """Whether decisions are checked against the stale policy (``config.guard``; a deterministic model and a
        bound stale Q network)."""
        return self.config.guard != "none" and self.has_q and self.model.dynamics.deterministic

    @property
    def retains(self) -> bool:
        """Whether, searched without a stale Q, decisions keep the best plan found (``config.guard``; a
        deterministic model): :meth:`retained_action`."""
        return self.config.guard != "none" and not self.has_q and self.model.dynamics.deterministic

    def _roll_repeat(self, roll: int) -> int:
        """How many steps a rollout of kind ``roll`` holds an action (a reach rollout's greedy part)."""
        cfg = self.config
        held = cfg.uniform_repeat if roll == V.ROLL_UNIFORM else cfg.rollout_repeat
        return held or cfg.repeat

    def _kept_plan(self, t: int) -> int:
        """What is left of the plan followed so far, shifted to start at step ``t`` (0: none, or not the
        episode's previous step)."""
        if t == self.plan_t + 1 and self.plan_len > 1:
            kept = self.plan_len - 1
            self.plan[:kept] = self.plan[1:self.plan_len]
            return kept
        return 0

    def held_return(self, state: Any, t: int, n: int) -> tuple[float, int]:
        """The discounted return of the first ``n`` steps of the plan held, played on this model from ``state`` at
        step ``t`` (fewer at termination or the step limit), and the steps played."""
        g, k = self._kernels.plan_return(self.model.fp, self.model.state_vector(state), t, self.model.max_steps,
                                         self.config.gamma, self.q_flat, self.q_sizes, self.plan, n, self.bufs[0],
                                         self.bufs[1], self.feat, False)
        return float(g), int(k)

    def retained_action(self, state: Any, t: int, action: int) -> int:
        """The action at ``state`` (step ``t``) of a search without a stale Q, where argmax Ḡ is ``action``: the
        next step of the best plan known, which is the plan followed so far (re-simulated on this model from
        ``state``, :meth:`held_return`) or this search's best trajectory
        (:func:`agent.search.vector_kernel.run_iterations`), whichever returns more (the search's at a tie). On an
        exact deterministic model the episode then returns at least what any trajectory the search has found from a
        state it met does. ``action`` where neither exists."""
        start = now()
        kept = self._kept_plan(t)
        held = -np.inf
        if kept:
            held, _ = self.held_return(state, t, kept)
        found, n = float(self.best[0]), int(self.best[1])
        if n > 0 and found >= held - 1e-9 * (1.0 + abs(held)):
            self.plan[:n] = self.best_plan[:n]
            kept = n
        self.plan_t, self.plan_len = t, kept
        self.guard_s = now() - start
        return int(self.plan[0]) if kept else action

    def guard_action(self, state: Any, t: int, action: int) -> int:
        """The action a fortified rollout takes from ``state`` at step ``t``, where the mix chose ``action``
        (:func:`agent.search.vector_kernel.fortify`): the search's plan if it returns at least what is left of the
        plan followed so far, both simulated on this model and completed by the stale policy; else that plan's next
        step. The plan is kept between the decisions of one episode (steps ``t``, ``t + 1``, …) and re-simulated
        from each state reached, so a model that moved under it is taken at its word."""
        start = now()
        kept = self._kept_plan(t)
        took, n = self._kernels.fortify(self.model.fp, self.model.state_vector(state), t, self.model.max_steps,
                                        self.config.gamma, self.q_flat, self.q_sizes, action, self.config.repeat,
                                        self.edge_n, self.edge_w, self.child, self.plan, kept, self.cand,
                                        self.bufs[0], self.bufs[1], self.feat)
        if took:
            self.plan, self.cand = self.cand, self.plan
        self.plan_t, self.plan_len = t, int(n)
        self.guard_s = now() - start
        return int(self.plan[0])

    def warm_up(self) -> None:
        """Compile (or load from the cache) the search and, where ``config.guard`` asks for one, the guard's
        simulation of the stale policy (with a zero network of the stale Q's shape), so no decision compiles."""
        super().warm_up()
        if self.config.guard != "none":
            nf, na = self.feat.shape[0], self.n_actions
            flat, sizes = np.zeros(nf * na + na), np.array([nf, na], np.int64)
            state = self.model.state_vector(self.model.initial(np.random.default_rng(0)))
            self._kernels.fortify(self.model.fp, state, max(0, self.model.max_steps - 2), self.model.max_steps,
                                  self.config.gamma, flat, sizes, 0, self.config.repeat, self.edge_n, self.edge_w,
                                  self.child, self.plan, 0, self.cand, self.bufs[0], self.bufs[1], self.feat)
            self._kernels.plan_return(self.model.fp, state, 0, self.model.max_steps, self.config.gamma, self.q_flat,
                                      self.q_sizes, self.plan, 1, self.bufs[0], self.bufs[1], self.feat, False)

    def _alloc(self, capacity: int) -> None:
        self.node_state = np.zeros((capacity, self.dim))
        self.node_t = np.zeros(capacity, np.int64)
        self.node_term = np.zeros(capacity, np.bool_)
        self.node_reward = np.zeros(capacity)
        self.node_n = np.zeros(capacity, np.int64)
        self.edge_n = np.zeros((capacity, self.n_actions), np.int64)
        self.edge_w = np.zeros((capacity, self.n_actions))
        self.child = np.full((capacity, self.n_actions), -1, np.int32)
        self.node_leaf = np.full(capacity, np.nan)

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (*super()._arrays(), self.node_leaf)

    def _run(self, n: int) -> None:
        cfg, dyn = self.config, self.model.dynamics
        roll = _ROLL[cfg.rollout] if self.has_q else V.ROLL_UNIFORM
        record = self.retains
        self._kernels.run_iterations(self.model.fp, dyn.deterministic, *self._arrays(), self.counts,
                         n, cfg.c, cfg.gamma, cfg.max_depth, cfg.tree_depth or cfg.max_depth + 1, self.model.max_steps,
                         _LEAF[cfg.leaf], cfg.rollout_depth,
                         roll, cfg.epsilon, self.has_q, self.q_flat, self.q_sizes, self.path_nodes,
                         self.path_actions, self.path_rewards, self.path_disc, *self.bufs, self.feat, cfg.repeat,
                         self._roll_repeat(roll), _SEL[cfg.selection], self.bounds,
                         self.traj if record else self.traj[:0], self.best_plan, self.best)

    def _start(self, state: Any, t: int, seed: int) -> None:
        V.start_search(int(seed) % (2**32), self.model.state_vector(state), t, *self._arrays(), self.counts,
                       self.bounds, self.best)

    def rebind(self, model: CompiledModel, exact: bool = True) -> None:
        """Search ``model`` (the same dynamics at other parameters) from now on, keeping the tree arrays and
        the bound stale Q; it decides as a fresh search on ``model`` would."""
        if not isinstance(model, CompiledModel) or model.dynamics is not self.model.dynamics:
            raise TypeError("rebind re-parameterises a compiled model of the same dynamics")
        self.model = model
        if self.plan.shape[0] < model.max_steps + 1:
            self.plan, self.cand = (np.zeros(model.max_steps + 1, np.int64) for _ in range(2))
            self.plan_len = 0


__all__ = ["CompiledUCT"]
