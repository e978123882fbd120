"""Compiled UCT over a :class:`~agent.models.compiled.Dynamics`: a model given as numba functions.

The model's ``step`` (and the stale Q's ``features``) are numba functions passed in as arguments, so
one kernel serves every such model at compiled speed (numba compiles it once per model per process:
functions passed as arguments are not in numba's on-disk cache).

Same tree layout and UCB1 selection as :mod:`agent.search.kernel`. A deterministic model reuses the
transition stored in the child (closed loop); a stochastic one re-simulates every step of the path
from the root (open loop: a node is an action sequence). Leaves:

* ``LEAF_ROLLOUT``: a rollout to the search depth (or the step limit, or termination);
* ``LEAF_ZERO``: no rollout;
* ``LEAF_BOOTSTRAP``: a rollout of ``roll_depth`` steps, then ``γ^d · max_a Q_stale(s_d, a)`` of the
  stale Q network (the DQN's exported weights) where the rollout did not terminate. The stale Q was
  trained with the search's discount and with truncation as non-termination, so the leaf and Q estimate
  the same discounted return. Without a network bound it is ``LEAF_ROLLOUT``.

Rollout actions: ``ROLL_UNIFORM``, or ``ROLL_GREEDY`` (ε-greedy on the stale Q: with probability ε a
uniform action, else its argmax).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agent.search.kernel import select_ucb1
from agent.search.mlp import best_value, greedy_action

LEAF_ROLLOUT = 0
LEAF_ZERO = 1
LEAF_BOOTSTRAP = 2

ROLL_UNIFORM = 0
ROLL_GREEDY = 1


@njit(cache=True, inline="always")
def _value(features, s, feat, q_flat, q_sizes):  # pragma: no cover (compiled)
    features(s, feat)
    return best_value(feat, q_flat, q_sizes)


@njit
def rollout(step, features, fp, s, t, depth_left, max_steps, gamma, n_actions, roll_mode, eps, boot,
            q_flat, q_sizes, buf_a, buf_b, feat):  # pragma: no cover (compiled)
    """Discounted return of a rollout from ``s`` at step ``t`` (bootstrapped by the stale Q where ``boot``):
    ``(value, model_steps)``."""
    for i in range(s.shape[0]):
        buf_a[i] = s[i]
    g = 0.0
    disc = 1.0
    steps = 0
    cur = buf_a
    nxt = buf_b
    term = False
    for _ in range(depth_left):
        if t >= max_steps:
            break
        if roll_mode == ROLL_GREEDY and np.random.random() >= eps:
            features(cur, feat)
            a = greedy_action(feat, q_flat, q_sizes)
        else:
            a = np.random.randint(n_actions)
        r, term = step(fp, cur, a, nxt)
        steps += 1
        g += disc * r
        disc *= gamma
        t += 1
        tmp = cur
        cur = nxt
        nxt = tmp
        if term:
            break
    if boot and not term:
        g += disc * _value(features, cur, feat, q_flat, q_sizes)
    return g, steps


@njit(nogil=True)  # nogil: Zenoh callback threads keep running during a search
def run_iterations(step, features, fp, deterministic, node_state, node_t, node_term, node_reward, node_n, edge_n,
                   edge_w, child, counts, n_iter, c, gamma, max_depth, tree_depth, max_steps, leaf_mode, roll_depth,
                   roll_mode, eps, has_q, q_flat, q_sizes, path_nodes, path_actions, path_rewards, cur, buf_s, buf_a,
                   buf_b, feat):  # pragma: no cover (compiled)
    """Run up to ``n_iter`` iterations; stops early when the node arrays are full.

    ``counts``: [0] nodes in use, [1] iterations done, [2] model steps taken, [3] max depth reached.
    ``child[node, action]``: the child node (-1: not expanded).
    """
    n_actions = edge_n.shape[1]
    capacity = node_state.shape[0]
    boot = has_q and leaf_mode == LEAF_BOOTSTRAP
    t_root = node_t[0]
    for _ in range(n_iter):
        if counts[0] >= capacity:
            break
        node = 0
        depth = 0
        leaf = 0.0
        cur[:] = node_state[0]
        while True:
            t = t_root + depth
            if node_term[node]:
                break
            if depth >= max_depth or t >= max_steps:
                if boot:
                    leaf = _value(features, cur, feat, q_flat, q_sizes)
                break
            if depth >= tree_depth:  # the tree stops growing here: the leaf is evaluated again
                if leaf_mode != LEAF_ZERO:
                    span = max_depth - depth
                    if boot and roll_depth < span:
                        span = roll_depth
                    leaf, steps = rollout(step, features, fp, cur, t, span, max_steps, gamma, n_actions, roll_mode,
                                          eps, boot, q_flat, q_sizes, buf_a, buf_b, feat)
                    counts[2] += steps
                break
            a = select_ucb1(node, node_n, edge_n, edge_w, c, n_actions)
            cid = child[node, a]
            path_nodes[depth] = node
            path_actions[depth] = a
            if deterministic and cid >= 0:  # reuse the stored transition
                path_rewards[depth] = node_reward[cid]
                cur[:] = node_state[cid]
                depth += 1
                node = cid
                continue
            r, term = step(fp, cur, a, buf_s)
            counts[2] += 1
            path_rewards[depth] = r
            depth += 1
            cur[:] = buf_s
            if cid >= 0:  # open loop: the action sequence's node, this draw's state
                node = cid
                if term:
                    break
                continue
            cid = counts[0]
            counts[0] += 1
            node_state[cid, :] = buf_s
            node_t[cid] = t + 1
            node_term[cid] = term and deterministic  # open loop: termination is this draw's
            node_reward[cid] = r
            node_n[cid] = 0
            edge_n[cid, :] = 0
            edge_w[cid, :] = 0.0
            child[cid, :] = -1
            child[node, a] = cid
            if not term and leaf_mode != LEAF_ZERO and depth < max_depth:
                span = max_depth - depth
                if boot and roll_depth < span:
                    span = roll_depth
                leaf, steps = rollout(step, features, fp, buf_s, t + 1, span, max_steps, gamma, n_actions,
                                      roll_mode, eps, boot, q_flat, q_sizes, buf_a, buf_b, feat)
                counts[2] += steps
            elif not term and boot:
                leaf = _value(features, buf_s, feat, q_flat, q_sizes)
            break
        if depth > counts[3]:
            counts[3] = depth
        g = leaf
        for i in range(depth - 1, -1, -1):
            g = path_rewards[i] + gamma * g
            n = path_nodes[i]
            a = path_actions[i]
            node_n[n] += 1
            edge_n[n, a] += 1
            edge_w[n, a] += g
        counts[1] += 1


@njit(cache=True)
def start_search(value, root, t, node_state, node_t, node_term, node_reward, node_n, edge_n, edge_w, child,
                 counts):  # pragma: no cover (compiled)
    """Seed the stream and make ``root`` at step ``t`` the tree's only node."""
    np.random.seed(value)
    node_state[0, :] = root
    node_t[0] = t
    node_term[0] = False
    node_reward[0] = 0.0
    node_n[0] = 0
    edge_n[0, :] = 0
    edge_w[0, :] = 0.0
    child[0, :] = -1
    counts[0] = 1
    counts[1:] = 0
