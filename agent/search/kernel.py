"""Compiled (numba) UCT kernel for the models that have a compiled twin: CartPole and tabular MDPs.

The tree lives in preallocated arrays owned by :class:`agent.search.uct.UCTSearch`; the kernel runs
a given number of iterations and returns, so the caller can check its wall-clock deadline between
chunks (numba has no clock). Each iteration: select with the chosen rule down the tree, expand one
new node (closed loop: a chance outcome k of a (node, action) pair is its own child), evaluate the
leaf, back the discounted return up the path.

Swappable parts are small compiled functions selected by integer codes (numba cannot take Python
callables on the hot path): ``SEL_*`` selection rules, ``LEAF_*`` leaf evaluations, ``ROLL_*``
rollout policies. The plain-Python search in :mod:`agent.search.reference` accepts arbitrary
callables and is the readable reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_CARTPOLE = 0
KIND_TABULAR = 1

SEL_UCB1 = 0

LEAF_ROLLOUT = 0
LEAF_ZERO = 1

SHARE_NONE = 0  # closed-loop tree: every path to a chance outcome is its own node
SHARE_CELL_T = 1  # tabular: one node per (cell, step) — statistics shared by transpositions, acyclic
SHARE_CELL = 2  # tabular: one node per cell (the paper's tabular code); a graph with cycles

ROLL_UNIFORM = 0
ROLL_TABLE = 1  # tabular only: sample the rollout action from policy[cell, :]


@njit(cache=True)
def seed(value: int) -> None:
    """Seed the kernel's random stream (numba keeps its own, per thread)."""
    np.random.seed(value)


@njit(cache=True)
def start_search(value, root, t, node_state, node_t, node_term, node_reward, node_n, edge_n, edge_w, child,
                 counts):
    """Seed the stream and make ``root`` (a model state vector at step ``t``) the tree's only node."""
    np.random.seed(value)
    node_state[0, :] = root
    node_t[0] = t
    node_term[0] = False
    node_reward[0] = 0.0
    node_n[0] = 0
    edge_n[0, :] = 0
    edge_w[0, :] = 0.0
    child[0, :, :] = -1
    counts[0] = 1
    counts[1:] = 0


@njit(cache=True)
def root_stats(edge_n, edge_w):
    """The root's visits per action and mean return Ḡ (NaN where unvisited)."""
    n_actions = edge_n.shape[1]
    visits = edge_n[0].copy()
    values = np.full(n_actions, np.nan)
    for a in range(n_actions):
        if visits[a] > 0:
            values[a] = edge_w[0, a] / visits[a]
    return visits, values


@njit(cache=True, inline="always")
def cartpole_step(fp, s_in, a, s_out):
    """gymnasium CartPole Euler step, operation for operation; returns ``terminated``."""
    x = s_in[0]
    x_dot = s_in[1]
    theta = s_in[2]
    theta_dot = s_in[3]
    gravity = fp[0]
    masspole = fp[1]
    total_mass = fp[2]
    length = fp[3]
    polemass_length = fp[4]
    force_mag = fp[5]
    tau = fp[6]
    force = force_mag if a == 1 else -force_mag
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    x = x + tau * x_dot
    x_dot = x_dot + tau * xacc
    theta = theta + tau * theta_dot
    theta_dot = theta_dot + tau * thetaacc
    s_out[0] = x
    s_out[1] = x_dot
    s_out[2] = theta
    s_out[3] = theta_dot
    return x < -fp[7] or x > fp[7] or theta < -fp[8] or theta > fp[8]


@njit(cache=True, inline="always")
def model_step(kind, fp, probs, nxt, rbase, rstep, done, s_in, t, a, s_out):
    """One model transition from ``s_in`` at episode step ``t``: ``(reward, terminated, outcome)``."""
    if kind == KIND_CARTPOLE:
        term = cartpole_step(fp, s_in, a, s_out)
        return 1.0, term, 0
    cell = int(s_in[0])
    u = np.random.random()
    acc = 0.0
    k = 0  # gymnasium's argmax(cumsum > u) gives 0 when no slot exceeds u
    for j in range(probs.shape[2]):
        acc += probs[cell, a, j]
        if acc > u:
            k = j
            break
    s_out[0] = nxt[cell, a, k]
    return rbase[cell, a, k] + rstep[cell, a, k] * (t + 1), done[cell, a, k], k


@njit(cache=True, inline="always")
def rollout_action(roll_mode, policy, s, n_actions):
    if roll_mode == ROLL_TABLE:
        cell = int(s[0])
        u = np.random.random()
        acc = 0.0
        for j in range(n_actions):
            acc += policy[cell, j]
            if acc > u:
                return j
        return n_actions - 1
    return np.random.randint(n_actions)


