"""The run's step limit is part of the problem: it reaches the world, the model, the search, the sweep, the
printed optimum and the wire, and the optimum printed is the exact one for it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from node_helpers import LockstepAgent

import agent
from agent.envs import get
from agent.envs.builtin import NAMED_MAPS
from agent.experiments.evaluate import EvalSpec, build_planner, evaluate
from agent.models import ParamError
from agent.nodes.harness import wait_for
from schemas.messages import State


def gymnasium_optimum(desc: tuple[str, ...], p: float, steps: int) -> float:
    """Finite-horizon value iteration over gymnasium's own FrozenLake table (``env.unwrapped.P``), not ours."""
    env = gym.make("FrozenLake-v1", desc=list(desc), is_slippery=True, success_rate=p)
    table = env.unwrapped.P
    v = np.zeros(len(table))
    for _ in range(steps):
        v = np.array([max(sum(prob * (r + (0.0 if done else v[s2])) for prob, s2, r, done in table[s][a])
                          for a in table[s]) for s in range(len(table))])
    return float(v[0])


@pytest.mark.parametrize("p,steps", [(0.8, 100), (0.8, 200), (1 / 3, 100), (0.6, 37)])
def test_the_printed_optimum_is_the_one_of_the_runs_step_limit(p: float, steps: int) -> None:
    res = evaluate(EvalSpec("frozenlake", {"map": "4x4", "p": str(p)}, method="optimal", episodes=1,
                            max_steps=steps), workers=1, progress=False)
    assert res["max_steps"] == steps
    assert res["optimal_value"] == pytest.approx(gymnasium_optimum(NAMED_MAPS["4x4"], p, steps), abs=1e-9)


def test_the_limit_reaches_the_search_the_world_and_the_sweep() -> None:
    spec = EvalSpec("frozenlake", {"map": "4x4", "p": "0.8"}, method="mcts", iterations=10, episodes=3,
                    max_steps=7)
    assert build_planner(spec).search.model.max_steps == 7
    res = evaluate(spec, workers=1, progress=False)
    assert res["decisions"] <= 3 * 7 and res["max_steps"] == 7
    world = get("frozenlake").make_world(get("frozenlake").make_params({"map": "4x4"}), 300)
    world.reset(0)
    steps = 0
    while True:  # the deterministic lake: LEFT into the wall for ever, until the limit cuts it (past gymnasium's 100)
        _, _, term, trunc = world.step(0)
        steps += 1
        if term or trunc:
            break
    assert steps == 300 and trunc
    swept = evaluate(EvalSpec("frozenlake", {"map": "4x4", "p": "0.8"}, iterations=10, episodes=1, max_steps=9,
                              sweep={"grid": (0.0, 1.0), "episodes": 2}), workers=1, progress=False)
    assert swept["max_steps"] == 9 and swept["alpha_selection"]["alpha"] in (0.0, 1.0)


def test_a_model_world_and_make_planner_take_the_limit() -> None:
    planner = agent.make_planner("cliffwalking", q=None, alpha=0.0, max_steps=12)
    assert planner.search.model.max_steps == 12
    from agent.worlds.model_world import ModelWorld

    world = ModelWorld(get("cliffwalking").model, get("cliffwalking").default_params())
    world.set_limit(5)
    world.reset(0)
    ends = [world.step(3)[3] for _ in range(5)]  # UP: never the goal, the cliff only by a slip (p = 0 here)
    assert ends == [False] * 4 + [True]


def test_bad_limits_name_the_field() -> None:
    for bad in (0, -3, 10**7, 2.5):
        with pytest.raises(ParamError, match="max_steps"):
            EvalSpec("frozenlake", method="optimal", max_steps=bad).validate()
    with pytest.raises(ValueError, match="max_steps"):
        State(run="r", episode=0, step=12, max_steps=10, env="frozenlake", observation=[0.0], reward=0.0,
              terminated=False, truncated=False, wall_time=0.0)


def test_the_daemon_plans_for_the_limit_the_states_carry(topo) -> None:
    from agent.nodes.daemon import AgentDaemon
    from simulator_node.node import SimulatorNode

    run = "limit1"
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", sets={"map": "4x4", "p": "1"},
                        max_steps=6, episodes=3)
    watcher = LockstepAgent(topo.session(), run)
    daemon = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=None, sets={"map": "4x4", "p": "1"})
    for n in (sim, daemon):
        topo.start(n)
    assert wait_for(lambda: len(watcher.states) >= 4)
    assert all(s.max_steps == 6 for s in watcher.states)
    assert wait_for(lambda: daemon.planner.search.model.max_steps == 6)
    assert max(s.step for s in watcher.states) <= 6
