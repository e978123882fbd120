"""Tabular MDPs as transition tables, shared by FrozenLake and the stochastic Cliff Walking.

A table holds, for every (cell, action) and outcome slot k: the probability, next cell, reward and
whether the episode ends. Rewards may depend on how many moves have been made
(``reward = rbase + rstep * moves_after_step``), which is how the cliff pays (101 - k) / 100.
The compiled search uses these arrays directly; the plain :class:`TabularModel` is the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True, eq=False)
class Tables:
    """Transition tables; arrays have shape (n_cells, n_actions, n_outcomes)."""

    probs: np.ndarray
    nxt: np.ndarray
    rbase: np.ndarray
    rstep: np.ndarray
    done: np.ndarray
    start: int

    @property
    def n_cells(self) -> int:
        return int(self.probs.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.probs.shape[1])

    def distribution(self, cell: int, action: int, moves: int = 0) -> dict[int, tuple[float, float, bool]]:
        """Next-cell distribution ``{next: (prob, reward, done)}`` with duplicate outcomes merged."""
        out: dict[int, tuple[float, float, bool]] = {}
        for k in range(self.probs.shape[2]):
            p = float(self.probs[cell, action, k])
            if p == 0.0:
                continue
            n = int(self.nxt[cell, action, k])
            r = float(self.rbase[cell, action, k] + self.rstep[cell, action, k] * (moves + 1))
            d = bool(self.done[cell, action, k])
            if n in out:
                out[n] = (out[n][0] + p, r, d)
            else:
                out[n] = (p, r, d)
        return out


class TabularState(NamedTuple):
    cell: int
    moves: int


def new_tables(n_cells: int, n_actions: int, n_outcomes: int, start: int) -> Tables:
    """Zeroed tables to be filled by an environment's builder."""
    shape = (n_cells, n_actions, n_outcomes)
    return Tables(
        probs=np.zeros(shape),
        nxt=np.zeros(shape, dtype=np.int64),
        rbase=np.zeros(shape),
        rstep=np.zeros(shape),
        done=np.zeros(shape, dtype=np.bool_),
        start=start,
    )


def sample_outcome(probs: np.ndarray, u: float) -> int:
    """Index of the outcome drawn by uniform ``u``, the way gymnasium's toy-text sampler does it."""
    return int(np.argmax(np.cumsum(probs) > u))


def _first_above(cum: list[float], u: float) -> int:
    """:func:`sample_outcome` on the row's cumulative probabilities: the first index where they pass ``u``."""
    for k, c in enumerate(cum):
        if c > u:
            return k
    return 0


class TabularModel:
    """A :class:`~agent.models.base.Model` over :class:`Tables`; state is ``(cell, moves)``."""

    def __init__(self, name: str, params: object, tables: Tables, max_steps: int) -> None:
        self.name = name
        self.params = params
        self.tables = tables
        self.n_actions = tables.n_actions
        self.max_steps = max_steps
        self._cum: list | None = None  # the cumulative outcome probabilities as Python floats, made at first use

    def initial(self, rng: np.random.Generator | None) -> TabularState:
        return TabularState(self.tables.start, 0)

    def step(self, state: TabularState, action: int, rng: np.random.Generator) -> tuple:
        t = self.tables
        if self._cum is None:
            self._cum = np.cumsum(t.probs, axis=-1).tolist()
        k = _first_above(self._cum[state.cell][action], rng.random())
        moves = state.moves + 1
        reward = float(t.rbase[state.cell, action, k] + t.rstep[state.cell, action, k] * moves)
        return TabularState(int(t.nxt[state.cell, action, k]), moves), reward, bool(t.done[state.cell, action, k])

    def key(self, state: TabularState) -> TabularState:
        return state

    def state_vector(self, state: TabularState) -> np.ndarray:
        return np.array([float(state.cell)])
