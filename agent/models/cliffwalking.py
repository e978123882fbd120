"""The paper's stochastic Cliff Walking (not gymnasium's CliffWalking, which is another MDP).

4x12 grid, start 36, goal 47, cliff 37..46. Actions UP 0, RIGHT 1, DOWN 2, LEFT 3. With
probability ``p`` any action other than DOWN moves the agent one row down instead. Entering the cliff
ends the episode with reward 0; reaching the goal after k moves pays (101 - k) / 100; after 100 moves
without reaching it the episode ends with 0.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.models.base import check_real
from agent.models.tabular import Tables, TabularModel, new_tables

NROW, NCOL = 4, 12
START, GOAL = 36, 47
CLIFF = frozenset(range(37, 47))
MAX_STEPS = 100
_MOVES = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}


@dataclass(frozen=True)
class CliffParams:
    """``p``: the probability that an action other than DOWN slips one row down."""

    p: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", check_real("p", self.p, 0.0, 1.0))

    def to_dict(self) -> dict:
        return {"p": self.p}


def move(cell: int, action: int) -> int:
    """The cell reached by a move in direction ``action``; walls keep the agent in place."""
    row, col = divmod(cell, NCOL)
    dr, dc = _MOVES[action]
    return min(max(row + dr, 0), NROW - 1) * NCOL + min(max(col + dc, 0), NCOL - 1)


def build_tables(params: CliffParams) -> Tables:
    """Outcome slots: [intended move, slip down] (for DOWN both slots are the same move)."""
    t = new_tables(NROW * NCOL, 4, 2, START)
    for s in range(NROW * NCOL):
        for a in range(4):
            if s == GOAL or s in CLIFF:  # absorbing; never stepped from in an episode
                t.probs[s, a] = (1.0, 0.0)
                t.nxt[s, a] = s
                t.done[s, a] = True
                continue
            slip = 0.0 if a == 2 else params.p
            for k, (prob, b) in enumerate(((1.0 - slip, a), (slip, 2))):
                n = move(s, b)
                t.probs[s, a, k] = prob
                t.nxt[s, a, k] = n
                t.done[s, a, k] = n == GOAL or n in CLIFF
                if n == GOAL:  # pays 1.01 - 0.01 * moves
                    t.rbase[s, a, k] = 1.01
                    t.rstep[s, a, k] = -0.01
    return t


def make_model(params: CliffParams) -> TabularModel:
    return TabularModel("cliffwalking", params, build_tables(params), MAX_STEPS)
