"""The paper's stochastic Cliff Walking (not gymnasium's CliffWalking, which is another MDP).

A ``rows`` x ``cols`` grid (default the paper's 4x12: start 36, goal 47, cliff 37..46): the start is
the bottom-left cell, the goal the bottom-right one, and the cells between them are the cliff.
Actions UP 0, RIGHT 1, DOWN 2, LEFT 3. With probability ``p`` any action other than DOWN moves the
agent one row down instead. Entering the cliff ends the episode with reward 0; reaching the goal
after k moves pays (L + 1 - k) / L, where L is the move limit; after L moves without reaching it the
episode ends with 0.

The move limit L is :func:`move_limit`: 100 (the paper's) for every grid with rows + cols <= 25,
4 (rows + cols) beyond, which is at least twice the longest detour an agent has a reason to take
(up to the top row, along it and down: 2 rows + cols - 3 moves). On the paper's grid the reward is
therefore exactly its (101 - k) / 100.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from agent.models.base import ParamError, check_real
from agent.models.tabular import Tables, TabularModel, new_tables

#: The paper's grid (the default size).
ROWS, COLS = 4, 12
#: Accepted sizes: rows in [MIN_ROWS, MAX_SIZE], cols in [MIN_COLS, MAX_SIZE].
MIN_ROWS, MIN_COLS, MAX_SIZE = 2, 3, 64
#: The paper's move limit, kept for every grid with rows + cols <= 25.
MAX_STEPS = 100
_MOVES = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}


def _check_size(name: str, value: Any, lo: int) -> int:
    """``value`` as an int in [lo, MAX_SIZE] (an integral float from ``--set`` is accepted), else raise."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value)
            or value != int(value)):
        raise ParamError(name, f"expected an integer in [{lo}, {MAX_SIZE}], got {value!r}")
    if not lo <= value <= MAX_SIZE:
        raise ParamError(name, f"{value!r} is outside the accepted range [{lo}, {MAX_SIZE}]")
    return int(value)


def move_limit(rows: int, cols: int) -> int:
    """Moves after which an episode ends: 100 up to rows + cols = 25, then 4 (rows + cols)."""
    return max(MAX_STEPS, 4 * (rows + cols))


@dataclass(frozen=True)
class CliffParams:
    """``p``: the probability that an action other than DOWN slips one row down; ``rows`` x ``cols``: the grid."""

    p: float = 0.0
    rows: int = ROWS
    cols: int = COLS

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", check_real("p", self.p, 0.0, 1.0))
        object.__setattr__(self, "rows", _check_size("rows", self.rows, MIN_ROWS))
        object.__setattr__(self, "cols", _check_size("cols", self.cols, MIN_COLS))

    def to_dict(self) -> dict:
        """``{"p": p}`` on the paper's grid (as stored results and messages have it); rows and cols otherwise."""
        if (self.rows, self.cols) == (ROWS, COLS):
            return {"p": self.p}
        return {"p": self.p, "rows": self.rows, "cols": self.cols}

    @property
    def n_cells(self) -> int:
        return self.rows * self.cols

    @property
    def start(self) -> int:
        """The bottom-left cell."""
        return (self.rows - 1) * self.cols

    @property
    def goal(self) -> int:
        """The bottom-right cell."""
        return self.rows * self.cols - 1

    @property
    def cliff(self) -> frozenset[int]:
        """The bottom-row cells between the start and the goal."""
        return frozenset(range(self.start + 1, self.goal))

    @property
    def max_steps(self) -> int:
        return move_limit(self.rows, self.cols)

    def ends(self, cell: int) -> bool:
        """Whether entering ``cell`` ends the episode (the goal or the cliff)."""
        return self.start < cell <= self.goal

    def reward(self, cell: int, moves: int) -> float:
        """The reward for entering ``cell`` on move ``moves``: (L + 1 - moves) / L at the goal, else 0."""
        limit = self.max_steps
        return (limit + 1 - moves) / limit if cell == self.goal else 0.0


def move(cell: int, action: int, rows: int, cols: int) -> int:
    """The cell reached by a move in direction ``action``; walls keep the agent in place."""
    row, col = divmod(cell, cols)
    dr, dc = _MOVES[action]
    return min(max(row + dr, 0), rows - 1) * cols + min(max(col + dc, 0), cols - 1)


def build_tables(params: CliffParams) -> Tables:
    """Outcome slots: [intended move, slip down] (for DOWN both slots are the same move)."""
    rows, cols, goal = params.rows, params.cols, params.goal
    limit = params.max_steps
    # (L + 1 - k) / L as rbase + rstep * k; L = 100 gives the literals 1.01 and -0.01 exactly
    rbase, rstep = (limit + 1) / limit, -1 / limit
    t = new_tables(params.n_cells, 4, 2, params.start)
    for s in range(params.n_cells):
        for a in range(4):
            if params.ends(s):  # absorbing; never stepped from in an episode
                t.probs[s, a] = (1.0, 0.0)
                t.nxt[s, a] = s
                t.done[s, a] = True
                continue
            slip = 0.0 if a == 2 else params.p
            for k, (prob, b) in enumerate(((1.0 - slip, a), (slip, 2))):
                n = move(s, b, rows, cols)
                t.probs[s, a, k] = prob
                t.nxt[s, a, k] = n
                t.done[s, a, k] = params.ends(n)
                if n == goal:
                    t.rbase[s, a, k] = rbase
                    t.rstep[s, a, k] = rstep
    return t


def make_model(params: CliffParams) -> TabularModel:
    return TabularModel("cliffwalking", params, build_tables(params), params.max_steps)
