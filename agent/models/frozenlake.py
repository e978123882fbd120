"""FrozenLake: any map, slip vector [p, q1, q2] = (intended, (a+1)%4, (a-1)%4).

Defaults follow the paper: the 3x3 map ``SHF/FFF/HFG``, at most 200 steps, reward 1 at the goal,
holes end the episode, a move into a wall stays put. Actions: LEFT 0, DOWN 1, RIGHT 2, UP 3.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.models.base import ParamError, check_probs, check_real
from agent.models.tabular import Tables, TabularModel, new_tables

MAX_STEPS = 200
DEFAULT_MAP = ("SHF", "FFF", "HFG")
_MOVES = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}


@dataclass(frozen=True)
class FrozenLakeParams:
    """A map and a slip vector; ``FrozenLakeParams.from_p(p)`` is the shorthand q1 = q2 = (1-p)/2."""

    desc: tuple[str, ...] = DEFAULT_MAP
    slip: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        desc = tuple(str(r) for r in self.desc)
        if not desc or any(len(r) != len(desc[0]) for r in desc) or not desc[0]:
            raise ParamError("map", "rows must be non-empty and of equal length")
        letters = "".join(desc)
        bad = set(letters) - set("SFHG")
        if bad:
            raise ParamError("map", f"letters must be S, F, H or G; got {''.join(sorted(bad))!r}")
        if letters.count("S") != 1:
            raise ParamError("map", "needs exactly one start S")
        if "G" not in letters:
            raise ParamError("map", "needs at least one goal G")
        object.__setattr__(self, "desc", desc)
        object.__setattr__(self, "slip", check_probs("slip", self.slip, 3))

    @classmethod
    def from_p(cls, p: float, desc: tuple[str, ...] = DEFAULT_MAP) -> FrozenLakeParams:
        p = check_real("p", p, 0.0, 1.0)
        q = (1.0 - p) / 2.0
        return cls(desc=desc, slip=(p, q, q))

    @property
    def p(self) -> float:
        return self.slip[0]

    def to_dict(self) -> dict:
        return {"map": list(self.desc), "slip": list(self.slip)}


def build_tables(params: FrozenLakeParams) -> Tables:
    """Transition tables: outcome slots are [intended, (a+1)%4, (a-1)%4] with the slip vector."""
    return grid_tables(params.desc, params.slip)


def grid_tables(desc: tuple[str, ...], slip: tuple[float, ...], hole_reward: float = 0.0) -> Tables:
    """The tables of a FrozenLake-style grid ``desc`` (``S`` start, ``H`` holes paying ``hole_reward``, ``G`` goals
    paying 1, both ending the episode; a move off the map stays put) with ``slip`` over [a, (a+1)%4, (a-1)%4]."""
    nrow, ncol = len(desc), len(desc[0])
    start = "".join(desc).index("S")
    t = new_tables(nrow * ncol, 4, 3, start)
    for row in range(nrow):
        for col in range(ncol):
            s = row * ncol + col
            for a in range(4):
                if desc[row][col] in "GH":  # absorbing, as in gymnasium's table
                    t.probs[s, a] = (1.0, 0.0, 0.0)
                    t.nxt[s, a] = s
                    t.done[s, a] = True
                    continue
                for k, b in enumerate((a, (a + 1) % 4, (a - 1) % 4)):
                    dr, dc = _MOVES[b]
                    r2 = min(max(row + dr, 0), nrow - 1)
                    c2 = min(max(col + dc, 0), ncol - 1)
                    letter = desc[r2][c2]
                    t.probs[s, a, k] = slip[k]
                    t.nxt[s, a, k] = r2 * ncol + c2
                    t.rbase[s, a, k] = 1.0 if letter == "G" else hole_reward if letter == "H" else 0.0
                    t.done[s, a, k] = letter in "GH"
    return t


def make_model(params: FrozenLakeParams) -> TabularModel:
    return TabularModel("frozenlake", params, build_tables(params), MAX_STEPS)
