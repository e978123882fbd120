"""Your own model at compiled speed: ``step`` as a numba function over a params array (the FAST path).

A cart-pole on a tilted track, written as a user would: the physics of gymnasium's CartPole plus the
slope's pull along the track. ``step(fp, s, a, out)`` is an ``@njit`` function of the params array
``fp`` (packed by ``SlopeParams.as_array``), the state ``s`` and the action ``a``; it writes the next
state into ``out`` and returns ``(reward, terminated)``. ``compiled_spec`` registers it: the compiled
UCT (:class:`agent.search.compiled.CompiledUCT`) runs that function inside its tree search, and every
entry point (``evaluate``, ``select-alpha``, the daemon) takes ``--env slopecart``.

It prints its iterations/s beside the built-in CartPole kernel's on the same states (docs/extending.md
has the measured numbers). Run from the repository root::

    .venv/bin/python examples/compiled_model.py            # 20 searches of 2,000 iterations each
    .venv/bin/python examples/compiled_model.py --quick    # 5 searches of 500
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from agent.envs import get, register
from agent.envs.compiled import compiled_spec
from agent.models.compiled import Dynamics
from agent.search.types import Budget, SearchConfig


@dataclass(frozen=True)
class SlopeParams:
    """The cart-pole's constants and the slope of its track (radians)."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5
    force_mag: float = 10.0
    slope: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    def as_array(self) -> np.ndarray:
        return np.array([self.gravity, self.masscart, self.masspole, self.length, self.force_mag, self.slope])


@njit(cache=True)
def slope_step(fp, s, a, out):
    """Euler step of gymnasium's CartPole with the slope's pull ``g·sin(slope)`` on the cart."""
    gravity, masscart, masspole, length, force_mag, slope = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5]
    total_mass = masscart + masspole
    polemass_length = masspole * length
    force = force_mag if a == 1 else -force_mag
    costheta = math.cos(s[2])
    sintheta = math.sin(s[2])
    temp = (force + polemass_length * s[3] * s[3] * sintheta) / total_mass - gravity * math.sin(slope)
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - masspole * costheta * costheta / total_mass))
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    out[0] = s[0] + 0.02 * s[1]
    out[1] = s[1] + 0.02 * xacc
    out[2] = s[2] + 0.02 * s[3]
    out[3] = s[3] + 0.02 * thetaacc
    terminated = abs(out[0]) > 2.4 or abs(out[2]) > 12 * 2 * math.pi / 360
    return 1.0, terminated


def slope_initial(fp: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-0.05, 0.05, size=4)


DYNAMICS = Dynamics(name="slopecart", step=slope_step, initial=slope_initial, dim=4, n_actions=2, max_steps=500)
SPEC = register(compiled_spec("slopecart", DYNAMICS, SlopeParams, search_config=SearchConfig(c=50.0),
                              summary="a cart-pole on a tilted track, a user's compiled model"), replace=True)


def rate(search, states, iterations: int) -> float:
    """UCT iterations per second over ``states``."""
    search.warm_up()
    start = time.perf_counter()
    for i, s in enumerate(states):
        search.search(s, 0, Budget(iterations=iterations), seed=i)
    return iterations * len(states) / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description="a user's model as numba functions, searched by the compiled UCT")
    ap.add_argument("--quick", action="store_true", help="5 searches of 500 iterations")
    args = ap.parse_args()
    n, iterations = (5, 500) if args.quick else (20, 2000)
    rng = np.random.default_rng(0)
    starts = [tuple(rng.uniform(-0.05, 0.05, size=4)) for _ in range(n)]
    ours = rate(SPEC.make_search(SPEC.make_params({"slope": "0.05"})), starts, iterations)
    cartpole = get("cartpole")
    model = cartpole.make_model(max_steps=500)
    builtin = rate(cartpole.search_on(model, SearchConfig(c=50.0)), [model.initial(np.random.default_rng(i))
                                                                     for i in range(n)], iterations)
    print(f"slopecart (compiled_spec): {ours:,.0f} iterations/s")
    print(f"built-in cartpole kernel: {builtin:,.0f} iterations/s")
    print(f"ratio {ours / builtin:.2f}")


if __name__ == "__main__":
    main()
