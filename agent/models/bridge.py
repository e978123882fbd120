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
from agent.models.frozenlake import grid_tables
from agent.models.tabular import Tables, TabularModel

MAP = ("HHHHHHHH", "FFFFFHHH", "GFHFSFFG", "FFFFFHHH", "HHHHHHHH")
ROWS, COLS = len(MAP), len(MAP[0])
START = 2 * COLS + 4
#: ``ns_gym/Bridge-v0``'s registered time limit.
MAX_STEPS = 100
HOLE_REWARD = -1.0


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
    """Transition tables in NS-Gym's outcome order: FrozenLake's grid on :data:`MAP` with holes paying -1."""
    return grid_tables(MAP, params.slip, HOLE_REWARD)


def make_model(params: BridgeParams) -> TabularModel:
    return TabularModel("bridge", params, build_tables(params), MAX_STEPS)


__all__ = ["MAP", "MAX_STEPS", "START", "BridgeParams", "build_tables", "make_model"]
