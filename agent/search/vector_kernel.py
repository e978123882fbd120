"""Compiled UCT over a :class:`~agent.models.compiled.Dynamics`: a model given as numba functions.

The model's ``step`` (and the stale Q's ``features``) are numba functions passed in as arguments, so
one kernel serves every such model at compiled speed. numba does not keep a function compiled for function
arguments in its disk cache, so :mod:`agent.search.specialized` writes this module again per model with the two
as globals, which it does keep; this generic form serves models whose functions are not importable.

Same tree layout as :mod:`agent.search.kernel`; selection is UCB1, on the means as they are or scaled to
[0, 1] by the tree's lowest and highest edge mean (or the node's own children's), so that ``c`` does not
depend on the scale of the rewards. A deterministic model reuses the transition stored in the child (closed
loop); a stochastic one re-simulates every step of the path from the root (open loop: a node is an action
sequence). An edge holds its action for ``repeat`` steps. Leaves:

* ``LEAF_ROLLOUT``: a rollout to the search depth (or the step limit, or termination);
* ``LEAF_ZERO``: no rollout;
* ``LEAF_BOOTSTRAP``: a rollout of ``roll_depth`` steps, then ``γ^d · max_a Q_stale(s_d, a)`` of the
  stale Q network (the DQN's exported weights) where the rollout did not terminate. The stale Q was
  trained with the search's discount and with truncation as non-termination, so the leaf and Q estimate
  the same discounted return. Without a network bound it is ``LEAF_ROLLOUT``.

Rollout actions: ``ROLL_UNIFORM``, or ``ROLL_GREEDY`` (ε-greedy on the stale Q: with probability ε a
uniform action, else its argmax); ``ROLL_REACH`` values a leaf by the better of a uniform rollout and the stale
policy's greedy one where that one terminates (:func:`leaf_value`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agent.search.kernel import untried_action
from agent.search.mlp import best_value, greedy_action

LEAF_ROLLOUT = 0
LEAF_ZERO = 1
LEAF_BOOTSTRAP = 2

ROLL_UNIFORM = 0
ROLL_GREEDY = 1
ROLL_REACH = 2


@njit(cache=True, inline="always")
def select(node, node_n, edge_n, edge_w, c, n_actions, lo, hi):  # pragma: no cover (compiled)
    """UCB1 with untried actions first (a uniformly random one among them); the means are scaled to [0, 1]
    by ``lo`` and ``hi`` (the tree's lowest and highest edge mean so far; ``lo`` = +inf: the node's own
    children's), and used as they are where ``lo`` >= ``hi``."""
    first = untried_action(node, edge_n, n_actions)
    if first >= 0:
        return first
    if lo == np.inf:  # scaled by the node's own children: their lowest and highest mean
        hi = -np.inf
        for a in range(n_actions):
            m = edge_w[node, a] / edge_n[node, a]
            lo = min(lo, m)
            hi = max(hi, m)
    scale = 1.0 / (hi - lo) if hi > lo else 1.0
    base = lo if hi > lo else 0.0
    log_n = np.log(node_n[node])
    best = 0
    best_u = -np.inf
    for a in range(n_actions):
        n = edge_n[node, a]
        u = (edge_w[node, a] / n - base) * scale + c * np.sqrt(log_n / n)
        if u > best_u:
            best_u = u
            best = a
    return best


@njit(cache=True, inline="always")
def _value(features, s, feat, q_flat, q_sizes):  # pragma: no cover (compiled)
    features(s, feat)
    return best_value(feat, q_flat, q_sizes)


@njit(inline="always")
def macro(step, fp, s, a, out, tmp, repeat, gamma, t, max_steps):  # pragma: no cover (compiled)
    """Action ``a`` from ``s`` for ``repeat`` steps (fewer at termination or the step limit) into ``out``:
    ``(discounted reward, terminated, steps)``."""
    r, term = step(fp, s, a, out)
    g = r
    disc = gamma
    n = 1
    while n < repeat and not term and t + n < max_steps:
        for i in range(s.shape[0]):
            tmp[i] = out[i]
        r, term = step(fp, tmp, a, out)
        g += disc * r
        disc *= gamma
        n += 1
    return g, term, n


@njit
def rollout(step, features, fp, s, t, depth_left, max_steps, gamma, n_actions, roll_mode, eps, boot,
            q_flat, q_sizes, buf_a, buf_b, tmp, feat, repeat, rec, rec_off):  # pragma: no cover (compiled)
    """Discounted return of a rollout of at most ``depth_left`` steps from ``s`` at step ``t``, an action
    held for ``repeat`` steps at a time (bootstrapped by the stale Q where ``boot``): ``(value, steps, whether
    it ended in termination)``. Where ``rec`` is not empty, step ``k``'s action is written to
    ``rec[rec_off + k]``."""
    for i in range(s.shape[0]):
        buf_a[i] = s[i]
    g = 0.0
    disc = 1.0
    steps = 0
    cur = buf_a
    nxt = buf_b
    term = False
    while steps < depth_left and t < max_steps:
        if roll_mode == ROLL_GREEDY and np.random.random() >= eps:
            features(cur, feat)
            a = greedy_action(feat, q_flat, q_sizes)
        else:
            a = np.random.randint(n_actions)
        r, term, n = macro(step, fp, cur, a, nxt, tmp, min(repeat, depth_left - steps), gamma, t, max_steps)
        if rec.shape[0] > 0:
            for j in range(n):
                rec[rec_off + steps + j] = a
        steps += n
        g += disc * r
        disc *= gamma**n
        t += n
        swap = cur
        cur = nxt
        nxt = swap
        if term:
            break
    if boot and not term:
        g += disc * _value(features, cur, feat, q_flat, q_sizes)
    return g, steps, term


@njit(cache=True, inline="always")
def leaf_value(step, features, fp, s, t, span, reach_span, max_steps, gamma, n_actions, roll_mode, eps, boot, q_flat,
               q_sizes, buf_a, buf_b, tmp, feat, repeat, roll_repeat, node_leaf, node,
               keep_leaf, rec, rec_off):  # pragma: no cover (compiled)
    """The rollout value of ``node`` (state ``s`` at step ``t``), ``(value, model steps)``; kept in
    ``node_leaf`` where ``keep_leaf`` (a rollout that is a function of its start), and then taken from it.

    ``ROLL_REACH``: the better of a uniform rollout of ``span`` steps (``repeat`` an action) bootstrapped by the
    stale Q and, where the stale policy's greedy rollout (``roll_repeat`` steps an action, at most ``reach_span``
    steps) ends in termination, that rollout's return; the greedy part is the one kept (-inf: it did not
    terminate). Other rollouts hold an action ``roll_repeat`` steps and write their actions to ``rec`` (as
    :func:`rollout` does)."""
    if roll_mode == ROLL_REACH:
        steps = 0
        g = node_leaf[node]
        if np.isnan(g):
            g, steps, term = rollout(step, features, fp, s, t, reach_span, max_steps, gamma, n_actions, ROLL_GREEDY,
                                     0.0, False, q_flat, q_sizes, buf_a, buf_b, tmp, feat, roll_repeat, rec[:0], 0)
            if not term:
                g = -np.inf
            if keep_leaf:
                node_leaf[node] = g
        u, n, _ = rollout(step, features, fp, s, t, span, max_steps, gamma, n_actions, ROLL_UNIFORM, 1.0, boot,
                          q_flat, q_sizes, buf_a, buf_b, tmp, feat, repeat, rec[:0], 0)
        return max(g, u), steps + n
    if keep_leaf and not np.isnan(node_leaf[node]):
        return node_leaf[node], 0
    g, steps, _ = rollout(step, features, fp, s, t, span, max_steps, gamma, n_actions, roll_mode, eps, boot, q_flat,
                          q_sizes, buf_a, buf_b, tmp, feat, roll_repeat, rec, rec_off)
    if keep_leaf:
        node_leaf[node] = g
    return g, steps


@njit(nogil=True)
def plan_return(step, features, fp, s, t, max_steps, gamma, q_flat, q_sizes, plan, n_fixed, buf_a, buf_b,
                feat, complete):  # pragma: no cover (compiled)
    """The discounted return of ``plan[:n_fixed]`` played from ``s`` at step ``t`` on a deterministic model, then,
    where ``complete``, the stale policy π (greedy on the stale Q), one step an action, to termination or the step
    limit; π's actions are written into ``plan`` after the fixed ones. Returns ``(return, length of the plan
    played)``."""
    for i in range(s.shape[0]):
        buf_a[i] = s[i]
    cur = buf_a
    nxt = buf_b
    g = 0.0
    disc = 1.0
    k = 0
    while t + k < max_steps and (complete or k < n_fixed):
        if k < n_fixed:
            a = plan[k]
        else:
            features(cur, feat)
            a = greedy_action(feat, q_flat, q_sizes)
            plan[k] = a
        r, term = step(fp, cur, a, nxt)
        g += disc * r
        disc *= gamma
        k += 1
        swap = cur
        cur = nxt
        nxt = swap
        if term:
            break
    return g, k


@njit(inline="always")
def tree_plan(a_star, repeat, edge_n, edge_w, child, plan, limit):  # pragma: no cover (compiled)
    """Writes into ``plan`` the steps of ``a_star`` held ``repeat`` steps, then the tree's best edge (highest mean)
    below it, level by level, each held likewise (at most ``limit`` steps); returns how many it wrote."""
    k = 0
    a = a_star
    node = 0
    while a >= 0:
        for _ in range(repeat):
            if k < limit:
                plan[k] = a
                k += 1
        node = child[node, a]
        a = -1
        if node < 0:
            break
        best = -np.inf
        for b in range(edge_n.shape[1]):
            if edge_n[node, b] > 0 and edge_w[node, b] / edge_n[node, b] > best:
                best = edge_w[node, b] / edge_n[node, b]
                a = b
    return k


@njit(nogil=True)
def fortify(step, features, fp, s, t, max_steps, gamma, q_flat, q_sizes, a_star, repeat, edge_n, edge_w, child, plan,
            n_kept, cand, buf_a, buf_b, feat):  # pragma: no cover (compiled)
    """A fortified rollout's choice at ``s`` (step ``t``) on a deterministic model, after a search.

    The incumbent is ``plan[:n_kept]`` (what is left of the plan followed so far; 0: none), completed by the stale
    policy π; the candidate is the search's ``a_star`` and the tree's best path below it (:func:`tree_plan`),
    completed by π into ``cand``. Both are simulated from ``s``; the candidate is taken where it returns at least as
    much. Returns ``(whether the candidate was taken, that plan's length)``: the plan then followed is ``cand`` or
    ``plan``. Each step's plan returns at least what the last one had left, so the episode does at least what π
    alone would (on an exact model)."""
    inc_g, inc_n = plan_return(step, features, fp, s, t, max_steps, gamma, q_flat, q_sizes, plan, n_kept, buf_a, buf_b,
                               feat, True)
    k = tree_plan(a_star, repeat, edge_n, edge_w, child, cand, max_steps - t)
    cand_g, cand_n = plan_return(step, features, fp, s, t, max_steps, gamma, q_flat, q_sizes, cand, k, buf_a, buf_b,
                                 feat, True)
    if cand_g >= inc_g - 1e-9 * (1.0 + abs(inc_g)):
        return True, cand_n
    return False, inc_n


@njit(nogil=True)  # nogil: Zenoh callback threads keep running during a search
def run_iterations(step, features, fp, deterministic, node_state, node_t, node_term, node_reward, node_n, edge_n,
                   edge_w, child, node_leaf, counts, n_iter, c, gamma, max_depth, tree_depth, max_steps, leaf_mode,
                   roll_depth, roll_mode, eps, has_q, q_flat, q_sizes, path_nodes, path_actions, path_rewards,
                   path_disc, cur, buf_s, buf_a, buf_b, tmp, feat, repeat, roll_repeat, normalized,
                   bounds, traj, best_plan, best):  # pragma: no cover (compiled)
    """Run up to ``n_iter`` iterations; stops early when the node arrays are full.

    An edge holds its action for ``repeat`` steps, a rollout's for ``roll_repeat``. ``max_depth`` counts steps (tree
    and rollout), ``tree_depth`` edges. ``normalized``: 0 UCB1 on the means as they are, 1 scaled by the tree's
    lowest and highest edge mean (kept in ``bounds``, [lo, hi], reset by :func:`start_search`), 2 by each node's
    children's. ``counts``: [0] nodes in use, [1] iterations done, [2] model steps taken, [3] max tree depth reached
    (edges). ``child[node, action]``: the child node (-1: not expanded). ``node_leaf[node]``: the node's rollout
    value, kept where a rollout is a function of its start (a deterministic model, ε = 0 greedy rollouts), so a node
    at the tree's last level is rolled out once (NaN: not yet).

    Where ``traj`` is not empty (a deterministic model searched without a stale Q), each iteration's actions, step
    by step from the root (its tree path's, then its rollout's), are written to ``traj``; the iteration whose root
    return is the highest so far (strictly) is copied to ``best_plan``, its return and length kept in ``best``
    ([return, steps]; reset by :func:`start_search`): a plan that returns exactly that on the model.
    """
    n_actions = edge_n.shape[1]
    capacity = node_state.shape[0]
    boot = has_q and leaf_mode == LEAF_BOOTSTRAP
    keep_leaf = deterministic and ((roll_mode == ROLL_GREEDY and eps <= 0.0) or roll_mode == ROLL_REACH)
    t_root = node_t[0]
    record = traj.shape[0] > 0
    for _ in range(n_iter):
        if counts[0] >= capacity:
            break
        node = 0
        depth = 0
        t = t_root
        leaf = 0.0
        length = 0
        cur[:] = node_state[0]
        while True:
            if node_term[node]:
                break
            if t - t_root >= max_depth or t >= max_steps:
                if boot:
                    leaf = _value(features, cur, feat, q_flat, q_sizes)
                break
            span = max_depth - (t - t_root)
            if boot and roll_depth < span:
                span = roll_depth
            if depth >= tree_depth:  # the tree stops growing here: the leaf is evaluated again
                if leaf_mode != LEAF_ZERO:
                    leaf, steps = leaf_value(step, features, fp, cur, t, span, max_depth - (t - t_root), max_steps,
                                             gamma, n_actions, roll_mode, eps, boot, q_flat, q_sizes, buf_a, buf_b,
                                             tmp, feat, repeat, roll_repeat, node_leaf, node, keep_leaf, traj,
                                             t - t_root)
                    counts[2] += steps
                    length = steps
                break
            if normalized == 2:
                a = select(node, node_n, edge_n, edge_w, c, n_actions, np.inf, -np.inf)
            elif normalized == 1:
                a = select(node, node_n, edge_n, edge_w, c, n_actions, bounds[0], bounds[1])
            else:
                a = select(node, node_n, edge_n, edge_w, c, n_actions, 0.0, 0.0)
            cid = child[node, a]
            path_nodes[depth] = node
            path_actions[depth] = a
            if deterministic and cid >= 0:  # reuse the stored transition
                n = node_t[cid] - t
                if record:
                    traj[t - t_root:t - t_root + n] = a
                path_rewards[depth] = node_reward[cid]
                path_disc[depth] = gamma**n
                cur[:] = node_state[cid]
                depth += 1
                t += n
                node = cid
                continue
            r, term, n = macro(step, fp, cur, a, buf_s, tmp, repeat, gamma, t, max_steps)
            counts[2] += n
            if record:
                traj[t - t_root:t - t_root + n] = a
            path_rewards[depth] = r
            path_disc[depth] = gamma**n
            depth += 1
            t += n
            cur[:] = buf_s
            if cid >= 0:  # open loop: the action sequence's node, this draw's state
                node = cid
                if term:
                    break
                continue
            cid = counts[0]
            counts[0] += 1
            node_state[cid, :] = buf_s
            node_t[cid] = t
            node_term[cid] = term and deterministic  # open loop: termination is this draw's
            node_reward[cid] = r
            node_n[cid] = 0
            edge_n[cid, :] = 0
            edge_w[cid, :] = 0.0
            child[cid, :] = -1
            child[node, a] = cid
            node_leaf[cid] = np.nan
            left = max_depth - (t - t_root)
            if not term and leaf_mode != LEAF_ZERO and left > 0 and t < max_steps:
                span = left if not boot or roll_depth >= left else roll_depth
                leaf, steps = leaf_value(step, features, fp, buf_s, t, span, left, max_steps, gamma, n_actions,
                                         roll_mode, eps, boot, q_flat, q_sizes, buf_a, buf_b, tmp, feat, repeat,
                                         roll_repeat, node_leaf, cid, keep_leaf, traj, t - t_root)
                counts[2] += steps
                length = steps
            elif not term and boot:
                leaf = _value(features, buf_s, feat, q_flat, q_sizes)
            break
        if depth > counts[3]:
            counts[3] = depth
        g = leaf
        for i in range(depth - 1, -1, -1):
            g = path_rewards[i] + path_disc[i] * g
            n = path_nodes[i]
            a = path_actions[i]
            node_n[n] += 1
            edge_n[n, a] += 1
            edge_w[n, a] += g
            mean = edge_w[n, a] / edge_n[n, a]
            if mean < bounds[0]:
                bounds[0] = mean
            if mean > bounds[1]:
                bounds[1] = mean
        if record and g > best[0]:
            length += t - t_root
            best_plan[:length] = traj[:length]
            best[0] = g
            best[1] = length
        counts[1] += 1


@njit(cache=True)
def start_search(value, root, t, node_state, node_t, node_term, node_reward, node_n, edge_n, edge_w, child,
                 node_leaf, counts, bounds, best):  # pragma: no cover (compiled)
    """Seed the stream and make ``root`` at step ``t`` the tree's only node (and no best plan yet)."""
    np.random.seed(value)
    node_state[0, :] = root
    node_t[0] = t
    node_term[0] = False
    node_reward[0] = 0.0
    node_n[0] = 0
    edge_n[0, :] = 0
    edge_w[0, :] = 0.0
    child[0, :] = -1
    node_leaf[0] = np.nan
    counts[0] = 1
    counts[1:] = 0
    bounds[0] = np.inf
    bounds[1] = -np.inf
    best[0] = -np.inf
    best[1] = 0
