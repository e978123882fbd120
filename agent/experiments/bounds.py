"""``pamcts bounds``: the paper's theory (Theorem 1, Corollaries 2.1–2.3) against the exact numbers.

For the change from the stationary environment P_0 to P_t (tabular envs), with exact value
iteration (γ = 0.99, the episode's own horizon, Q at step 0):

* η = max over (s, a) of Σ_s' |P_t(s'|s,a) − P_0(s'|s,a)|, R = max |r|,
* Theorem 1's bound ε = γ·η·R / (1 − γ)², and the actual max |Q*_0 − Q*_t|,
* ψ_0(s) (gap between the best and second-best Q*_0 action) and ψ_t(s),
* for a given δ (the error of the MCTS estimates), the α interval of Corollary 2.3 as the paper
  states it, the interval that the same argument gives when Corollary 2.1 is used in the direction a
  sufficient condition needs (ψ_t ≥ ψ_0 − 2ε, so αε + (1−α)δ ≤ ψ_0/2 − ε), and the interval of
  Theorem 2 with the true ψ_t and the actual ε: αε + (1−α)δ ≤ ψ_t/2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agent.envs import default_params, make_model, make_params
from agent.envs import get as get_env
from agent.models import GAMMA, ParamError
from agent.policies.optimal import q_values


def alpha_interval(eps: float, delta: float, rhs: float) -> tuple[float, float] | None:
    """The α in [0, 1] with α·ε + (1−α)·δ ≤ rhs, as an interval (None when empty)."""
    slope = eps - delta
    if abs(slope) < 1e-15:
        return (0.0, 1.0) if delta <= rhs else None
    bound = (rhs - delta) / slope
    lo, hi = (0.0, min(1.0, bound)) if slope > 0 else (max(0.0, bound), 1.0)
    return (lo, hi) if lo <= hi else None


def paper_interval(eps: float, delta: float, psi0: float) -> tuple[float, float] | None:
    """Corollary 2.3 exactly as printed, intersected with [0, 1]."""
    if eps == delta:
        return None
    a, b = -delta / (eps - delta), psi0 / (2 * (eps - delta)) + 1
    lo, hi = (a, b) if eps > delta else (b, a)
    lo, hi = max(lo, 0.0), min(hi, 1.0)
    return (lo, hi) if lo <= hi else None


def _dist(tables, s: int, a: int) -> dict[int, float]:
    return {n: v[0] for n, v in tables.distribution(s, a).items()}


def bounds(env: str, sets: dict[str, str], delta: float = 0.01, gamma: float = GAMMA) -> dict[str, Any]:
    """All the numbers of the module docstring, as one dict (per-state rows under ``states``)."""
    if not get_env(env).tabular:
        raise ParamError("env", f"bounds needs a tabular environment (one with transition tables), not {env}")
    if not (math.isfinite(delta) and delta >= 0):
        raise ParamError("delta", f"{delta!r} is outside the accepted range [0, inf)")
    m0 = make_model(env, default_params(env))
    mt = make_model(env, make_params(env, sets))
    t0, tt = m0.tables, mt.tables
    live = [s for s in range(t0.n_cells) if not t0.done[s, 0].all() or t0.nxt[s, 0, 0] != s]
    eta = 0.0
    for s in live:
        for a in range(t0.n_actions):
            d0, d1 = _dist(t0, s, a), _dist(tt, s, a)
            eta = max(eta, sum(abs(d1.get(n, 0.0) - d0.get(n, 0.0)) for n in set(d0) | set(d1)))
    moves = np.arange(1, m0.max_steps + 1)
    r_max = float(max(np.abs(t0.rbase[..., None] + t0.rstep[..., None] * moves).max(),
                      np.abs(tt.rbase[..., None] + tt.rstep[..., None] * moves).max()))
    eps = gamma * eta * r_max / (1 - gamma) ** 2
    q0 = q_values(t0, m0.max_steps, gamma)[0]
    qt = q_values(tt, mt.max_steps, gamma)[0]
    actual = float(np.abs(q0[live] - qt[live]).max())
    rows = []
    for s in live:
        s0, st = np.sort(q0[s])[::-1], np.sort(qt[s])[::-1]
        psi0, psit = float(s0[0] - s0[1]), float(st[0] - st[1])
        rows.append({
            "state": s,
            "psi_0": psi0,
            "psi_t": psit,
            "best_0": int(np.argmax(q0[s])),
            "best_t": int(np.argmax(qt[s])),
            "alpha_paper": paper_interval(eps, delta, psi0),
            "alpha_sufficient": alpha_interval(eps, delta, psi0 / 2 - eps),
            "alpha_exact": alpha_interval(actual, delta, psit / 2),
        })
    return {"env": env, "params": mt.params.to_dict(), "gamma": gamma, "delta": delta, "eta": eta, "R": r_max,
            "epsilon_bound": eps, "max_abs_q_diff": actual, "bound_over_actual": eps / actual if actual else None,
            "states": rows}


def format_bounds(res: dict[str, Any]) -> str:
    """A human-readable report of :func:`bounds`."""

    def iv(x: tuple[float, float] | None) -> str:
        return "empty" if x is None else f"[{x[0]:.3f}, {x[1]:.3f}]"

    lines = [
        f"{res['env']} {res['params']}  (γ = {res['gamma']}, δ = {res['delta']})",
        f"η = {res['eta']:.4f}   R = {res['R']:.3f}",
        f"Theorem 1: ε = γηR/(1−γ)² = {res['epsilon_bound']:.4g}   actual max |Q*_0 − Q*_t| = "
        f"{res['max_abs_q_diff']:.4g}" + (f"   (bound / actual = {res['bound_over_actual']:.3g})"
                                           if res["bound_over_actual"] else ""),
        f"{'state':>5} {'ψ_0':>8} {'ψ_t':>8} {'a*_0':>4} {'a*_t':>4}  {'α (Cor. 2.3 as printed)':>24} "
        f"{'α (sufficient, ψ_t ≥ ψ_0−2ε)':>29} {'α (Thm 2, true ψ_t, ε)':>24}",
    ]
    for r in res["states"]:
        lines.append(f"{r['state']:>5} {r['psi_0']:>8.4f} {r['psi_t']:>8.4f} {r['best_0']:>4} {r['best_t']:>4}  "
                     f"{iv(r['alpha_paper']):>24} {iv(r['alpha_sufficient']):>29} {iv(r['alpha_exact']):>24}")
    return "\n".join(lines)
