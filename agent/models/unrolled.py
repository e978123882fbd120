"""A tabular model whose tables change with the step: one set of tables per step, unrolled into one.

A search on a drifting world plans best on the tables the world will have at each future step (the
parameters moved along their trend), not on today's frozen ones. The searches take one set of tables,
so the steps are unrolled: cell ``c`` at step ``t`` becomes cell ``c + n·t`` (``n`` cells a step), whose
transitions are step ``t``'s and lead to step ``t + 1``'s copy of the next cell. Cells of the last step
are absorbing. A state is :class:`~agent.models.tabular.TabularState` of the unrolled cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from agent.models.tabular import Tables, TabularModel, TabularState


def unroll(steps: Sequence[Tables]) -> Tables:
    """The unrolled tables of ``steps`` (step t's tables at index t), plus an absorbing copy for the last step."""
    n = steps[0].n_cells
    shape = steps[0].probs.shape
    if any(t.probs.shape != shape for t in steps):
        raise ValueError("every step needs tables of the same shape")
    last = len(steps)
    absorbing = np.zeros(shape)
    absorbing[:, :, 0] = 1.0
    probs = np.concatenate([t.probs for t in steps] + [absorbing])
    # step t's moves lead into step t + 1's copy; the last step's cells stay where they are
    nxt = np.concatenate([t.nxt + n * (i + 1) for i, t in enumerate(steps)]
                         + [np.broadcast_to((np.arange(n) + n * last)[:, None, None], shape)])
    rbase = np.concatenate([t.rbase for t in steps] + [np.zeros(shape)])
    rstep = np.concatenate([t.rstep for t in steps] + [np.zeros(shape)])
    done = np.concatenate([t.done for t in steps] + [np.ones(shape, np.bool_)])
    return Tables(probs=probs, nxt=nxt, rbase=rbase, rstep=rstep, done=done, start=steps[0].start)


def unrolled_model(model: TabularModel, steps: Sequence[Tables]) -> TabularModel:
    """``model`` with ``steps``' tables unrolled (the same name, params and step limit); its ``step_cells`` is the
    cells of one step (a search reads the leaf values of cell ``c + step_cells·t`` at step ``t`` only)."""
    out = TabularModel(model.name, model.params, unroll(steps), model.max_steps)
    out.step_cells = model.tables.n_cells
    return out


def unrolled_state(state: TabularState, n_cells: int) -> TabularState:
    """The unrolled cell of ``state`` at its step."""
    return TabularState(state.cell + n_cells * state.moves, state.moves)


def folded_q(q_fn: Any, n_cells: int) -> Any:
    """A Q source of the step-wise cells, answering for unrolled ones (None stays None)."""
    if q_fn is None:
        return None
    return lambda state: q_fn(TabularState(state.cell % n_cells, state.moves))


__all__ = ["folded_q", "unroll", "unrolled_model", "unrolled_state"]
