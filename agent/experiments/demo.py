"""Single-process demonstration: an agent planning on CartPole whose gravity changes mid-episode.

The world is gymnasium's CartPole; at ``change_at`` its gravity is changed, the agent is told (as the
change detector will do over Zenoh) and swaps in a model with the new params value, so its search
plans on the up-to-date physics. Every decision is printed.
"""

from __future__ import annotations

import numpy as np

from agent.envs import make_params, make_search, make_world
from agent.pamcts import Planner
from agent.search.types import Budget
from agent.seeding import decision_seed


def demo(steps: int = 300, change_at: int = 100, gravity: float = 50.0, budget_ms: float = 20.0,
         seed: int = 0, every: int = 10) -> float:
    """Run the demo and return the episode return."""
    before = make_params("cartpole", {})
    after = make_params("cartpole", {"gravity": str(gravity)})
    world = make_world("cartpole", before)
    world.reset(seed)
    planner = Planner(make_search("cartpole", before))
    planner.search.warm_up()
    budget = Budget(ms=budget_ms)
    total, misses, ms = 0.0, 0, []
    print(f"CartPole, MCTS with a {budget_ms:g} ms budget per decision; gravity {before.gravity} -> "
          f"{after.gravity} at step {change_at}")
    print(f"{'step':>5} {'action':>6} {'Ḡ(left)':>9} {'Ḡ(right)':>9} {'iters':>7} {'ms':>6}  gravity")
    for k in range(steps):
        if k == change_at:
            world.set_params(after)
            planner = Planner(make_search("cartpole", after))  # a new params value = a new model
            planner.search.warm_up()
            print(f"----- step {k}: gravity changed to {after.gravity}; the agent now plans on the new model")
        d = planner.decide(world.model_state(), world.t, budget, decision_seed(seed, 0, k))
        ms.append(d.decision_ms)
        misses += not d.deadline_met
        if k % every == 0 or k == change_at:
            g = d.g  # NaN where an action was not tried
            print(f"{k:>5} {d.action:>6} {g[0]:>9.2f} {g[1]:>9.2f} {d.iterations:>7} {d.decision_ms:>6.2f}  "
                  f"{world.params.gravity}")
        _, r, term, trunc = world.step(d.action)
        total += r
        if term or trunc:
            print(f"episode ended at step {k + 1}")
            break
    print(f"return {total:.0f} over {world.t} steps; decision ms p50 {np.percentile(ms, 50):.2f}, "
          f"p99 {np.percentile(ms, 99):.2f}; deadline misses {misses}")
    return total
