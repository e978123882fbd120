"""Any gymnasium env through GymCopyModel: the SLOW, GENERAL path (the paper's own approach).

No model to write: a planning state is a copy of the env, the search steps copies. It works for any
env with a Discrete action space whose state ``copy.deepcopy`` can copy (or give ``clone=`` /
``restore=`` hooks, e.g. for an emulator; Box2D envs such as LunarLander cannot be deep-copied). It
is some 260 times slower than a compiled functional model: about 1,400 UCT iterations/s on
CartPole-v1 against some 360,000 for the built-in cartpole (docs/extending.md,
benchmarks/gym_copy_speed.py).

Here gymnasium's own CartPole-v1 is planned by copying it; its ``gravity`` is a params field, so
``--set gravity=...`` works and a change is applied by setting the env attribute of that name (the
default ``set_params``). The episode's gravity changes half-way: the world gets the new physics and
the agent a planner on the new params.

Run from the repository root::

    .venv/bin/python examples/gym_copy_env.py             # 40 decisions, 200 iterations each
    .venv/bin/python examples/gym_copy_env.py --quick     # 10 decisions, 30 iterations

Another env is one line, e.g. ``gym_spec("acrobot", "Acrobot-v1", search_config=SearchConfig(max_depth=50))``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from agent.envs import register
from agent.envs.gym_copy import gym_spec
from agent.pamcts import Planner
from agent.search.types import Budget, SearchConfig


@dataclass(frozen=True)
class Gravity:
    """CartPoleEnv reads ``self.gravity`` in every step, so setting the attribute is the whole change."""

    gravity: float = 9.8

    def to_dict(self) -> dict:
        return {"gravity": self.gravity}


SPEC = register(gym_spec("gym-cartpole", "CartPole-v1", Gravity, search_config=SearchConfig(c=50.0),
                         summary="gymnasium CartPole-v1, planned by copying the env"), replace=True)


def main() -> None:
    ap = argparse.ArgumentParser(description="a gymnasium env planned through GymCopyModel (slow, general)")
    ap.add_argument("--gravity", type=float, default=30.0, help="gravity after the change (default 30)")
    ap.add_argument("--quick", action="store_true", help="10 decisions of 30 iterations")
    args = ap.parse_args()
    steps, iterations = (10, 30) if args.quick else (40, 200)

    world = SPEC.make_world()
    world.reset(seed=0)
    planner = Planner(SPEC.make_search(), None, alpha=0.0)  # plain MCTS: no stale Q shipped for this env
    total = 0.0
    for k in range(steps):
        if k == steps // 2:
            changed = SPEC.make_params({"gravity": str(args.gravity)})
            world.set_params(changed)  # the world's physics change ...
            planner = Planner(SPEC.make_search(changed), None, alpha=0.0)  # ... and the agent plans on them
            print(f"-- gravity is now {changed.gravity}")
        d = planner.decide(world.model_state(), world.t, Budget(iterations=iterations), seed=k)
        _, reward, terminated, truncated = world.step(d.action)
        total += reward
        rate = d.iterations / d.decision_ms * 1e3
        print(f"step {k:3d}: action {d.action}  Ḡ = [{d.g[0]:6.2f} {d.g[1]:6.2f}]  "
              f"{d.iterations} iterations in {d.decision_ms:6.1f} ms ({rate:5.0f} iterations/s)")
        if terminated or truncated:
            break
    print(f"return {total:.0f} over {world.t} steps")


if __name__ == "__main__":
    main()
