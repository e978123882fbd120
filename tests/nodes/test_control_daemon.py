"""Acrobot (a compiled model) in the daemon: the three nodes in lock-step on real Zenoh sessions, a change of
the link masses, the α sweep in its spawned child, decisions on the new params."""

from __future__ import annotations

import pytest
from node_helpers import collect_alphas_and_decisions

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def test_acrobot_daemon_takes_a_change_and_sweeps_alpha() -> None:
    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import ChangeCommand
    from schemas.wire import encode
    from simulator_node.node import SimulatorNode

    run, topo = "acro", Topology()
    try:
        sim = SimulatorNode("acrobot", run, topo.session(listen=True), mode="lockstep")
        det = DetectorNode("acrobot", run, topo.session(), sigma={"link_mass_2": 0.0})
        sweep = {"grid": (0.0, 0.75, 1.0), "iterations": 10, "episodes": 1, "horizon": 20, "time_budget_s": 60.0}
        agent = AgentDaemon("acrobot", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto")
        watcher = topo.session()
        alphas, decisions = collect_alphas_and_decisions(watcher, run)
        for node in (sim, det, agent):
            topo.start(node)
        assert wait_for(lambda: sim.applied >= 10, 60), "decisions do not flow"
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="acrobot", set={"link_mass_2": "2"}, seq=1)))
        assert wait_for(lambda: agent.version > 0, 30), "the agent never got the new estimate"
        assert sim.params.link_mass_2 == 2.0 and agent.params.link_mass_2 == 2.0
        assert wait_for(lambda: any(a.params_version == agent.version for a in alphas), 90), "no AlphaSelected"
        n = len(decisions)
        assert wait_for(lambda: len(decisions) > n + 5, 30)
        assert decisions[-1].params_version == agent.version and decisions[-1].action in (0, 1, 2)
    finally:
        topo.close()
