"""Trial-based tree search with Bellman backups over a known tabular model.

The paper's UCT averages sampled rollout returns. On a tabular model the transition tables are
known, so — in the spirit of DP-UCT / MaxUCT (Keller & Helmert, "Trial-based heuristic tree search
for finite horizon MDPs", ICAPS 2013) — the trials only *choose where to look*, and values are
full-expectation / max backups:

    Q(s, a) = Σ_k p_k · (r_k + γ · V(s'_k))     (V = 0 after a terminal outcome and at the horizon)
    V(s)    = max_a Q(s, a)                      (a node's leaf estimate until it is expanded)

Nodes are keyed by ``(cell, t)`` (t = episode step = moves made): one table slot per key, an acyclic
graph whose transpositions share statistics, and exact move-count-dependent rewards (the Cliff) and
step limits. The horizon is ``min(max_steps, t_root + config.max_depth)``: a node there is worth 0.

One trial (one *iteration* of the budget):

1. Descend from the root. A node met for the first time is *expanded*: Q of every action by a
   one-step Bellman backup over the leaf estimates of its children; the trial ends there (the root
   is expanded by the first trial, which goes on).
2. Actions: at the root, every action once first (uniformly among the untried ones), then UCB1
   ``Q + c·sqrt(ln N(s) / N(s, a))``; below the root ``Q + c'·sqrt(ln(N(s) + 1) / (N(s, a) + 1))``
   with ``c' = c · inner_scale`` (0.2: deep trials mostly refine the best line) — every action there
   already has a Bellman Q. ``c`` is in units of the value scale (returns here lie in [0, 1]).
3. Outcomes are sampled with weight ``p_k / (1 + N(s'_k))`` (visits of the child) rather than
   ``p_k``: backups are exact expectations, so the sampling only decides where to look, and this
   sends trials to rare outcomes (a slip) once the likely ones have been looked at.
4. The trial also ends at a terminal outcome or at the horizon. The path is then backed up, deepest
   first: ``Q(s, a)`` recomputed from the current child values, ``V(s) = max_a Q(s, a)``.

Leaf estimates (``leaf``):

* ``"bound"`` (default) — ``h[t, s]``, the value of the all-outcomes determinization (the agent may
  pick every outcome): ``h[t, s] = max_a max_{k: p_k > 0} (r_k + γ·h[t+1, s'_k])``, an optimistic
  (admissible) estimate computed once per model from the tables, scaled by ``ρ(cell)``: the ratio
  ``V / h`` of the most recently expanded or backed-up node of the same cell at any step in this
  search (1 before any). ``h`` carries the dependence on t (move-count rewards, the step limit), ρ
  what the trials have learned about the cell's risks (transposition across steps). The ratio is
  used only where ``h > 0`` (returns here are non-negative). Building ``h`` is one backward pass
  over the tables, the cost of one exact value iteration; cheap on these maps, and the search never
  uses exact values (on a deterministic model ``h`` *is* exact, so there the search is exact at once).
* ``"discounted"`` (the best preset's) — ``d[t, s]``, the optimal ``leaf_gamma``-discounted value of the same
  finite-horizon problem (the real probabilities, rewards and step limit), by one backward pass over the
  tables, the cost of the bound. ``leaf_gamma`` is the search's own γ unless given: the leaf is then the exact
  value the backups compute, so a node starts at its final value, the first trial's root values are exact,
  and more iterations change no decision (the best preset: γ just below 1, ``PATIENT_GAMMA``). With another
  ``leaf_gamma`` the backups replace the leaf level by level, so a decision mixes values of two objectives
  until the trials have swept the graph (measured: at leaf 0.999 under γ = 1, 21 of 76 generated cells lost up
  to 0.5 % of the optimum from 100 to 1,000 iterations; docs/defaults.md).
* ``"rollout"`` — one rollout return (uniform, or ``rollout_policy`` with ``config.rollout="table"``).
* ``"zero"`` — 0.

Graph reuse (``reuse=True``, an option): the model does not change between the decisions of one
episode, and a node's value depends only on the model and its (cell, t), so the next decision of the
same episode (a later step, the same horizon) keeps the graph — values, counts and ratios — the
previous decisions built, and its trials start from what they learned (as AlphaGo keeps the subtree
of the move played). A decision at a step not after the previous one (a new episode) or with another
horizon starts afresh, so episodes stay independent and the same seeds give the same numbers. The
root's ``visits`` then count the earlier decisions' trials too.

Backups are exact given the children's values, so a node whose reachable sub-graph has been expanded
and swept by trials holds its exact finite-horizon γ-value (the tests check this near the step limit).
With the small default ``c`` UCB1 soon stops trying an action whose (optimistic) Q is below the best
one's, so such an action keeps an overestimate; a larger ``c`` makes every root value exact sooner.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agent.models.base import ParamError
from agent.models.tabular import TabularModel
from agent.search import kernel as K
from agent.search.leaves import backup, determinization_bound, discounted_values, unrolled_discounted_values
from agent.search.types import Budget, SearchConfig, SearchResult, now, refuse_guard, run_anytime

LEAF_BOUND = 0
LEAF_ROLLOUT = 1
LEAF_ZERO = 2
LEAF_DISCOUNTED = 3
_LEAF = {"bound": LEAF_BOUND, "rollout": LEAF_ROLLOUT, "zero": LEAF_ZERO, "discounted": LEAF_DISCOUNTED}
#: Accepted ``leaf`` values.
LEAVES = tuple(_LEAF)

_ROLL = {"uniform": K.ROLL_UNIFORM, "table": K.ROLL_TABLE}

#: Default UCB1 constant at the root, tuned on FrozenLake / Cliff Walking at 100 iterations (seeds 1-3).
DEFAULT_C = 0.1
#: Below the root the constant is ``c * INNER_SCALE``: deep trials mostly refine the best line.
INNER_SCALE = 0.2


@njit(cache=True, inline="always")
def _leaf_value(cell, t, horizon, epoch, bound, ratio, rstamp, leaf_mode, roll_mode, policy,
                probs, nxt, rbase, rstep, done, max_steps, gamma, fp, buf_s, buf_a, buf_b, counts):
    """The estimate a node (cell, t) starts with (see the module docstring)."""
    if t >= horizon:
        return 0.0
    if leaf_mode == LEAF_DISCOUNTED:
        return bound[t, cell]
    if leaf_mode == LEAF_BOUND:
        h = bound[t, cell]
        if h > 0.0 and rstamp[cell] == epoch and ratio[cell] < 1.0:
            return h * ratio[cell]
        return h
    if leaf_mode == LEAF_ROLLOUT:
        buf_s[0] = cell
        g, steps = K.rollout(K.KIND_TABULAR, fp, probs, nxt, rbase, rstep, done, buf_s, t, horizon - t,
                             max_steps, gamma, probs.shape[1], roll_mode, policy, buf_a, buf_b)
        counts[2] += steps
        return g
    return 0.0


@njit(cache=True)
def _q_value(cell, t, a, horizon, stride, epoch, stamp, vnode, bound, ratio, rstamp, leaf_mode, roll_mode,
             policy, probs, nxt, rbase, rstep, done, max_steps, gamma, fp, buf_s, buf_a, buf_b, counts):
    """Bellman backup ``Σ_k p_k (r_k + γ V(s'_k))`` of (cell, t, a); first-touched children get their leaf estimate."""
    total = 0.0
    for j in range(probs.shape[2]):
        p = probs[cell, a, j]
        if p == 0.0:
            continue
        r = rbase[cell, a, j] + rstep[cell, a, j] * (t + 1)
        v = 0.0
        if not done[cell, a, j] and t + 1 < horizon:
            c2 = nxt[cell, a, j]
            k2 = c2 * stride + t + 1
            if stamp[k2] != epoch:
                stamp[k2] = epoch
                vnode[k2] = _leaf_value(c2, t + 1, horizon, epoch, bound, ratio, rstamp, leaf_mode, roll_mode,
                                        policy, probs, nxt, rbase, rstep, done, max_steps, gamma, fp,
                                        buf_s, buf_a, buf_b, counts)
                counts[0] += 1
            v = vnode[k2]
        total += p * (r + gamma * v)
    return total


@njit(cache=True)
def _root_values(probs, nxt, rbase, rstep, done, leaf, t, horizon, gamma, out):
    """``out[cell, a]``: the backup of every (cell, t, a) from the leaf values of step t + 1, summed as
    :func:`_q_value` sums them (the values a seed-free search returns)."""
    for cell in range(probs.shape[0]):
        for a in range(probs.shape[1]):
            out[cell, a] = backup(probs, nxt, rbase, rstep, done, cell, a, t, horizon, gamma, leaf[t + 1])


@njit(cache=True, inline="always")
def _learn_ratio(cell, t, value, epoch, bound, ratio, rstamp):
    """Remember ``V / h`` of (cell, t) for the cell's other steps (bound leaves only, where h > 0)."""
    h = bound[t, cell]
    if h > 0.0 and value >= 0.0:
        ratio[cell] = value / h
        rstamp[cell] = epoch


@njit(cache=True, nogil=True)  # nogil: Zenoh callback threads keep running during a search
def run_trials(probs, nxt, rbase, rstep, done, q, n, nn, vnode, stamp, xstamp, ratio, rstamp, epoch, bound,
               counts, root_cell, t_root, n_iter, c, c_inner, gamma, max_depth, max_steps, leaf_mode, roll_mode, policy,
               path_key, path_cell, path_a, weights, fp, buf_s, buf_a, buf_b):
    """Run ``n_iter`` trials from ``(root_cell, t_root)`` (see the module docstring).

    Node arrays are indexed by ``key = cell * (max_steps + 1) + t``; ``stamp[key] == epoch`` marks the
    nodes with a value in this search, ``xstamp[key] == epoch`` the expanded ones (statistics valid).
    ``counts``: [0] nodes, [1] trials done, [2] model transitions sampled, [3] max trial depth.
    """
    n_actions = q.shape[1]
    n_out = probs.shape[2]
    stride = max_steps + 1
    horizon = min(max_steps, t_root + max_depth)
    is_bound = leaf_mode == LEAF_BOUND
    root_key = root_cell * stride + t_root
    for _ in range(n_iter):
        key = root_key
        cell = root_cell
        depth = 0
        # --- descend, expanding the first new node -------------------------------------------
        while True:
            t = t_root + depth
            if t >= horizon:
                break
            if xstamp[key] != epoch:
                xstamp[key] = epoch
                if stamp[key] != epoch:
                    stamp[key] = epoch
                    counts[0] += 1
                nn[key] = 0
                best = -np.inf
                for b in range(n_actions):
                    n[key, b] = 0
                    q[key, b] = _q_value(cell, t, b, horizon, stride, epoch, stamp, vnode, bound, ratio, rstamp,
                                         leaf_mode, roll_mode, policy, probs, nxt, rbase, rstep, done, max_steps,
                                         gamma, fp, buf_s, buf_a, buf_b, counts)
                    if q[key, b] > best:
                        best = q[key, b]
                vnode[key] = best
                if is_bound:
                    _learn_ratio(cell, t, best, epoch, bound, ratio, rstamp)
                if depth > 0:
                    break
            # action: the root tries every action once, then UCB1 on the Bellman Q
            a = 0
            untried = 0
            if depth == 0:
                for b in range(n_actions):
                    if n[key, b] == 0:
                        untried += 1
            if untried > 0:
                pick = np.random.randint(untried)
                for b in range(n_actions):
                    if n[key, b] == 0:
                        if pick == 0:
                            a = b
                            break
                        pick -= 1
            else:
                best_u = -np.inf
                if depth == 0:
                    cc, plus = c, 0.0
                else:
                    cc, plus = c_inner, 1.0
                log_n = np.log(nn[key] + plus)
                for b in range(n_actions):
                    u = q[key, b] + cc * np.sqrt(log_n / (n[key, b] + plus))
                    if u > best_u:
                        best_u = u
                        a = b
            # outcome: weight p_k / (1 + visits of the child)
            total_w = 0.0
            for j in range(n_out):
                w = probs[cell, a, j]
                if w > 0.0 and not done[cell, a, j] and t + 1 < horizon:
                    kj = nxt[cell, a, j] * stride + t + 1
                    if xstamp[kj] == epoch:
                        w = w / (1.0 + nn[kj])
                weights[j] = w
                total_w += w
            u = np.random.random() * total_w
            acc = 0.0
            k = 0
            for j in range(n_out):
                if weights[j] > 0.0:
                    k = j
                    acc += weights[j]
                    if acc > u:
                        break
            counts[2] += 1
            path_key[depth] = key
            path_cell[depth] = cell
            path_a[depth] = a
            depth += 1
            if done[cell, a, k] or t + 1 >= horizon:
                break
            cell = nxt[cell, a, k]
            key = cell * stride + t + 1
        if depth > counts[3]:
            counts[3] = depth
        # --- Bellman backups along the path, deepest first -----------------------------------
        for i in range(depth - 1, -1, -1):
            key = path_key[i]
            cell = path_cell[i]
            a = path_a[i]
            t = t_root + i
            q[key, a] = _q_value(cell, t, a, horizon, stride, epoch, stamp, vnode, bound, ratio, rstamp, leaf_mode,
                                 roll_mode, policy, probs, nxt, rbase, rstep, done, max_steps, gamma, fp,
                                 buf_s, buf_a, buf_b, counts)
            n[key, a] += 1
            nn[key] += 1
            best = -np.inf
            for b in range(n_actions):
                if q[key, b] > best:
                    best = q[key, b]
            vnode[key] = best
            if is_bound:
                _learn_ratio(cell, t, best, epoch, bound, ratio, rstamp)
        counts[1] += 1


class BellmanSearch:
    """DP-UCT-style search on a :class:`TabularModel`: UCB1 trials, full-expectation max backups.

    Same interface as :class:`agent.search.uct.UCTSearch`: ``.model``, ``.warm_up()`` and
    ``.search(state, t, budget, seed, deadline=None) -> SearchResult``, whose ``values`` are the
    root's Bellman Q (NaN for root actions no trial has taken yet) and ``visits`` the root's trial
    counts. From ``config`` it uses ``c``, ``gamma``, ``max_depth`` and ``rollout`` (``"table"``
    needs ``rollout_policy[cell, action]``; rollouts only run with ``leaf="rollout"``); ``share``
    and ``leaf`` of the config belong to UCT and are not used (nodes are always (cell, t)).
    ``reuse=True`` keeps the graph between the decisions of one episode (see the module docstring).
    """

    def __init__(self, model: TabularModel, config: SearchConfig | None = None, leaf: str = "bound",
                 rollout_policy: np.ndarray | None = None, inner_scale: float = INNER_SCALE,
                 reuse: bool = False, leaf_gamma: float | None = None) -> None:
        if not isinstance(model, TabularModel):
            raise TypeError(f"Bellman backups need a tabular model, not {type(model).__name__}")
        if leaf not in _LEAF:
            raise ValueError(f"leaf={leaf!r}; accepted: {', '.join(LEAVES)}")
        self.model = model
        self.config = config or SearchConfig(c=DEFAULT_C)
        self.leaf = leaf
        refuse_guard(self.config)
        if leaf_gamma is None:  # the search's own discount: the leaf is then the exact value the backups compute
            leaf_gamma = self.config.gamma
        if not 0.0 <= leaf_gamma <= 1.0:
            raise ParamError("leaf_gamma", f"{leaf_gamma!r} is outside the accepted range [0, 1]")
        self.leaf_gamma = float(leaf_gamma)
        self.inner_scale = float(inner_scale)
        self.reuse = bool(reuse)
        self._last = (-1, -1)  # (t, horizon) of the previous decision: graph reuse continues after it
        tb = model.tables
        self.tables = (np.ascontiguousarray(tb.probs, np.float64), np.ascontiguousarray(tb.nxt, np.int64),
                       np.ascontiguousarray(tb.rbase, np.float64), np.ascontiguousarray(tb.rstep, np.float64),
                       np.ascontiguousarray(tb.done, np.bool_))
        self.n_actions = model.n_actions
        self.max_steps = int(model.max_steps)
        if self.config.rollout == "table":
            if rollout_policy is None:
                raise ValueError("rollout='table' needs rollout_policy[cell, action]")
            self.policy = np.ascontiguousarray(rollout_policy, dtype=np.float64)
        else:
            self.policy = np.zeros((1, 1))
        self.bound = self._leaf_table(self.tables)
        self._bound_support = self.tables[0] > 0.0  # the outcomes the bound allows for
        n_keys = tb.n_cells * (self.max_steps + 1)
        self.q = np.zeros((n_keys, self.n_actions))
        self.n = np.zeros((n_keys, self.n_actions), np.int64)
        self.nn = np.zeros(n_keys, np.int64)
        self.vnode = np.zeros(n_keys)
        self.stamp = np.zeros(n_keys, np.int64)
        self.xstamp = np.zeros(n_keys, np.int64)
        self.ratio = np.ones(tb.n_cells)
        self.rstamp = np.zeros(tb.n_cells, np.int64)
        self.epoch = 0
        depth = min(self.config.max_depth, self.max_steps) + 1
        self.path_key = np.zeros(depth, np.int64)
        self.path_cell = np.zeros(depth, np.int64)
        self.path_a = np.zeros(depth, np.int64)
        self.weights = np.zeros(tb.probs.shape[2])
        self.bufs = (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))  # fp (unused), rollout buffers
        self.counts = np.zeros(4, np.int64)
        self._rate = 100_000.0  # trials/s estimate, refined by every timed search

    def fresh(self) -> BellmanSearch:
        """The same search without graph reuse: results that depend on their (state, step, seed) alone, as an
        α sweep needs."""
        return BellmanSearch(self.model, self.config, self.leaf, self.policy if self.config.rollout == "table"
                             else None, self.inner_scale, reuse=False, leaf_gamma=self.leaf_gamma)

    def new_episode(self) -> None:
        """The next search starts a fresh graph even at a later step than the last one (graph reuse continues
        only within one episode: a planner taken up in the middle of an episode must not reuse another's)."""
        self._last = (-1, -1)

    def seed_free(self, t: int, budget: Budget) -> bool:
        """Whether a search at step ``t`` within ``budget`` returns the same values whatever its seed and
        whatever its iteration budget of at least one trial per action: with the exact leaf
        (``"discounted"`` at the search's own γ) and a horizon that reaches the step limit, every node's
        value is the optimal discounted value whichever nodes the trials expand (to rounding; bit for bit on
        FrozenLake and the Cliff, tested), and one trial per action has every root action tried. An α sweep
        then searches each (state, step) once, with one trial per action."""
        return (self.leaf == "discounted" and self.leaf_gamma == self.config.gamma and self.config.rollout != "table"
                and t + self.config.max_depth >= self.max_steps and budget.ms is None
                and budget.iterations is not None and budget.iterations >= self.n_actions)

    def exact_values(self, t: int) -> np.ndarray:
        """``[cell, action]``: the values that a seed-free search (:meth:`seed_free`) at step ``t`` returns, for
        every cell at once."""
        out = np.empty((self.tables[0].shape[0], self.n_actions))
        _root_values(*self.tables, self.bound, int(t), self.max_steps, self.config.gamma, out)
        return out

    def _leaf_table(self, tables: tuple) -> np.ndarray:
        """The leaf estimates ``[t, cell]`` of the ``bound`` and ``discounted`` leaves (a dummy otherwise)."""
        if self.leaf == "bound":
            return determinization_bound(*tables, self.max_steps, self.config.gamma)
        if self.leaf == "discounted":
            step_cells = getattr(self.model, "step_cells", None)  # unrolled tables: only the diagonal is read
            if step_cells:
                return unrolled_discounted_values(*tables, self.max_steps, self.leaf_gamma, step_cells)
            return discounted_values(*tables, self.max_steps, self.leaf_gamma)
        return np.zeros((1, 1))

    @property
    def tree_bytes(self) -> int:
        """Bytes held by the node tables (the search's memory footprint; fixed, one slot per (cell, t))."""
        return sum(x.nbytes for x in (self.q, self.n, self.nn, self.vnode, self.stamp, self.xstamp, self.ratio,
                                      self.rstamp, self.bound))

    def _run(self, root_cell: int, t: int, n_iter: int) -> None:
        cfg = self.config
        run_trials(*self.tables, self.q, self.n, self.nn, self.vnode, self.stamp, self.xstamp, self.ratio,
                   self.rstamp, self.epoch, self.bound, self.counts, root_cell, t, n_iter, cfg.c,
                   cfg.c * self.inner_scale, cfg.gamma, cfg.max_depth, self.max_steps, _LEAF[self.leaf],
                   _ROLL[cfg.rollout], self.policy, self.path_key, self.path_cell, self.path_a, self.weights,
                   *self.bufs)

    def search(self, state, t: int, budget: Budget, seed: int, deadline: float | None = None) -> SearchResult:
        """Search from ``state`` (a :class:`~agent.models.tabular.TabularState`) at episode step ``t``.

        ``deadline`` (a ``perf_counter`` time) overrides the one derived from ``budget.ms``, so a
        caller can reserve part of its budget for its own work.
        """
        start = now()
        if deadline is None:
            deadline = budget.deadline(start)
        K.seed(int(seed) % (2**32))
        cell = int(state.cell)
        t = int(t)
        n_a = self.n_actions
        self.counts[:] = 0
        if t >= self.max_steps:  # the episode is over: nothing to plan
            return SearchResult(visits=np.zeros(n_a, np.int64), values=np.full(n_a, np.nan), iterations=0,
                                elapsed_ms=(now() - start) * 1000.0)
        horizon = min(self.max_steps, t + self.config.max_depth)
        last_t, last_horizon = self._last
        if not (self.reuse and t > last_t and horizon == last_horizon):
            self.epoch += 1  # invalidates every node and ratio of the previous search
        self._last = (t, horizon)
        root = cell * (self.max_steps + 1) + t
        limit = budget.iterations if budget.iterations is not None else 1 << 62
        if deadline == float("inf"):  # iterations alone: one kernel call runs them all
            self._run(cell, t, limit)
        else:
            self._rate = run_anytime(lambda n: self._run(cell, t, n), lambda: int(self.counts[1]), limit, deadline,
                                     self._rate)
        expanded = self.xstamp[root] == self.epoch
        visits = self.n[root].copy() if expanded else np.zeros(n_a, np.int64)
        values = np.where(visits > 0, self.q[root], np.nan)
        return SearchResult(visits=visits, values=values, iterations=int(self.counts[1]),
                            elapsed_ms=(now() - start) * 1000.0, model_steps=int(self.counts[2]),
                            nodes=int(self.counts[0]), max_depth=int(self.counts[3]),
                            extra={"backup": "bellman", "leaf": self.leaf})

    def warm_up(self) -> None:
        """Compile (or load from cache) and exercise the kernel so the first real decision is fast."""
        state = self.model.initial(np.random.default_rng(0))
        self.search(state, 0, Budget(iterations=64), seed=0)
        self._last = (-1, -1)  # the next search starts afresh: the warm-up's graph is no decision's

    def rebind(self, model: TabularModel, keep_graph: bool = False, exact: bool = False) -> None:
        """Search ``model`` from now on: the same cells, actions, outcomes and step limit, other probabilities.

        Cheaper than a new search when the parameters drift every step: the node arrays stay, and the
        leaf bound is recomputed only when an outcome became possible that the current bound did not allow
        for (a bound computed over more possible outcomes is still admissible, only looser); with ``exact``
        also when one became impossible, so that the search decides as a fresh one on ``model``.
        ``keep_graph=True`` keeps the previous decisions' graph (its values are the old model's: a warm start
        the trials correct); otherwise the next search starts afresh.
        """
        tb = model.tables
        if tb.probs.shape != self.tables[0].shape or int(model.max_steps) != self.max_steps:
            raise ValueError("rebind needs the same cells, actions, outcomes and step limit")
        self.model = model
        self.tables = (np.ascontiguousarray(tb.probs, np.float64), np.ascontiguousarray(tb.nxt, np.int64),
                       np.ascontiguousarray(tb.rbase, np.float64), np.ascontiguousarray(tb.rstep, np.float64),
                       np.ascontiguousarray(tb.done, np.bool_))
        possible = self.tables[0] > 0.0
        if self.leaf == "discounted":
            self.bound = self._leaf_table(self.tables)
        elif exact and self.leaf == "bound" and (possible != self._bound_support).any():
            self._bound_support = possible
            self.bound = determinization_bound(*self.tables, self.max_steps, self.config.gamma)
        elif self.leaf == "bound" and (possible & ~self._bound_support).any():
            self._bound_support = possible | self._bound_support
            probs = np.where(self._bound_support, 1.0, 0.0)  # only which outcomes are possible matters
            self.bound = determinization_bound(probs, *self.tables[1:], self.max_steps, self.config.gamma)
        if not keep_graph:
            self._last = (-1, -1)
