"""The paper's noise model: the perceived parameter is the true one plus N(0, σ), kept valid.

The estimate is clipped into the parameter's accepted range (a perceived gravity of -3 is not a
model anyone can plan with), and probability parameters stay probabilities.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.models import ParamError


def noisy_estimate(spec: Any, true: Any, sigma: dict[str, float], rng: np.random.Generator) -> Any:
    """``true`` with ``N(0, sigma[key])`` added to each named key, clipped into its valid range.

    ``spec`` is the environment's :class:`~agent.envs.EnvSpec`: its ``noise_keys`` give the keys and
    their ranges, its ``noisy`` rebuilds the params."""
    env = spec.name
    keys = spec.estimation.noise_keys
    changes: dict[str, float] = {}
    for key, s in sigma.items():
        if key not in keys:
            raise ParamError(key, f"no noise model for {env}; accepted: {', '.join(keys) or 'none'}")
        if not (np.isfinite(s) and s >= 0):
            raise ParamError(f"sigma.{key}", f"{s!r} is outside the accepted range [0, inf)")
        lo, hi = keys[key]
        changes[key] = float(np.clip(getattr(true, key) + rng.normal(0.0, s), lo, hi))
    return spec.noisy(true, changes) if changes else true
