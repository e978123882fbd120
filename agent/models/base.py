"""Shared pieces of the generative models: parameter validation and the model protocol.

Every environment is modelled in the functional style of gymnasium's ``phys2d`` envs: an immutable
params dataclass plus pure functions ``initial(params, rng)`` and
``step(params, state, action, rng) -> (next_state, reward, terminated)``. A change of physics is a
new params value, never a mutated global.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Protocol

import numpy as np

from agent.errors import ParamError

#: Discount used by the search and by every learned Q (so that Q and Ḡ estimate the same return).
GAMMA = 0.99

#: Tolerance for "probabilities sum to one".
PROB_TOL = 1e-9


def check_real(field: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """Return ``value`` as a finite float in [lo, hi] (or (lo, hi] with ``lo_open``), else raise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParamError(field, f"expected a number, got {value!r}") from None
    lo_txt = "(" if lo_open else "["
    if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        raise ParamError(field, f"{value!r} is outside the accepted range {lo_txt}{lo}, {hi}]")
    return v


def parse_number(text: str) -> float:
    """Parse ``"0.5"``, ``"19/30"`` or ``"1e-3"`` exactly (fractions via :class:`Fraction`)."""
    text = text.strip()
    if "/" in text:
        return float(Fraction(text))
    return float(text)


def check_probs(field: str, values: Any, n: int | None = None) -> tuple[float, ...]:
    """Validate a probability vector: finite entries in [0, 1] summing to 1 within 1e-9."""
    try:
        vec = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ParamError(field, f"expected a list of probabilities, got {values!r}") from None
    if n is not None and len(vec) != n:
        raise ParamError(field, f"expected {n} probabilities, got {len(vec)}")
    for i, v in enumerate(vec):
        if not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise ParamError(f"{field}[{i}]", f"{v!r} is outside the accepted range [0, 1]")
    total = math.fsum(vec)
    if abs(total - 1.0) > PROB_TOL:
        raise ParamError(field, f"probabilities must sum to 1 within {PROB_TOL:g}, they sum to {total!r}")
    return vec


class Model(Protocol):
    """What the searches need of a generative model bound to one params value."""

    name: str
    params: Any
    n_actions: int
    max_steps: int

    def initial(self, rng: np.random.Generator | None) -> Any:
        """Sample a start state (``rng`` None: the seed-0 generator, :func:`start_rng`: the same start every
        time)."""

    def step(self, state: Any, action: int, rng: np.random.Generator) -> tuple[Any, float, bool]:
        """Pure transition: ``(next_state, reward, terminated)``; ``state`` is not modified."""

    def key(self, state: Any) -> Any:
        """A hashable identity of ``state`` (closed-loop search keys chance outcomes by it)."""

    def state_vector(self, state: Any) -> np.ndarray:
        """``state`` as a float64 vector (the compiled kernels' state, the wire observation, a network's input)."""

    # Optional: ``margin(state) -> float`` in [0, 1], how far a state is from ending the episode (1: far, 0: at
    # the bound). Where a model has it, the α sweep's "margin" score weights each reward by it, so that α
    # whose episodes all survive the sweep's horizon are still told apart (CartPole).


def start_rng(rng: np.random.Generator | None) -> np.random.Generator:
    """``rng``, or where it is None the seed-0 generator: what ``Model.initial(None)`` samples from."""
    return np.random.default_rng(0) if rng is None else rng


def check_max_steps(max_steps: Any) -> int:
    """``max_steps`` as an int in [1, 1e6], or a ParamError naming ``max_steps``."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer) or not 1 <= max_steps <= 1_000_000:
        raise ParamError("max_steps", f"{max_steps!r} is outside the accepted range [1, 1e6]")
    return int(max_steps)


def with_limit(model: Any, max_steps: int | None) -> Any:
    """``model`` whose episodes end after ``max_steps`` moves (a shallow copy: tables and params are shared).

    The run's step limit is part of the problem: the search's horizon, the α sweep's episodes and the exact
    optimum all read ``model.max_steps``. None keeps the model's own limit. The rewards stay the model's
    (the Cliff's goal reward is defined by its grid's own move limit; a run cut earlier only ends sooner).
    """
    if max_steps is None or int(getattr(model, "max_steps", -1)) == max_steps:
        return model
    limited = copy.copy(model)
    limited.max_steps = check_max_steps(max_steps)
    return limited


class TabularModelProtocol(Model, Protocol):
    """A model whose transitions are known tables: the compiled UCT, the Bellman search and the exact
    α sweep on the tables need nothing else. States are ``TabularState(cell, moves)``."""

    params: Any
    tables: Any  # agent.models.tabular.Tables


@dataclass(frozen=True)
class Overrides:
    """The ``--set KEY=VALUE`` pairs of the CLI, parsed into a dict of strings."""

    items: tuple[tuple[str, str], ...] = ()

    @classmethod
    def parse(cls, pairs: list[str] | None) -> Overrides:
        out = []
        for pair in pairs or []:
            if "=" not in pair:
                raise ParamError(pair, "expected KEY=VALUE")
            k, v = pair.split("=", 1)
            out.append((k.strip(), v.strip()))
        return cls(tuple(out))

    def as_dict(self) -> dict[str, str]:
        return dict(self.items)
