"""A drifting world: parameters that move every step (or every n steps), as NS-Gym's schedulers move them.

The simulator node's ``--drift`` rules; ``spec`` is the environment's :class:`~agent.envs.EnvSpec`.

``--drift KEY=RATE[@N]`` adds ``RATE`` to ``KEY`` every ``N`` steps (default 1, NS-Gym's
``IncrementUpdate`` with a ``ContinuousScheduler`` / ``PeriodicScheduler(N)``); ``--drift KEY=walk:SD[@N]``
adds N(0, SD²) every ``N`` steps (NS-Gym's ``RandomWalk``). ``KEY`` is one of the environment's
``--set`` keys whose params attribute is a number (FrozenLake and Cliff ``p``, CartPole ``gravity``,
``masspole``, …). As in NS-Gym the update fires at the *start* of a step, before the move (steps
``0, N, 2N, …`` of an episode), values are kept in the spec's noise range where it has one (a
FrozenLake ``p`` stops at 0), and a new episode starts from the params in force at the start of the
last one (changes injected meanwhile kept). Random walks draw from a generator seeded by the run
seed and the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.models.base import parse_number


@dataclass(frozen=True)
class DriftRule:
    """``key`` moves by ``rate`` (``walk``: by N(0, ``rate``²)) every ``period`` steps."""

    key: str
    rate: float
    walk: bool = False
    period: int = 1


def parse_drift(spec: Any, texts: list[str] | tuple[str, ...]) -> tuple[DriftRule, ...]:
    """Rules from ``KEY=RATE[@N]`` / ``KEY=walk:SD[@N]`` strings, checked against ``spec``; ParamError naming
    ``drift.KEY`` otherwise."""
    rules: dict[str, DriftRule] = {}
    start = spec.default_params()
    for text in texts:
        key, sep, value = text.partition("=")
        key, value = key.strip(), value.strip()
        field = f"drift.{key or '?'}"
        if not sep or not key or not value:
            raise ParamError("drift", f"{text!r}: expected KEY=RATE[@N] or KEY=walk:SD[@N]")
        if key not in spec.set_keys or key in spec.fixed_keys:
            movable = [k for k in spec.set_keys if k not in spec.fixed_keys and _number(start, k)]
            raise ParamError(field, f"not a drifting key of {spec.name}; accepted: {', '.join(movable)}")
        if not _number(start, key):
            raise ParamError(field, f"{spec.name}'s {key} is not a number that can drift")
        body, _, period_text = value.partition("@")
        walk = body.startswith("walk:")
        try:
            rate = parse_number(body[5:] if walk else body)
            period = int(period_text) if period_text else 1
        except (ValueError, ZeroDivisionError):
            raise ParamError(field, f"{value!r}: expected RATE[@N] or walk:SD[@N] with numbers") from None
        if not math.isfinite(rate) or (walk and rate <= 0):
            raise ParamError(field, f"{rate!r}: expected a finite rate (a walk's s.d. > 0)")
        if not 1 <= period <= 1_000_000:
            raise ParamError(field, f"period {period} is outside the accepted range [1, 1000000]")
        if key in rules:
            raise ParamError(field, "given twice")
        rules[key] = DriftRule(key, rate, walk, period)
    return tuple(rules.values())


def _number(params: Any, key: str) -> bool:
    value = getattr(params, key, None)
    return isinstance(value, int | float) and not isinstance(value, bool)


class DriftSchedule:
    """The values of the drifting keys, moved at each step of an episode."""

    def __init__(self, spec: Any, rules: tuple[DriftRule, ...], seed: int = 0) -> None:
        self.spec, self.rules, self.seed = spec, rules, seed
        self.values: dict[str, float] = {}
        self.rng = np.random.default_rng(seed)

    def start_episode(self, params: Any, episode: int) -> None:
        """The episode starts from ``params``; random walks draw from the (seed, episode) generator."""
        self.values = {r.key: float(getattr(params, r.key)) for r in self.rules}
        self.rng = np.random.default_rng([self.seed & 0xFFFFFFFF, episode])

    def step(self, t: int) -> dict[str, str]:
        """``--set`` strings of the keys that move at the start of step ``t`` (empty: none moves)."""
        out = {}
        for r in self.rules:
            if t % r.period:
                continue
            v = self.values[r.key] + (float(self.rng.normal(0.0, r.rate)) if r.walk else r.rate)
            lo, hi = self.spec.estimation.noise_keys.get(r.key, (-math.inf, math.inf))
            v = min(max(v, lo), hi)
            self.values[r.key] = v
            out[r.key] = repr(v)
        return out


__all__ = ["DriftRule", "DriftSchedule", "parse_drift"]
