"""What the search's discount caps: why no γ = 0.99 search beats 0.8117 at FrozenLake p = 5/6 (docs/reproduction.md).

Prints, from the exact tables: the undiscounted value at FrozenLake p = 5/6 and 19/30 of (1) the stale
DDQN's greedy policy, (2) every policy that is optimal on the stationary lake (p = 1, γ = 0.99), and
(3) the policy that is optimal at the changed p for the search's discount γ ∈ {0.99, 0.999, 1}; and
(4) for the slippery Cliffs at γ = 0.99, as a share of the optimum.
Run (from the repository root): ``.venv/bin/python studies/gamma_ceiling.py > results/gamma_ceiling.log``.
"""

from __future__ import annotations

import itertools

import numpy as np

from agent.envs import make_model, make_params
from agent.experiments.evaluate import stale_q
from agent.models.tabular import TabularModel, TabularState
from agent.policies.optimal import q_values


def undiscounted_value(m: TabularModel, policy: np.ndarray) -> float:
    """Exact expected episode return of ``policy[t, cell]`` from the start (finite horizon, γ = 1)."""
    tb, cells = m.tables, np.arange(m.tables.n_cells)
    v = np.zeros(tb.n_cells)
    for t in range(m.max_steps - 1, -1, -1):
        a = policy[t]
        r = tb.rbase[cells, a] + tb.rstep[cells, a] * (t + 1)
        v = (tb.probs[cells, a] * (r + ~tb.done[cells, a] * v[tb.nxt[cells, a]])).sum(axis=1)
    return float(v[m.initial(None).cell])


def main() -> None:
    env = "frozenlake"
    stationary = make_model(env, make_params(env, {"p": "1"}))
    q = stale_q(env)
    n_cells, steps = stationary.tables.n_cells, stationary.max_steps
    ddqn = np.tile([int(np.argmax(q(TabularState(c, 0)))) for c in range(n_cells)], (steps, 1))
    # Stationary-optimal policies: enumerate the actions of the non-terminal cells (holes and goal do not matter).
    free = [c for c, ch in enumerate("".join(make_params(env, {}).desc)) if ch in "SF"]
    q1 = q_values(stationary.tables, steps)
    best1 = q1[0, stationary.initial(None).cell].max()
    stationary_optimal = []
    for acts in itertools.product(range(stationary.n_actions), repeat=len(free)):
        pol = np.zeros((steps, n_cells), np.int64)
        pol[:, free] = acts
        tb, cells, v = stationary.tables, np.arange(n_cells), np.zeros(n_cells)
        for t in range(steps - 1, -1, -1):  # its γ = 0.99 value on the stationary lake
            a = pol[t]
            r = tb.rbase[cells, a] + tb.rstep[cells, a] * (t + 1)
            v = (tb.probs[cells, a] * (r + 0.99 * ~tb.done[cells, a] * v[tb.nxt[cells, a]])).sum(axis=1)
        if v[stationary.initial(None).cell] > best1 - 1e-9:
            stationary_optimal.append(pol)
    for p in ("5/6", "19/30"):
        m = make_model(env, make_params(env, {"p": p}))
        vals = sorted(undiscounted_value(m, pol) for pol in stationary_optimal)
        print(f"p = {p}: stale DDQN greedy {undiscounted_value(m, ddqn):.4f}; the {len(vals)} stationary-optimal "
              f"policies {vals[0]:.4f} .. {vals[-1]:.4f}")
        for gamma in (0.99, 0.999, 1.0):
            pol = q_values(m.tables, m.max_steps, gamma).argmax(axis=2)
            print(f"  optimal at p = {p} for γ = {gamma:g}: undiscounted value {undiscounted_value(m, pol):.4f}")
    for p in ("0.1", "0.2", "0.3"):
        m = make_model("cliffwalking", make_params("cliffwalking", {"p": p}))
        best = undiscounted_value(m, q_values(m.tables, m.max_steps, 1.0).argmax(axis=2))
        v = undiscounted_value(m, q_values(m.tables, m.max_steps, 0.99).argmax(axis=2))
        print(f"cliffwalking p = {p}: optimal for γ = 0.99 {v:.4f}, {100 * v / best:.1f} % of the optimum {best:.4f}")


if __name__ == "__main__":
    main()
