"""Pendulum (a box action) in the daemon: the three nodes in lock-step on real Zenoh sessions, decisions that carry
a torque, a change of the mass, the α sweep in its spawned child, and a malformed action rejected and counted."""

from __future__ import annotations

import pytest
from node_helpers import collect_alphas_and_decisions

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def test_pendulum_daemon_decides_torques_takes_a_change_and_rejects_a_bad_action() -> None:
    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import ChangeCommand, Decision
    from schemas.wire import encode
    from simulator_node.node import SimulatorNode

    run, topo = "pend", Topology()
    try:
        sim = SimulatorNode("pendulum", run, topo.session(listen=True), mode="lockstep")
        det = DetectorNode("pendulum", run, topo.session(), sigma={"m": 0.0})
        sweep = {"grid": (0.0, 0.5, 1.0), "iterations": 10, "episodes": 1, "horizon": 20, "time_budget_s": 60.0}
        agent = AgentDaemon("pendulum", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto")
        watcher = topo.session()
        alphas, decisions = collect_alphas_and_decisions(watcher, run)
        for node in (sim, det, agent):
            topo.start(node)
        assert wait_for(lambda: sim.applied >= 10, 60), "decisions do not flow"
        d = decisions[-1]
        assert isinstance(d.action, list) and len(d.action) == 1 and -2.0 <= d.action[0] <= 2.0
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="pendulum", set={"m": "2"}, seq=1)))
        assert wait_for(lambda: agent.version > 0, 30), "the agent never got the new estimate"
        assert sim.params.m == 2.0 and agent.params.m == 2.0
        assert wait_for(lambda: any(a.params_version == agent.version for a in alphas), 90), "no AlphaSelected"
        n = len(decisions)
        assert wait_for(lambda: len(decisions) > n + 5, 30)
        assert decisions[-1].params_version == agent.version and len(decisions[-1].g_values) == 1
        bad = Decision(run=run, episode=sim.episode, step=sim.world.t, action=[0.1, 0.2], alpha=0.5, g_values=[],
                       iterations=0, decision_ms=0.0, deadline_met=True, params_version=0)
        watcher.put(keys.decision(run), encode(bad))
        assert wait_for(lambda: sim.core.rejected.get("bad-action", 0) >= 1, 10), "a 2-float torque was applied"
        applied = sim.applied
        assert wait_for(lambda: sim.applied > applied + 5, 30), "the simulator stopped after a bad action"
    finally:
        topo.close()