@njit(cache=True)
def rollout(kind, fp, probs, nxt, rbase, rstep, done, s, t, depth_left, max_steps, gamma, n_actions,
            roll_mode, policy, buf_a, buf_b):
    """Discounted return of a rollout from ``s`` at step ``t``; returns ``(value, model_steps)``."""
    for i in range(s.shape[0]):
        buf_a[i] = s[i]
    g = 0.0
    disc = 1.0
    steps = 0
    cur = buf_a
    nxt_buf = buf_b
    for _ in range(depth_left):
        if t >= max_steps:
            break
        a = rollout_action(roll_mode, policy, cur, n_actions)
        r, term, _k = model_step(kind, fp, probs, nxt, rbase, rstep, done, cur, t, a, nxt_buf)
        steps += 1
        g += disc * r
        disc *= gamma
        t += 1
        tmp = cur
        cur = nxt_buf
        nxt_buf = tmp
        if term:
            break
    return g, steps


@njit(cache=True, inline="always")
def untried_action(node, edge_n, n_actions):
    """A uniformly random action of ``node`` not tried yet, or -1 when every action has been."""
    untried = 0
    for a in range(n_actions):
        if edge_n[node, a] == 0:
            untried += 1
    if untried > 0:
        pick = np.random.randint(untried)
        for a in range(n_actions):
            if edge_n[node, a] == 0:
                if pick == 0:
                    return a
                pick -= 1
    return -1


@njit(cache=True, inline="always")
def select_ucb1(node, node_n, edge_n, edge_w, c, n_actions):
    """UCB1 with untried actions first (a uniformly random one among them)."""
    first = untried_action(node, edge_n, n_actions)
    if first >= 0:
        return first
    log_n = math.log(node_n[node])
    best = 0
    best_u = -np.inf
    for a in range(n_actions):
        n = edge_n[node, a]
        u = edge_w[node, a] / n + c * math.sqrt(log_n / n)
        if u > best_u:
            best_u = u
            best = a
    return best


@njit(cache=True, nogil=True)  # nogil: Zenoh callback threads keep running during a search
def run_iterations(kind, fp, probs, nxt, rbase, rstep, done,
                   node_state, node_t, node_term, node_reward, node_n, edge_n, edge_w, child, counts,
                   n_iter, c, gamma, max_depth, max_steps, sel_mode, leaf_mode, roll_mode, policy,
                   path_nodes, path_actions, path_rewards, buf_s, buf_a, buf_b, share_mode, tt):
    """Run up to ``n_iter`` iterations on the tree; stops early when the node arrays are full.

    ``counts``: [0] nodes in use, [1] iterations done, [2] model steps taken, [3] max depth reached.
    ``tt`` maps a transposition key to its node (``share_mode`` != SHARE_NONE, tabular only).
    """
    n_actions = edge_n.shape[1]
    capacity = node_state.shape[0]
    stochastic = kind != KIND_CARTPOLE
    t_root = node_t[0]
    for _ in range(n_iter):
        if counts[0] >= capacity:
            break
        node = 0
        depth = 0
        leaf = 0.0
        while True:
            t = t_root + depth  # the episode step at this point of the path
            if node_term[node] or depth >= max_depth or t >= max_steps:
                break
            a = select_ucb1(node, node_n, edge_n, edge_w, c, n_actions)  # sel_mode 0 is the only rule yet
            cid = child[node, a, 0]
            if not stochastic and cid >= 0:  # deterministic model: reuse the stored transition
                path_nodes[depth] = node
                path_actions[depth] = a
                path_rewards[depth] = node_reward[cid]
                depth += 1
                node = cid
                continue
            r, term, k = model_step(kind, fp, probs, nxt, rbase, rstep, done, node_state[node], t, a, buf_s)
            counts[2] += 1
            path_nodes[depth] = node
            path_actions[depth] = a
            path_rewards[depth] = r
            depth += 1
            cid = child[node, a, k]
            if cid < 0 and share_mode != SHARE_NONE:
                key = int(buf_s[0]) if share_mode == SHARE_CELL else int(buf_s[0]) * (max_steps + 1) + t + 1
                cid = tt[key]
                if cid >= 0:
                    child[node, a, k] = cid
                else:
                    tt[key] = counts[0]
            if cid < 0:
                cid = counts[0]
                counts[0] += 1
                node_state[cid, :] = buf_s
                node_t[cid] = t + 1
                node_term[cid] = term
                node_reward[cid] = r
                node_n[cid] = 0
                edge_n[cid, :] = 0
                edge_w[cid, :] = 0.0
                child[cid, :, :] = -1
                child[node, a, k] = cid
                if not term and leaf_mode == LEAF_ROLLOUT and depth < max_depth:
                    leaf, steps = rollout(kind, fp, probs, nxt, rbase, rstep, done, buf_s, t + 1,
                                          max_depth - depth, max_steps, gamma, n_actions, roll_mode,
                                          policy, buf_a, buf_b)
                    counts[2] += steps
                break
            node = cid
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
