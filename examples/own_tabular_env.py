"""Your own tabular environment: a functional model with transition tables, registered by a Python call.

A windy bridge: a 3 x 6 grid, start at the bridge's west end (row 1, column 0), goal at its east end
(row 1, column 5), the river below (row 2: the episode ends with 0), a longer road above (row 0).
Actions UP 0, RIGHT 1, DOWN 2, LEFT 3; with probability ``p`` the wind pushes the walker one row down
instead of the move. The goal pays 1.01 - 0.01 x moves. With no wind the bridge is best (5 moves);
with wind the road above is (7 moves, and the wind only pushes you back onto the bridge).

Because the model provides transition tables it gets the compiled UCT, the Bellman search and the
exact α sweep (``score="tables"``); the stale Q is value iteration on the windless bridge (the
environment ships no DQN checkpoint). The script decides once, sweeps α and evaluates PA-MCTS with
the chosen α, in two spawned workers (they find the spec because this file registers it at import).

Run from the repository root::

    .venv/bin/python examples/own_tabular_env.py            # p = 0.2
    .venv/bin/python examples/own_tabular_env.py --quick    # a few seconds
    .venv/bin/python examples/own_tabular_env.py --p 0.6

The same spec from your own package, with no Python call (the entry-point way), in its pyproject.toml::

    [project.entry-points."pamcts.envs"]
    bridge = "mypkg.bridge:SPEC"        # an EnvSpec, a list of them, or a callable returning either

and then, once the package is installed, ``pamcts evaluate --env bridge --set p=0.2 ...`` works.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from agent.alpha import select_alpha
from agent.envs import EnvSpec, EstimationSpec, number_params, register
from agent.experiments.evaluate import EvalSpec, evaluate
from agent.models.base import check_real
from agent.models.tabular import Tables, TabularModel, TabularState, new_tables, sample_outcome
from agent.pamcts import Planner
from agent.policies.stale import stale_q
from agent.search.types import Budget, SearchConfig

ROWS, COLS = 3, 6
START, GOAL = 1 * COLS + 0, 1 * COLS + 5
RIVER = frozenset(range(2 * COLS, 3 * COLS))
MAX_STEPS = 40
STEPS = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}


@dataclass(frozen=True)
class BridgeParams:
    """``p``: the probability that the wind pushes the walker one row down instead of its move."""

    p: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", check_real("p", self.p, 0.0, 1.0))

    def to_dict(self) -> dict:
        return {"p": self.p}


def walk(cell: int, action: int) -> int:
    row, col = divmod(cell, COLS)
    dr, dc = STEPS[action]
    return min(max(row + dr, 0), ROWS - 1) * COLS + min(max(col + dc, 0), COLS - 1)


def bridge_tables(params: BridgeParams) -> Tables:
    """Outcome slot 0: the move; slot 1: pushed down by the wind."""
    t = new_tables(ROWS * COLS, 4, 2, START)
    for cell in range(ROWS * COLS):
        for action in range(4):
            if cell == GOAL or cell in RIVER:  # absorbing: never stepped from in an episode
                t.probs[cell, action] = (1.0, 0.0)
                t.nxt[cell, action] = cell
                t.done[cell, action] = True
                continue
            for k, (prob, where) in enumerate(((1.0 - params.p, walk(cell, action)), (params.p, walk(cell, 2)))):
                t.probs[cell, action, k] = prob
                t.nxt[cell, action, k] = where
                t.done[cell, action, k] = where == GOAL or where in RIVER
                if where == GOAL:  # reward = rbase + rstep x (moves after this step)
                    t.rbase[cell, action, k], t.rstep[cell, action, k] = 1.01, -0.01
    return t


def bridge_model(params: BridgeParams) -> TabularModel:
    return TabularModel("bridge", params, bridge_tables(params), MAX_STEPS)


class BridgeWorld:
    """The world ``evaluate`` and the simulator play in (here it samples the tables; in a deployment it is
    the real system): ``reset(seed)``, ``step(action)``, ``set_params``, ``model_state()``, ``t``."""

    def __init__(self, params: BridgeParams) -> None:
        self.set_params(params)
        self.reset(0)

    def set_params(self, params: BridgeParams) -> None:
        self.params, self.tables = params, bridge_tables(params)

    def reset(self, seed: int) -> int:
        self.rng, self.cell, self.t = np.random.default_rng(seed), START, 0
        return self.cell

    def step(self, action: int) -> tuple[int, float, bool, bool]:
        tb, c = self.tables, self.cell
        k = sample_outcome(tb.probs[c, action], self.rng.random())
        self.t += 1
        self.cell = int(tb.nxt[c, action, k])
        reward = float(tb.rbase[c, action, k] + tb.rstep[c, action, k] * self.t)
        return self.cell, reward, bool(tb.done[c, action, k]), self.t >= MAX_STEPS

    def model_state(self) -> TabularState:
        return TabularState(self.cell, self.t)


# Registered at import: the processes evaluate() spawns re-run this file's top level and find it too.
SPEC = register(EnvSpec(
    name="bridge",
    summary="a windy bridge over a river; the wind pushes down with probability p",
    set_keys=("p",),
    params=lambda sets: number_params(BridgeParams, sets),  # --set p=0.2 (fractions like 1/5 are exact)
    model=bridge_model,
    world=BridgeWorld,
    search_config=SearchConfig(c=1.0, share="cell"),
    estimation=EstimationSpec(noise_keys={"p": (0.0, 1.0)}),  # what the detector's noise model may perturb
), replace=True)


def main() -> None:
    ap = argparse.ArgumentParser(description="a tabular environment of your own, end to end")
    ap.add_argument("--p", default="0.2", help="the wind after the change (default 0.2)")
    ap.add_argument("--quick", action="store_true", help="fewer iterations and episodes")
    args = ap.parse_args()
    iterations, episodes = (50, 4) if args.quick else (200, 40)

    params = SPEC.make_params({"p": args.p})
    model, search = SPEC.make_model(params), SPEC.make_search(params)  # the compiled UCT (tables)
    search.warm_up()
    q = stale_q("bridge", params=params)  # no checkpoint: value iteration on the windless bridge
    start = model.initial(None)

    planner = Planner(search, q, alpha=0.5)
    d = planner.decide(start, 0, Budget(iterations=iterations), seed=0)
    names = ("UP", "RIGHT", "DOWN", "LEFT")
    print(f"decide at the start (α = 0.5, {d.iterations} iterations): action {names[d.action]}; "
          f"stale Q {np.round(d.q, 3).tolist()}, search Ḡ {np.round(d.g, 3).tolist()}")

    sweep = select_alpha(search, q, grid=(0.0, 0.25, 0.5, 0.75, 1.0), iterations=iterations // 2, score="tables")
    print(f"α sweep on the tables: α = {sweep.alpha} in {sweep.wall_s:.2f} s; expected returns "
          + ", ".join(f"α={a}: {s:.3f}" for a, s in sorted(sweep.scores.items())))

    spec = EvalSpec(env="bridge", sets={"p": args.p}, method="pamcts", alpha=sweep.alpha, iterations=iterations,
                    episodes=episodes)
    res = evaluate(spec, workers=2, progress=False)
    print(f"evaluate PA-MCTS α = {res['alpha']}: mean return {res['mean_return']:.3f} ± {res['stderr']:.3f} over "
          f"{res['episodes']} episodes in {res['workers']} workers (optimal {res['optimal_value']:.3f})")


if __name__ == "__main__":
    main()
