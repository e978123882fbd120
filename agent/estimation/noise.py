"""The paper's noise model: the perceived parameter is the true one plus N(0, σ), kept valid.

The estimate is clipped into the parameter's accepted range (a perceived gravity of -3 is not a
model anyone can plan with), and probability parameters stay probabilities.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.models.frozenlake import FrozenLakeParams

#: Keys that can be perturbed per environment, with the range estimates are clipped into.
NOISY_KEYS: dict[str, dict[str, tuple[float, float]]] = {
    "cartpole": {"gravity": (1e-3, 1e4), "masspole": (1e-4, 1e4), "masscart": (1e-4, 1e4), "length": (1e-4, 1e3)},
    "frozenlake": {"p": (0.0, 1.0)},
    "cliffwalking": {"p": (0.0, 1.0)},
    "lunarlander": {"wind_power": (0.0, 20.0), "turbulence_power": (0.0, 2.0), "gravity": (-11.999, -1e-3)},
}


def noisy_estimate(env: str, true: Any, sigma: dict[str, float], rng: np.random.Generator) -> Any:
    """``true`` with ``N(0, sigma[key])`` added to each named key, clipped into its valid range."""
    keys = NOISY_KEYS.get(env)
    if keys is None:
        raise ParamError("env", f"unknown environment {env!r}")
    changes: dict[str, float] = {}
    for key, s in sigma.items():
        if key not in keys:
            raise ParamError(key, f"no noise model for {env}; accepted: {', '.join(keys)}")
        if not (np.isfinite(s) and s >= 0):
            raise ParamError(f"sigma.{key}", f"{s!r} is outside the accepted range [0, inf)")
        base = true.p if (env == "frozenlake" and key == "p") else getattr(true, key)
        lo, hi = keys[key]
        changes[key] = float(np.clip(base + rng.normal(0.0, s), lo, hi))
    if env == "frozenlake" and "p" in changes:
        return FrozenLakeParams.from_p(changes["p"], desc=true.desc)
    return replace(true, **changes)
