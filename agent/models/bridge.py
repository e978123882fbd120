"""NS-Gym's Bridge (``ns_gym/Bridge-v0``, wrapped by ``NSBridgeWrapper``): a narrow bridge between two goals.

A 5x8 map (``H`` holes on both sides of the bridge rows, ``G`` at both ends of the middle row, start ``S`` at
row 2, column 4). Actions LEFT 0, DOWN 1, RIGHT 2, UP 3 (FrozenLake's); a move goes to ``[a, (a+1)%4,
(a-1)%4]`` with the slip vector's probabilities (NS-Gym's ``P``, [1, 0, 0] undrifted), a move off the map stays
put. Stepping onto a hole pays -1 and ends the episode, onto a goal +1 and ends it, anything else 0. The env's
uniform mode (one slip vector for the whole map) is modelled; its split mode (``P_left`` / ``P_right``) is not.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.models.base import check_probs, check_real
from agent.models.tabular import Tables, TabularModel, new_tables

MAP = ("HHHHHHHH", "FFFFFHHH", "GFHFSFFG", "FFFFFHHH", "HHHHHHHH")
ROWS, COLS = len(MAP), len(MAP[0])
START = 2 * COLS + 4
#: ``ns_gym/Bridge-v0``'s registered time limit.
MAX_STEPS = 100
_MOVES = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}
HOLE_REWARD, GOAL_REWARD = -1.0, 1.0


@dataclass(frozen=True)
class BridgeParams:
    """The slip vector over ``[a, (a+1)%4, (a-1)%4]``."""

    slip: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "slip", check_probs("slip", self.slip, 3))

    @classmethod
    def from_p(cls, p: float) -> BridgeParams:
        """Intended move with ``p``, each slip (1 - p) / 2 (as NS-Gym's distribution updates keep it)."""
        p = check_real("p", p, 0.0, 1.0)
        return cls(slip=(p, (1.0 - p) / 2.0, (1.0 - p) / 2.0))

    def to_dict(self) -> dict:
        return {"slip": list(self.slip)}


def build_tables(params: BridgeParams) -> Tables:
    """Transition tables in NS-Gym's outcome order; holes and goals are absorbing."""
    t = new_tables(ROWS * COLS, 4, 3, START)
    for s in range(ROWS * COLS):
        row, col = divmod(s, COLS)
        for a in range(4):
            if MAP[row][col] in "HG":
                t.probs[s, a] = (1.0, 0.0, 0.0)
                t.nxt[s, a] = s
                t.done[s, a] = True
                continue
            for k, b in enumerate((a, (a + 1) % 4, (a - 1) % 4)):
                dr, dc = _MOVES[b]
                r2, c2 = row + dr, col + dc
                if not (0 <= r2 < ROWS and 0 <= c2 < COLS):
                    r2, c2 = row, col
                cell = MAP[r2][c2]
                t.probs[s, a, k] = params.slip[k]
                t.nxt[s, a, k] = r2 * COLS + c2
                t.rbase[s, a, k] = HOLE_REWARD if cell == "H" else GOAL_REWARD if cell == "G" else 0.0
                t.done[s, a, k] = cell in "HG"
    return t


def make_model(params: BridgeParams) -> TabularModel:
    return TabularModel("bridge", params, build_tables(params), MAX_STEPS)


__all__ = ["MAP", "MAX_STEPS", "START", "BridgeParams", "build_tables", "make_model"]
