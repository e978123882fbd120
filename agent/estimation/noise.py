"""The paper's noise model: the perceived parameter is the true one plus N(0, σ), kept valid.

The estimate is clipped into the parameter's accepted range (a perceived gravity of -3 is not a
model anyone can plan with), and probability parameters stay probabilities.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.models import ParamError


def noisy_estimate(env: str, true: Any, sigma: dict[str, float], rng: np.random.Generator) -> Any:
    """``true`` with ``N(0, sigma[key])`` added to each named key, clipped into its valid range.

    The keys and their ranges are the environment spec's ``noise_keys``."""
    from agent.envs import get

    spec = get(env)
    keys = spec.noise_keys
    changes: dict[str, float] = {}
    for key, s in sigma.items():
        if key not in keys:
            raise ParamError(key, f"no noise model for {env}; accepted: {', '.join(keys) or 'none'}")
        if not (np.isfinite(s) and s >= 0):
            raise ParamError(f"sigma.{key}", f"{s!r} is outside the accepted range [0, inf)")
        lo, hi = keys[key]
        changes[key] = float(np.clip(getattr(true, key) + rng.normal(0.0, s), lo, hi))
    return spec.noisy(true, changes) if changes else true
