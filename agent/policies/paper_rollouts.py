"""The rollout policies the paper's public code actually used on its tabular environments.

The paper calls its leaf rollouts random, and its code names the function ``random_policy``, but on
FrozenLake and Cliff Walking that function is a hand-written per-cell policy, not a uniform one:

* **FrozenLake** (3x3 ``SHF / FFF / HFG``): cell 0 LEFT, 2 RIGHT, 3 UP, 4 DOWN, 7 RIGHT, and cell 5
  RIGHT / UP / LEFT / DOWN with probabilities 0.33 / 0.17 / 0.25 / 0.25 (holes and the goal end the
  episode and have no action).
* **Cliff Walking**: the stationary shortest path — UP at the start (36), RIGHT along the row above
  the cliff (24..34), DOWN at 35 — and RIGHT everywhere else. The code has a ``DOWN`` branch for
  the right-hand column that can never fire (``state & 12 == 11`` parses as ``state & False``), so
  it is not reproduced. On another grid size (``--set rows=R --set cols=C``) it is the same path: UP
  at the start (bottom-left), RIGHT along the row above the cliff, DOWN at that row's last cell.

These policies are domain knowledge: they know where the goal is and which path was short before
the change. They are what make the paper's tabular MCTS columns as strong as they are (its
uniform-random reading is far weaker here; see docs/search.md), so ``--rollout paper`` exists to
reproduce those columns, not as a general-purpose default. The returned arrays are
``policy[cell, action]`` rows for :class:`agent.search.uct.UCTSearch` (``rollout="table"``).
"""

from __future__ import annotations

import numpy as np

from agent.models import ParamError

PAPER_ROLLOUT_ENVS = ("frozenlake", "cliffwalking")

# FrozenLake actions LEFT 0, DOWN 1, RIGHT 2, UP 3 (the paper's numbering too).
_FL = {0: {0: 1.0}, 2: {2: 1.0}, 3: {3: 1.0}, 4: {1: 1.0}, 7: {2: 1.0},
       5: {2: 0.33, 3: 0.17, 0: 0.25, 1: 0.25}}
_FL_MAP = ("SHF", "FFF", "HFG")


def paper_rollout_policy(env: str, params: object | None = None) -> np.ndarray:
    """``policy[cell, action]`` of the paper's code for ``env`` (rows sum to 1).

    FrozenLake's policy is defined for the paper's 3x3 map only; ``params`` (FrozenLake) is checked
    against it. The Cliff's follows the grid of ``params`` (default: the paper's 4x12).
    """
    if env == "frozenlake":
        desc = tuple(getattr(params, "desc", _FL_MAP)) if params is not None else _FL_MAP
        if desc != _FL_MAP:
            raise ParamError("rollout", f"the paper's FrozenLake rollout policy is defined for the map {_FL_MAP}, "
                                        f"not {desc}")
        policy = np.full((9, 4), 0.25)  # holes / goal: never rolled out from (terminal)
        for cell, dist in _FL.items():
            policy[cell] = 0.0
            for a, pr in dist.items():
                policy[cell, a] = pr
        return policy
    if env == "cliffwalking":
        from agent.models.cliffwalking import CliffParams

        grid = CliffParams() if params is None else params
        up, right, down = 0, 1, 2
        turn = grid.start - 1  # the right-hand end of the row above the cliff (35 on the paper's grid)
        policy = np.zeros((grid.n_cells, 4))
        policy[:, right] = 1.0
        policy[grid.start] = 0.0
        policy[grid.start, up] = 1.0
        policy[turn] = 0.0
        policy[turn, down] = 1.0
        return policy
    raise ParamError("rollout", f"the paper's rollout policies exist for {', '.join(PAPER_ROLLOUT_ENVS)}, not {env}")
